"""One colour-blind-safe palette (Okabe & Ito) for every review drawing, as RGB 0-255."""

from __future__ import annotations

FIBER_A = (230, 159, 0)  # orange: fibre A (C1's F)
FIBER_B = (86, 180, 233)  # sky blue: fibre B (C1's F')
END_POINT = (240, 228, 66)  # yellow
BRANCH_POINT = (213, 94, 0)  # vermillion
PRIMARY = (0, 158, 115)  # bluish green: north and south grasp points
SECONDARY = (204, 121, 167)  # reddish purple: west grasp point
BOND_POINT = (255, 255, 255)
TRUTH = (0, 0, 0)
MULTIVIEW = (0, 114, 178)  # blue
OUTLINE = (150, 150, 150)
PROBLEM = (213, 94, 0)  # vermillion: where a refused bond went wrong


def hex_colour(rgb: tuple[int, int, int]) -> str:
    """Return ``#rrggbb`` for an RGB triple."""
    return "#{:02x}{:02x}{:02x}".format(*rgb)
