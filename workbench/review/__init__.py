"""Grasp review: overlays, 3D scenes, the review sheet and the review app."""
