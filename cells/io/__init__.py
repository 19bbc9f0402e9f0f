"""Readers and writers of the file formats sources and sinks use (PCD, PLY, images, bags)."""
