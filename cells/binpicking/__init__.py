"""Bin picking: finding the bin, and (to come here) the pose pipeline's stages."""
