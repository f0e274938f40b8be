"""The grid a team is coordinated on: free cell centres of the workspace and the moves between them.

Cells are square and cover the workspace rectangle as the heat grid does (lhd.geometry.grid), at
their own size: about 0.0625 units by default, in whole field cells (32 x 32 on the paper's 64 x 64
maps: measured at 30 robots, the field's own 64 x 64 grid made the search about 3x slower and failed
more often, four times the states for paths of twice the steps), a grid map's own cells on a
MovingAI map. A cell is
free where a robot's centre there keeps clearance >= r from every obstacle (as the robot's planner
sees the obstacles: the scene's exact boxes with the oracle field, the network's obstacle map with
the learned one); a move (one of 8 neighbours, or a wait) is allowed where the straight segment
between the two centres keeps that clearance too, so that a diagonal never cuts a corner. A start or a
goal point joins its nearest free cell and that cell's neighbours by straight legs that pass no
nearer an obstacle than the point itself lies (CoordinationGrid.legs).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from lhd.geometry.clearance import Clearance
from lhd.geometry.grid import cell_centres, cell_size

# (d_row, d_col) of the moves; index 0 is the wait
MOVES = np.array([(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1)])
WAIT = 0
LEGS_KEPT = 4096     # CoordinationGrid.legs: points kept before the store is cleared


@dataclass(frozen=True, eq=False)
class CoordinationGrid:
    """shape (H, W); centres (H*W, 2) units; free (H*W,) bool; neighbours (H*W, 9) flat index of the
    cell each move leads to, -1 where the move is not allowed; lengths (9,) of the moves (units);
    clearance (H*W,) of each centre (units, as the planner sees the obstacles)."""
    shape: tuple[int, int]
    centres: np.ndarray
    free: np.ndarray
    neighbours: np.ndarray
    lengths: np.ndarray
    clearance: np.ndarray
    obstacles: Clearance | None = None    # the obstacles as the planner sees them (legs), with radius
    radius: float = 0.0

    @cached_property
    def moves(self) -> list[list[tuple[int, float]]]:
        """Per cell the allowed moves as (cell it leads to, length) pairs, the wait first (plain Python
        for the search's inner loop)."""
        out = []
        for row in self.neighbours.tolist():
            out.append([(to, float(self.lengths[m])) for m, to in enumerate(row) if to >= 0])
        return out

    @cached_property
    def centre_list(self) -> list[list[float]]:
        """centres as plain Python lists (the search's inner loop)."""
        return self.centres.tolist()

    @property
    def cell(self) -> float:
        return float(cell_size(self.shape)[0])

    @cached_property
    def _legs(self) -> dict:
        return {}

    def legs(self, point: np.ndarray) -> list[tuple[int, float]]:
        """(cell, length) of the cells an off-grid point (2,) (a start, a goal) joins: its nearest free cell
        and that cell's neighbours, where the straight leg to the centre keeps min(radius, the point's own
        clearance) from the obstacles: it passes no nearer an obstacle than where it ends, so it never
        crosses a wall (a goal in a pocket the grid has no free cell in joins no cell outside it). Kept
        per point (a robot's start and goal are asked for by every search of a team)."""
        key = (float(point[0]), float(point[1]))
        if key not in self._legs:
            if len(self._legs) >= LEGS_KEPT:
                self._legs.clear()
            point = np.asarray(point, float)
            home = int(self.cell_of(point[None])[0])
            cells = [int(c) for c in self.neighbours[home] if c >= 0]
            if self.obstacles is not None:
                keep = min(self.radius, float(self.obstacles.point(point[None])[0])) - 1e-9
                cells = [c for c in cells if self.obstacles.segment_keeps(point, self.centres[c], keep)]
            self._legs[key] = [(c, float(np.linalg.norm(self.centres[c] - point))) for c in cells]
        return self._legs[key]

    def joined(self, points: np.ndarray) -> np.ndarray:
        """(N,) whether each point (N, 2) joins some cell by a clear leg (legs)."""
        return np.array([bool(self.legs(p)) for p in np.asarray(points, float).reshape(-1, 2)], dtype=bool)

    def cell_of(self, points: np.ndarray) -> np.ndarray:
        """(N,) flat index of the free cell whose centre is nearest to each point (N, 2)."""
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        free = np.flatnonzero(self.free)
        d = np.linalg.norm(self.centres[free][None] - pts[:, None], axis=-1)
        return free[d.argmin(axis=1)]


def grid_shape(field_shape: tuple[int, int], cell: float) -> tuple[int, int]:
    """(H, W) of the coordination grid over the workspace of a field grid (H_f, W_f): the field's cells
    merged f x f, f the largest whole number up to cell / field cell that divides both sides (so that
    the grid covers exactly the field's rectangle; f = 1 where none does)."""
    want = max(1, int(round(cell / cell_size(field_shape)[0])))
    f = max(d for d in range(1, want + 1) if field_shape[0] % d == 0 and field_shape[1] % d == 0)
    return field_shape[0] // f, field_shape[1] // f


def coordination_grid(shape: tuple[int, int], clearance: Clearance, radius: float) -> CoordinationGrid:
    """The grid of this shape over the workspace for robots of this radius (module docstring)."""
    h, w = shape
    centres = cell_centres(shape).reshape(-1, 2)
    clear = clearance.point(centres)
    free = clear >= radius
    rows, cols = np.divmod(np.arange(h * w), w)
    nb = np.full((h * w, len(MOVES)), -1, dtype=np.int64)
    for m, (dr, dc) in enumerate(MOVES):
        r, c = rows + dr, cols + dc
        ok = free & (r >= 0) & (r < h) & (c >= 0) & (c < w)
        to = np.where(ok, r.clip(0, h - 1) * w + c.clip(0, w - 1), 0)
        ok &= free[to]
        if m != WAIT:
            idx = np.flatnonzero(ok)
            ok[idx] = clearance.segment(centres[idx], centres[to[idx]]) >= radius
        nb[:, m] = np.where(ok, to, -1)
    lengths = np.linalg.norm(MOVES, axis=1) * cell_size(shape)[0]
    return CoordinationGrid(tuple(shape), centres, free, nb, lengths, clear, clearance, float(radius))
