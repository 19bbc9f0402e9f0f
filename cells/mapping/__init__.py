"""Multi-frame registration and occupancy mapping."""
