"""Office furniture: structure removal, parts, part graphs and pattern recognition."""
