"""The grid a grid MAPF baseline plans on, and its paths back in the continuous workspace.

The map [-1, 1]^2 is cut into G x G cells (32 x 32, as the paper runs EECBS: 0.0625 units a
cell). A cell is blocked where the obstacles inflated by the robot radius r cover its centre,
or where the straight segment from its centre to a free 4-neighbour's centre comes closer than
r to an obstacle (exact segment-box distance): a robot whose centre moves between free cell
centres then never touches an obstacle. A cell's square may still touch the inflated obstacles:
blocking those too would close every door narrower than r + a cell on each side (0.15-0.25 doors
become impassable), so the centre rule is the one that keeps the map's topology.

Robots are discs: two robots in neighbouring cells (0.0625 or 0.088 apart) are closer than
d_safe = 2r = 0.1, which a grid solver's vertex/swap conflicts do not see. `pair_conflict` is the
conflict the grid solvers here use instead: the continuous closest approach of two robots moving
linearly between cell centres over one step, against d_safe, the rule the validator applies.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from lhd.geometry.grid import cell_of_point, grid_to_world, nearest_free_cell
from lhd.planning.validation import closest_approach
from lhd.scenes.scene import Scene

Cell = tuple[int, int]
STEPS = ((-1, 0), (1, 0), (0, -1), (0, 1))


@dataclass(frozen=True, eq=False)
class PlanningGrid:
    """blocked (G, G) bool, row 0 at y = +1 (lhd.geometry.grid conventions)."""
    blocked: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.blocked.shape

    def centre(self, cells) -> np.ndarray:
        """(..., 2) workspace positions of cells (..., 2) (row, col)."""
        return grid_to_world(np.asarray(cells, dtype=float), self.shape)

    def cell_of(self, point: np.ndarray) -> Cell:
        """The free cell nearest to the point's cell (Euclidean in cells)."""
        rc = cell_of_point(np.asarray(point, float), self.shape)
        ii, jj = nearest_free_cell(self.blocked)
        return int(ii[rc[0], rc[1]]), int(jj[rc[0], rc[1]])

    def distinct_cells(self, points: np.ndarray) -> list[Cell]:
        """cell_of for each point (N, 2), but no two points in one cell: where several share one, the
        point nearest its centre keeps it and each other takes the free, untaken cell nearest to it (on
        a coarse grid two robots d_safe apart can share a cell; a grid solver cannot start or end them
        both there)."""
        points = np.asarray(points, float)
        cells = [self.cell_of(p) for p in points]
        taken: set[Cell] = set()
        free = np.argwhere(~self.blocked)
        centres = self.centre(free)
        order = np.argsort([float(np.linalg.norm(self.centre(c) - p)) for c, p in zip(cells, points)])
        for i in order:
            if cells[i] in taken:
                d = np.linalg.norm(centres - points[i], axis=1)
                d[[(int(r), int(c)) in taken for r, c in free]] = np.inf
                if np.isinf(d).all():
                    raise ValueError("more robots than free cells on the grid")
                cells[i] = tuple(int(v) for v in free[int(np.argmin(d))])
            taken.add(cells[i])
        return cells

    def neighbours(self, cell: Cell) -> list[Cell]:
        h, w = self.shape
        out = []
        for dr, dc in STEPS:
            r, c = cell[0] + dr, cell[1] + dc
            if 0 <= r < h and 0 <= c < w and not self.blocked[r, c]:
                out.append((r, c))
        return out

    def distances_to(self, goal: Cell) -> dict[Cell, int]:
        """Breadth-first step counts from every reachable free cell to `goal` (a perfect heuristic)."""
        dist = {goal: 0}
        queue = deque([goal])
        while queue:
            cell = queue.popleft()
            for nb in self.neighbours(cell):
                if nb not in dist:
                    dist[nb] = dist[cell] + 1
                    queue.append(nb)
        return dist


def planning_grid(scene: Scene, radius: float, size: int = 32) -> PlanningGrid:
    """The G x G grid of a scene for robots of this radius (module docstring)."""
    shape = (size, size)
    rc = np.stack(np.meshgrid(np.arange(size), np.arange(size), indexing="ij"), -1).reshape(-1, 2)
    centres = grid_to_world(rc.astype(float), shape)
    blocked = (scene.clearance(centres) < radius).reshape(shape)
    for dr, dc in ((0, 1), (1, 0)):                         # each 4-neighbour pair once
        a = rc[(rc[:, 0] + dr < size) & (rc[:, 1] + dc < size)]
        b = a + np.array([dr, dc])
        free = ~blocked[a[:, 0], a[:, 1]] & ~blocked[b[:, 0], b[:, 1]]
        a, b = a[free], b[free]
        bad = scene.exact_clearance.segment(grid_to_world(a.astype(float), shape),
                                            grid_to_world(b.astype(float), shape)) < radius
        blocked[b[bad, 0], b[bad, 1]] = True
    if blocked.all():
        raise ValueError("the grid has no free cell for a robot of this radius")
    return PlanningGrid(blocked)


def pair_conflict(a0: np.ndarray, a1: np.ndarray, b0: np.ndarray, b1: np.ndarray, d_safe: float) -> bool:
    """Whether two robots moving linearly a0 -> a1 and b0 -> b1 (positions (2,)) over the same
    step come closer than d_safe (continuous)."""
    return bool(closest_approach(np.asarray(a0) - b0, np.asarray(a1) - b1) < d_safe)


def at(path: list[Cell], t: int) -> Cell:
    """Position at step t of a path that parks on its last cell."""
    return path[min(t, len(path) - 1)]


def paths_to_states(grid: PlanningGrid, paths: list[list[Cell]], starts: np.ndarray,
                    goals: np.ndarray) -> np.ndarray:
    """(T, N, 2) synchronised states: every robot from its start to its start cell's centre, the
    grid paths one cell a step (parked robots wait), then every robot from its goal cell's
    centre to its goal point. Time stamps come later (speed limit, lhd.planning.trajectory)."""
    horizon = max(len(p) for p in paths)
    cells = np.array([[at(p, t) for p in paths] for t in range(horizon)])      # (T, N, 2)
    states = grid.centre(cells)
    return np.concatenate([np.asarray(starts, float)[None], states, np.asarray(goals, float)[None]], axis=0)
