"""Scene geometry: obstacle boxes, their rasterisation and inflation, the symmetries of the square.

Grid conventions, the read-out and exact distances live in lhd.geometry.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lhd.geometry.distance import border_distance, distance_to_boxes
from lhd.geometry.grid import cell_centres, cell_size, half_extent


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


def boxes_array(boxes) -> np.ndarray:
    """(B, 4) array of bounds (xmin, ymin, xmax, ymax)."""
    if len(boxes) == 0:
        return np.zeros((0, 4))
    return np.array([b.bounds for b in boxes], dtype=float)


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
    ha, hb = half_extent(mask.shape)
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
        x0, x1 = -ha + c0 * dx, -ha + c1 * dx
        y1, y0 = hb - r0 * dy, hb - (r1 + 1) * dy
        boxes.append(Box((x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0))
    return boxes


def inflate_mask(mask: np.ndarray, bounds: np.ndarray, radius: float) -> np.ndarray:
    """Configuration-space obstacles (H, W): the mask plus every cell whose centre is within
    `radius` (units) of an obstacle box (exact distance) or of the workspace border."""
    c = cell_centres(mask.shape)
    return mask | (distance_to_boxes(c, bounds) <= radius) | (border_distance(c, half_extent(mask.shape)) <= radius)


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


def mask_symmetry(k: int, mask: np.ndarray) -> np.ndarray:
    """symmetry(k) of one (H, W) grid alone (a mask of the image: look-alikes, icons), turned as the image."""
    h, w = mask.shape
    return symmetry(k, np.zeros((h, w, 0)), mask, np.zeros((0, h, w, 2)), np.zeros((0, h, w)))[1]


def symmetry_inverse(k: int, image: np.ndarray, obstacles: np.ndarray, field: np.ndarray, weights: np.ndarray):
    """The inverse of symmetry(k), same arguments: its maps in reverse order (each undoes itself)."""
    for bit in (4, 2, 1):
        if k & bit:
            image, obstacles, field, weights = symmetry(bit, image, obstacles, field, weights)
    return image, obstacles, field, weights
