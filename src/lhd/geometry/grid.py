"""Grid <-> workspace coordinates, and the workspace in metres.

A grid of shape (H, W) has square cells and covers the workspace rectangle
[-a, a] x [-b, b] units with a = W / max(H, W), b = H / max(H, W): its longer side
spans [-1, 1], so a square grid covers the paper's [-1, 1]^2 and every setting in
units (radius, step lengths, sigma) keeps its meaning relative to the map. Cell (i, j)
has centre x = -a + (j + 0.5) d, y = b - (i + 0.5) d with d = 2 / max(H, W): row 0 at
the top (y = +b), column 0 at the left (x = -a). `Workspace` adds metres.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from lhd.config import METRES_PER_UNIT

LO, HI = -1.0, 1.0
GRID_LIMIT = 512          # largest heat grid side (cells): larger maps and masks are refused


def grid_size_error(shape: tuple[int, int]) -> str | None:
    """The problem with a heat grid of this shape (H, W), in one line, or None when it is within GRID_LIMIT."""
    if max(shape) <= GRID_LIMIT:
        return None
    return (f"the heat grid would be {shape[1]}x{shape[0]} cells, larger than the limit of {GRID_LIMIT} cells "
            f"a side: give a smaller mask")


def half_extent(shape: tuple[int, int]) -> tuple[float, float]:
    """(a, b): the workspace of a grid of shape (H, W) is [-a, a] x [-b, b] units."""
    h, w = shape
    side = max(h, w)
    return (HI - LO) / 2 * w / side, (HI - LO) / 2 * h / side


def cell_size(shape: tuple[int, int]) -> tuple[float, float]:
    """(dx, dy) in units for a grid of shape (H, W) (square cells: dx = dy)."""
    h, w = shape
    a, b = half_extent(shape)
    return 2 * a / w, 2 * b / h


def cell_centres(shape: tuple[int, int]) -> np.ndarray:
    """(H, W, 2) array of cell-centre positions (x, y)."""
    h, w = shape
    dx, dy = cell_size(shape)
    a, b = half_extent(shape)
    xs = -a + (np.arange(w) + 0.5) * dx
    ys = b - (np.arange(h) + 0.5) * dy
    return np.stack(np.meshgrid(xs, ys, indexing="xy"), axis=-1)


def world_to_grid(p: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Continuous (row, col) coordinates, cell centres at integers; p is (..., 2) (x, y)."""
    dx, dy = cell_size(shape)
    a, b = half_extent(shape)
    p = np.asarray(p, dtype=float)
    col = (p[..., 0] + a) / dx - 0.5
    row = (b - p[..., 1]) / dy - 0.5
    return np.stack([row, col], axis=-1)


def cell_of_point(p: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """(..., 2) integer (row, col) of the cell holding each point p (..., 2) (x, y), clipped to the grid."""
    rc = np.round(world_to_grid(p, shape)).astype(int)
    return np.clip(rc, 0, np.array(shape) - 1)


def grid_to_world(rc: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Positions (..., 2) (x, y) of continuous (row, col) coordinates (..., 2)."""
    dx, dy = cell_size(shape)
    a, b = half_extent(shape)
    rc = np.asarray(rc, dtype=float)
    return np.stack([-a + (rc[..., 1] + 0.5) * dx, b - (rc[..., 0] + 0.5) * dy], axis=-1)


def nearest_free_cell(insulated: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(row, col) index maps (H, W) of the nearest free cell of every cell (itself if free);
    ValueError when every cell is insulated."""
    if insulated.all():
        raise ValueError("the map has no free cell for the robot (all insulated)")
    _, (ii, jj) = ndimage.distance_transform_edt(insulated, return_indices=True)
    return ii, jj


@dataclass(frozen=True)
class Workspace:
    """The rectangle a scene covers, in units and in metres.

    Units: x in [-half_width, half_width], y in [-half_height, half_height] (the longer side
    spans [-1, 1]). Metres: metres = origin_m + metres_per_unit * units, so origin_m is where
    the workspace centre lies in the user's metric frame (x right, y up).
    """
    half_width: float = 1.0
    half_height: float = 1.0
    metres_per_unit: float = METRES_PER_UNIT
    origin_m: tuple[float, float] = (0.0, 0.0)

    @classmethod
    def of_grid(cls, shape: tuple[int, int], metres_per_unit: float = METRES_PER_UNIT,
                origin_m: tuple[float, float] = (0.0, 0.0)) -> "Workspace":
        a, b = half_extent(shape)
        return cls(a, b, float(metres_per_unit), (float(origin_m[0]), float(origin_m[1])))

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) units, as matplotlib's imshow takes it."""
        return (-self.half_width, self.half_width, -self.half_height, self.half_height)

    @property
    def size_m(self) -> tuple[float, float]:
        """(width, height) in metres."""
        return 2 * self.half_width * self.metres_per_unit, 2 * self.half_height * self.metres_per_unit

    def to_metres(self, p: np.ndarray) -> np.ndarray:
        """Positions (..., 2) units -> metres."""
        return np.asarray(self.origin_m) + self.metres_per_unit * np.asarray(p, dtype=float)

    def to_units(self, m: np.ndarray) -> np.ndarray:
        """Positions (..., 2) metres -> units."""
        return (np.asarray(m, dtype=float) - np.asarray(self.origin_m)) / self.metres_per_unit

    def contains(self, p: np.ndarray) -> np.ndarray:
        """(...,) whether positions (..., 2) units lie in the workspace (finite, borders included)."""
        p = np.asarray(p, dtype=float)
        return np.isfinite(p).all(-1) & (np.abs(p[..., 0]) <= self.half_width) & \
            (np.abs(p[..., 1]) <= self.half_height)
