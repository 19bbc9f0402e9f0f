"""Geometry at the bottom of the cell library: plane fits and hulls, least-squares fits,
image morphology on organized (H, W) grids. Imports no other room of ``cells``."""
