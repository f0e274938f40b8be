"""Grid <-> workspace coordinates.

Cell (i, j) of a grid of shape (H, W) has centre x = -1 + (j + 0.5) * 2/W,
y = 1 - (i + 0.5) * 2/H: row 0 at y = +1, column 0 at x = -1.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

LO, HI = -1.0, 1.0


def cell_size(shape: tuple[int, int]) -> tuple[float, float]:
    """(dx, dy) in units for a grid of shape (H, W)."""
    h, w = shape
    return (HI - LO) / w, (HI - LO) / h


def cell_centres(shape: tuple[int, int]) -> np.ndarray:
    """(H, W, 2) array of cell-centre positions (x, y)."""
    h, w = shape
    dx, dy = cell_size(shape)
    xs = LO + (np.arange(w) + 0.5) * dx
    ys = HI - (np.arange(h) + 0.5) * dy
    return np.stack(np.meshgrid(xs, ys, indexing="xy"), axis=-1)


def world_to_grid(p: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Continuous (row, col) coordinates, cell centres at integers; p is (..., 2) (x, y)."""
    dx, dy = cell_size(shape)
    p = np.asarray(p, dtype=float)
    col = (p[..., 0] - LO) / dx - 0.5
    row = (HI - p[..., 1]) / dy - 0.5
    return np.stack([row, col], axis=-1)


def grid_to_world(rc: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Positions (..., 2) (x, y) of continuous (row, col) coordinates (..., 2)."""
    dx, dy = cell_size(shape)
    rc = np.asarray(rc, dtype=float)
    return np.stack([LO + (rc[..., 1] + 0.5) * dx, HI - (rc[..., 0] + 0.5) * dy], axis=-1)


def nearest_free_cell(insulated: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(row, col) index maps (H, W) of the nearest free cell of every cell (itself if free);
    ValueError when every cell is insulated."""
    if insulated.all():
        raise ValueError("the map has no free cell for the robot (all insulated)")
    _, (ii, jj) = ndimage.distance_transform_edt(insulated, return_indices=True)
    return ii, jj
