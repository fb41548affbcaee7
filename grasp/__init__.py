"""Grasp point search, alignment and frame transfer (paper Sections III.D-E)."""
