"""Obstacle clearance from an occupancy grid (the learned planner's shield: what the network sees)."""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from lhd.planning.sampler import bilinear_weights
from lhd.scenes.geometry import border_distance, cell_size


class GridClearance:
    """Obstacle clearance (units) from an occupancy grid (H, W) bool: distance from a point to
    the nearest obstacle cell's edge (Euclidean distance transform, less half a cell) or the border;
    negative inside an obstacle (minus the depth), so that a step out of it increases the clearance.
    `margin` (units) is taken off the obstacle distance (not the border's, which is exact): a
    grid knows an obstacle's edge only to within a cell."""

    def __init__(self, obstacles: np.ndarray, margin: float = 0.0):
        h, w = obstacles.shape
        dx, dy = cell_size((h, w))
        half = 0.5 * max(dx, dy)
        if obstacles.any() and not obstacles.all():
            outside = ndimage.distance_transform_edt(~obstacles, sampling=(dy, dx)) - half
            inside = ndimage.distance_transform_edt(obstacles, sampling=(dy, dx)) - half
            d = np.where(obstacles, -inside, outside)      # signed: negative inside, deeper = more negative
        else:
            d = np.full((h, w), -1.0 if obstacles.all() else 4.0)
        self.distance = d - margin
        self.shape = (h, w)

    def point(self, p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, dtype=float)
        flat = p.reshape(-1, 2)
        idx, wts = bilinear_weights(flat, self.shape)
        d = (self.distance.ravel()[idx] * wts).sum(axis=1)
        return np.minimum(d, border_distance(flat)).reshape(p.shape[:-1])

    def segment(self, a: np.ndarray, b: np.ndarray, samples: int = 5) -> np.ndarray:
        t = np.linspace(0.0, 1.0, samples)
        pts = a[None] + t[:, None, None] * (b - a)[None]
        return self.point(pts).min(axis=0)
