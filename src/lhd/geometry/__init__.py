"""Geometry shared by every stage: the grid, the bilinear read-out, exact distances, clearance.

Conventions (used everywhere, images included): a grid of shape (H, W) covers
[-1, 1]^2; row 0 is at y = +1 (top), column 0 at x = -1 (left). Positions are
arrays (..., 2) with components (x, y) in workspace units.
"""
