"""The shipped graph files, installed as the package ``cells.graphs``; ``graphkit run NAME`` finds them by name."""
