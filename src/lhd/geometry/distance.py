"""Exact distances: point and segment to boxes and the border, robot pairs over one linear step.

Units are workspace units; positions (..., 2) are (x, y).
"""
from __future__ import annotations

import functools
import math

import numpy as np


def norm(v: np.ndarray, keepdims: bool = False) -> np.ndarray:
    """Euclidean length over the last axis (faster than np.linalg.norm for small arrays)."""
    return np.sqrt(np.einsum("...i,...i->...", v, v))[..., None] if keepdims else np.sqrt(np.einsum("...i,...i->...", v, v))


def linear_min_distance(d0: np.ndarray, d1: np.ndarray) -> np.ndarray:
    """(...,) minimum of |d(tau)| over tau in [0, 1] for the separation d(tau) = d0 + tau (d1 - d0) (..., 2)."""
    dd = d1 - d0
    den = (dd ** 2).sum(-1)
    tau = np.clip(-(d0 * dd).sum(-1) / np.maximum(den, 1e-30), 0.0, 1.0)
    return norm(d0 + tau[..., None] * dd)


def pair_candidates(d0: np.ndarray, a0: np.ndarray, a1: np.ndarray, radius: float):
    """Index arrays (..., i, j), i < j, of the robot pairs that may come within `radius` while
    moving a0 -> a1 (..., N, 2), given their distances d0 (..., N, N) at a0: the others cannot,
    since the distance falls by at most the sum of the two step lengths."""
    step = norm(a1 - a0)
    bound = d0 - step[..., :, None] - step[..., None, :]
    return np.nonzero((bound < radius) & upper_pairs(a0.shape[-2]))


@functools.lru_cache(maxsize=16)
def upper_pairs(n: int) -> np.ndarray:
    """(n, n) bool, True above the diagonal (the pairs i < j; read-only)."""
    a = np.triu(np.ones((n, n), dtype=bool), 1)
    a.setflags(write=False)
    return a


def pair_min_distance(a0: np.ndarray, a1: np.ndarray, idx: tuple[np.ndarray, ...]) -> np.ndarray:
    """Exact minimum distance over one linear step of the pairs idx = (..., i, j) (pair_candidates)."""
    *lead, i, j = idx
    return linear_min_distance(a0[(*lead, i)] - a0[(*lead, j)], a1[(*lead, i)] - a1[(*lead, j)])


def distance_to_boxes(p: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Euclidean distance (units) from points p (..., 2) to the union of boxes (B, 4); 0 inside.

    Points farther than any box (B = 0) get +inf.
    """
    p = np.asarray(p, dtype=float)
    if len(bounds) == 0:
        return np.full(p.shape[:-1], np.inf)
    return _pt_box(p, bounds).min(axis=-1)


FEW_SEGMENTS = 8        # at most this many segments per call: filter the boxes first


def segment_distance_to_boxes(p0: np.ndarray, p1: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Exact minimum distance from each segment p0->p1 (..., 2) to the union of boxes (B, 4).

    A segment that crosses a box has distance 0 (Liang-Barsky clipping); otherwise the
    minimum is attained at an endpoint or between a box corner and the segment. For a few
    segments only the boxes that can be nearer than the nearer endpoint's distance U take the full
    computation (a box is at least its centre's distance to the segment less its half-diagonal
    away): on a grid map of many boxes, a few.
    """
    p0 = np.asarray(p0, dtype=float)
    p1 = np.asarray(p1, dtype=float)
    if len(bounds) == 0:
        return np.full(p0.shape[:-1], np.inf)
    if not 0 < p0[..., 0].size <= FEW_SEGMENTS:   # many segments spread over the map: every box is near some
        return _segment_distance_all(p0, p1, bounds)
    ends = np.minimum(_pt_box(p0, bounds), _pt_box(p1, bounds)).min(axis=-1)          # (...,) U
    a, v = p0.reshape(-1, 2)[:, None], (p1 - p0).reshape(-1, 2)[:, None]                  # (S, 1, 2)
    centre = 0.5 * (bounds[:, :2] + bounds[:, 2:])                                       # (B, 2)
    t = np.clip(((centre - a) * v).sum(-1) / np.maximum((v * v).sum(-1), 1e-30), 0.0, 1.0)
    lower = np.sqrt(((a + t[..., None] * v - centre) ** 2).sum(-1)) - 0.5 * np.hypot(
        bounds[:, 2] - bounds[:, 0], bounds[:, 3] - bounds[:, 1])                         # (S, B)
    near = (lower < ends.reshape(-1, 1)).any(axis=0)
    if not near.any():
        return ends
    return np.minimum(ends, _segment_distance_all(p0, p1, bounds[near]))


def segment_box_distance(ax: float, ay: float, bx: float, by: float, box: tuple) -> float:
    """The exact distance from the one segment (ax, ay) -> (bx, by) to the one box (xmin, ymin, xmax, ymax), in
    plain Python floats: segment_distance_to_boxes's rule (0 where the segment meets the box, else the nearest
    of its ends and of the box's corners to the segment), for a check of one segment against a few boxes,
    where numpy's per-call cost is most of the time."""
    x0, y0, x1, y1 = box
    dx, dy = bx - ax, by - ay
    t_lo, t_hi, hit = 0.0, 1.0, True
    for a, d, lo, hi in ((ax, dx, x0, x1), (ay, dy, y0, y1)):      # Liang-Barsky
        if abs(d) < 1e-15:
            if a < lo or a > hi:
                hit = False
                break
        else:
            t1, t2 = (lo - a) / d, (hi - a) / d
            t_lo, t_hi = max(t_lo, min(t1, t2)), min(t_hi, max(t1, t2))
            if t_lo > t_hi:
                hit = False
                break
    if hit:
        return 0.0
    best = min(math.hypot(max(x0 - px, px - x1, 0.0), max(y0 - py, py - y1, 0.0)) for px, py in ((ax, ay), (bx, by)))
    length2 = max(dx * dx + dy * dy, 1e-30)
    for cx, cy in ((x0, y0), (x1, y0), (x0, y1), (x1, y1)):
        t = min(1.0, max(0.0, ((cx - ax) * dx + (cy - ay) * dy) / length2))
        best = min(best, math.hypot(ax + t * dx - cx, ay + t * dy - cy))
    return best


def _segment_distance_all(p0: np.ndarray, p1: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """segment_distance_to_boxes over every box of bounds (B >= 1, 4)."""
    a = p0[..., None, :]                       # (..., 1, 2)
    d = (p1 - p0)[..., None, :]                # (..., 1, 2)
    # Liang-Barsky: does the segment intersect the closed box?
    t_lo = np.zeros(a.shape[:-1])
    t_hi = np.ones(a.shape[:-1])
    hit = np.ones(np.broadcast_shapes(a.shape[:-1], bounds.shape[:1]), dtype=bool)
    for axis, (lo, hi) in enumerate(((0, 2), (1, 3))):
        da = d[..., axis]
        aa = a[..., axis]
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (bounds[:, lo] - aa) / da
            t2 = (bounds[:, hi] - aa) / da
        parallel = np.abs(da) < 1e-15
        inside = (aa >= bounds[:, lo]) & (aa <= bounds[:, hi])
        hit &= ~parallel | inside
        tmin = np.where(parallel, -np.inf, np.minimum(t1, t2))
        tmax = np.where(parallel, np.inf, np.maximum(t1, t2))
        t_lo = np.maximum(t_lo, tmin)
        t_hi = np.minimum(t_hi, tmax)
    hit &= t_lo <= t_hi
    dist = np.minimum(_pt_box(p0, bounds), _pt_box(p1, bounds))
    corners = np.stack([bounds[:, [0, 1]], bounds[:, [2, 1]], bounds[:, [0, 3]], bounds[:, [2, 3]]], axis=1)
    dd = (p1 - p0)[..., None, None, :]
    rel = corners - p0[..., None, None, :]     # (..., B, 4, 2)
    len2 = np.maximum((dd ** 2).sum(-1), 1e-30)
    tt = np.clip((rel * dd).sum(-1) / len2, 0.0, 1.0)
    closest = p0[..., None, None, :] + tt[..., None] * dd
    cdist = np.sqrt(((closest - corners) ** 2).sum(-1)).min(-1)   # (..., B)
    dist = np.minimum(dist, cdist)
    dist = np.where(hit, 0.0, dist)
    return dist.min(axis=-1)


def _pt_box(p: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Per-box distances (..., B) from points (..., 2)."""
    x, y = p[..., 0, None], p[..., 1, None]
    ddx = np.maximum(np.maximum(bounds[:, 0] - x, x - bounds[:, 2]), 0.0)
    ddy = np.maximum(np.maximum(bounds[:, 1] - y, y - bounds[:, 3]), 0.0)
    return np.sqrt(ddx ** 2 + ddy ** 2)


def border_distance(p: np.ndarray, half: tuple[float, float] = (1.0, 1.0)) -> np.ndarray:
    """Distance (units) from points inside the workspace [-a, a] x [-b, b] (half = (a, b)) to its
    border (negative outside)."""
    p = np.asarray(p, dtype=float)
    return np.minimum(half[0] - np.abs(p[..., 0]), half[1] - np.abs(p[..., 1]))
