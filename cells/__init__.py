"""The shared cell library (sources, filters, segmentation, features, recognition, sinks).

Cells here register through the ``graphkit.cells`` entry-point group in pyproject.toml,
exactly as a third-party package would.
"""
