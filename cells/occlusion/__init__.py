"""Occlusion repair: what hides an object's surface, and reconstructing it."""
