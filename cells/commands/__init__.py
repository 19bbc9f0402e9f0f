"""Plugin commands of the graphkit CLI (the ``graphkit.commands`` entry-point group): they
sit above every cell room, which none of them is imported by."""
