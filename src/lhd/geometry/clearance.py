"""Obstacle clearance: one protocol, an exact implementation (boxes) and an estimated one (a grid).

The sampler's obstacle shield asks a Clearance how far a robot's centre is from
the nearest obstacle or the border, at points and along straight segments. The
oracle planner and the validator know the scene's boxes (BoxClearance, exact);
the learned planner knows only what the network sees in the image (GridClearance).
"""
from __future__ import annotations

from typing import Protocol

import numpy as np
from scipy import ndimage

from lhd.geometry.distance import border_distance, distance_to_boxes, segment_box_distance, segment_distance_to_boxes
from lhd.geometry.grid import cell_size, half_extent
from lhd.geometry.readout import bilinear_weights


class Clearance(Protocol):
    def point(self, p: np.ndarray) -> np.ndarray:
        """(...,) distance (units) of points (..., 2) to obstacles and the border."""

    def segment(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        """(...,) minimum of that distance along segments p0 -> p1 (..., 2)."""

    def segment_keeps(self, p0: np.ndarray, p1: np.ndarray, radius: float) -> bool:
        """Whether the one segment p0 -> p1 (2,) keeps that distance >= radius (segment(p0, p1) >= radius)."""


class BoxClearance:
    """Exact clearance from obstacle boxes (B, 4) (xmin, ymin, xmax, ymax) and the border of the
    workspace [-a, a] x [-b, b] (half = (a, b))."""

    def __init__(self, bounds: np.ndarray, half: tuple[float, float] = (1.0, 1.0)):
        self.bounds = np.asarray(bounds, dtype=float).reshape(-1, 4)
        self.half = half

    def point(self, p: np.ndarray) -> np.ndarray:
        return np.minimum(distance_to_boxes(p, self.bounds), border_distance(p, self.half))

    def segment(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        obst = segment_distance_to_boxes(p0, p1, self.bounds)
        border = np.minimum(border_distance(p0, self.half), border_distance(p1, self.half))   # a convex workspace
        return np.minimum(obst, border)

    def segment_keeps(self, p0: np.ndarray, p1: np.ndarray, radius: float) -> bool:
        """segment(p0, p1) >= radius, decided in plain Python among the boxes that meet the segment's bounding
        box grown by radius (any other is farther than radius): on a grid map of many boxes, a few (picked
        out by numpy first where there are more than CULL_IN_NUMPY)."""
        (ax, ay), (bx, by) = (float(v) for v in p0), (float(v) for v in p1)
        a, b = self.half
        if min(a - abs(ax), b - abs(ay), a - abs(bx), b - abs(by)) < radius:      # the border (convex)
            return False
        lx, ly, ux, uy = min(ax, bx) - radius, min(ay, by) - radius, max(ax, bx) + radius, max(ay, by) + radius
        boxes = self.bounds
        if len(boxes) > CULL_IN_NUMPY:
            boxes = boxes[(boxes[:, 0] <= ux) & (boxes[:, 2] >= lx) & (boxes[:, 1] <= uy) & (boxes[:, 3] >= ly)]
        for box in boxes.tolist():
            if box[0] <= ux and box[2] >= lx and box[1] <= uy and box[3] >= ly and \
                    segment_box_distance(ax, ay, bx, by, box) < radius:
                return False
        return True


CULL_IN_NUMPY = 64       # BoxClearance.segment_keeps: more boxes than this are culled by numpy first


class GridClearance:
    """Obstacle clearance (units) from an occupancy grid (H, W) bool: distance from a point to
    the nearest obstacle cell's edge (Euclidean distance transform, less half a cell) or the border;
    negative inside an obstacle (minus the depth), so that a step out of it increases the clearance.
    `margin` (units) is taken off the obstacle distance (not the border's, which is exact): a
    grid knows an obstacle's edge only to within a cell. Segments are checked at `samples` points, or
    at every half cell along the longest of them where that is more (a long segment sampled at five
    points would step over a thin wall)."""

    def __init__(self, obstacles: np.ndarray, margin: float = 0.0, samples: int = 5):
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
        self.half = half_extent((h, w))
        self.samples = samples

    def point(self, p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, dtype=float)
        flat = p.reshape(-1, 2)
        idx, wts = bilinear_weights(flat, self.shape)
        d = (self.distance.ravel()[idx] * wts).sum(axis=1)
        return np.minimum(d, border_distance(flat, self.half)).reshape(p.shape[:-1])

    def segment(self, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
        longest = float(np.linalg.norm(np.asarray(p1) - np.asarray(p0), axis=-1).max(initial=0.0))
        cell = cell_size(self.shape)[0]
        t = np.linspace(0.0, 1.0, max(self.samples, int(np.ceil(longest / (0.5 * cell))) + 1))
        pts = p0[None] + t[:, None, None] * (p1 - p0)[None]
        return self.point(pts).min(axis=0)

    def segment_keeps(self, p0: np.ndarray, p1: np.ndarray, radius: float) -> bool:
        return bool(self.segment(np.asarray(p0, float)[None], np.asarray(p1, float)[None])[0] >= radius)
