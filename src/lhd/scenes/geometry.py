"""Grid <-> workspace geometry, box rasterisation and exact box distances.

Conventions (used everywhere, images included): a grid of shape (H, W) covers
[-1, 1]^2; row 0 is at y = +1 (top), column 0 at x = -1 (left). Cell (i, j)
has centre x = -1 + (j + 0.5) * 2/W, y = 1 - (i + 0.5) * 2/H. Positions are
arrays (..., 2) with components (x, y) in workspace units.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LO, HI = -1.0, 1.0


@dataclass(frozen=True)
class Box:
    """Axis-aligned rectangular obstacle: centre (cx, cy), full side lengths (w, h)."""
    cx: float
    cy: float
    w: float
    h: float

    @property
    def bounds(self) -> tuple[float, float, float, float]:
        return (self.cx - self.w / 2, self.cy - self.h / 2, self.cx + self.w / 2, self.cy + self.h / 2)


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
    dx, dy = cell_size(shape)
    rc = np.asarray(rc, dtype=float)
    return np.stack([LO + (rc[..., 1] + 0.5) * dx, HI - (rc[..., 0] + 0.5) * dy], axis=-1)


def boxes_array(boxes) -> np.ndarray:
    """(B, 4) array of bounds (xmin, ymin, xmax, ymax)."""
    if len(boxes) == 0:
        return np.zeros((0, 4))
    return np.array([b.bounds for b in boxes], dtype=float)


def distance_to_boxes(p: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Euclidean distance (units) from points p (..., 2) to the union of boxes (B, 4); 0 inside.

    Points farther than any box (B = 0) get +inf.
    """
    p = np.asarray(p, dtype=float)
    if len(bounds) == 0:
        return np.full(p.shape[:-1], np.inf)
    x, y = p[..., 0, None], p[..., 1, None]
    ddx = np.maximum(np.maximum(bounds[:, 0] - x, x - bounds[:, 2]), 0.0)
    ddy = np.maximum(np.maximum(bounds[:, 1] - y, y - bounds[:, 3]), 0.0)
    return np.sqrt(ddx ** 2 + ddy ** 2).min(axis=-1)


def segment_distance_to_boxes(p0: np.ndarray, p1: np.ndarray, bounds: np.ndarray) -> np.ndarray:
    """Exact minimum distance from each segment p0->p1 (..., 2) to the union of boxes (B, 4).

    A segment that crosses a box has distance 0 (Liang-Barsky clipping); otherwise the
    minimum is attained at an endpoint or between a box corner and the segment.
    """
    p0 = np.asarray(p0, dtype=float)
    p1 = np.asarray(p1, dtype=float)
    if len(bounds) == 0:
        return np.full(p0.shape[:-1], np.inf)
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


def rasterise_boxes(boxes, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) bool occupancy: a cell is occupied when its centre lies in a box."""
    c = cell_centres(shape)
    occ = np.zeros(shape, dtype=bool)
    for b in boxes:
        x0, y0, x1, y1 = b.bounds
        occ |= (c[..., 0] >= x0) & (c[..., 0] <= x1) & (c[..., 1] >= y0) & (c[..., 1] <= y1)
    return occ


def mask_to_boxes(mask: np.ndarray) -> list[Box]:
    """Cover an occupancy grid exactly with boxes (horizontal runs of occupied cells, merged down)."""
    mask = np.asarray(mask, dtype=bool)
    h, w = mask.shape
    dx, dy = cell_size(mask.shape)
    runs: dict[tuple[int, int], list[int]] = {}
    out: list[tuple[int, int, int, int]] = []   # (row0, row1, col0, col1), inclusive rows
    for i in range(h):
        row = np.concatenate([[False], mask[i], [False]])
        edges = np.flatnonzero(row[1:] != row[:-1])
        current = {(int(s), int(e)) for s, e in zip(edges[::2], edges[1::2])}
        for key in list(runs):
            if key not in current:
                out.append((runs[key][0], i - 1, *key))
                del runs[key]
        for key in current:
            runs.setdefault(key, [i])
    for key, (r0,) in runs.items():
        out.append((r0, h - 1, *key))
    boxes = []
    for r0, r1, c0, c1 in sorted(out):
        x0, x1 = LO + c0 * dx, LO + c1 * dx
        y1, y0 = HI - r0 * dy, HI - (r1 + 1) * dy
        boxes.append(Box((x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0))
    return boxes


def inflate_mask(mask: np.ndarray, bounds: np.ndarray, radius: float) -> np.ndarray:
    """Configuration-space obstacles (H, W): the mask plus every cell whose centre is within
    `radius` (units) of an obstacle box (exact distance) or of the workspace border."""
    c = cell_centres(mask.shape)
    return mask | (distance_to_boxes(c, bounds) <= radius) | (border_distance(c) <= radius)


def border_distance(p: np.ndarray) -> np.ndarray:
    """Distance (units) from points inside the workspace to its border (negative outside)."""
    p = np.asarray(p, dtype=float)
    return np.minimum(HI - np.abs(p[..., 0]), HI - np.abs(p[..., 1]))


# -- the 8 symmetries of the square, on image-oriented grids -------------------------------
def symmetry(k: int, image: np.ndarray, obstacles: np.ndarray, field: np.ndarray, weights: np.ndarray):
    """Apply symmetry k in 0..7 (bit 0: x -> -x, bit 1: y -> -y, bit 2: (x, y) -> (-y, -x)).

    image (H, W, 3), obstacles (H, W), field (L, H, W, 2) (x, y), weights (L, H, W); grids are
    image-oriented (row 0 at y = +1, column 0 at x = -1).
    """
    field = field.copy()
    if k & 1:                                     # columns reversed: x -> -x
        image, obstacles, weights = image[:, ::-1], obstacles[:, ::-1], weights[..., :, ::-1]
        field = field[..., :, ::-1, :] * np.array([-1, 1], dtype=field.dtype)
    if k & 2:                                     # rows reversed: y -> -y
        image, obstacles, weights = image[::-1], obstacles[::-1], weights[..., ::-1, :]
        field = field[..., ::-1, :, :] * np.array([1, -1], dtype=field.dtype)
    if k & 4:                                     # transpose: cell (r, c) <- (c, r), i.e. (x, y) -> (-y, -x)
        image, obstacles = image.transpose(1, 0, 2), obstacles.T
        weights = np.swapaxes(weights, -1, -2)
        field = -np.swapaxes(field, -2, -3)[..., ::-1]
    return (np.ascontiguousarray(image), np.ascontiguousarray(obstacles), np.ascontiguousarray(field),
            np.ascontiguousarray(weights))


def symmetry_inverse(k: int, image: np.ndarray, obstacles: np.ndarray, field: np.ndarray, weights: np.ndarray):
    """The inverse of symmetry(k), same arguments: its maps in reverse order (each undoes itself)."""
    for bit in (4, 2, 1):
        if k & bit:
            image, obstacles, field, weights = symmetry(bit, image, obstacles, field, weights)
    return image, obstacles, field, weights
