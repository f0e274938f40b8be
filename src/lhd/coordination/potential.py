"""Each robot's cost-to-go from its own score field: the field's navigation potential on the grid.

By Varadhan's formula the heat kernel's log-gradient at small t points along the geodesic to the
goal, -4 t log u -> d^2 (the paper's Eq. 1 read backwards), so the unit direction of the smallest
level's score, s_hat, is the direction a robot should go. A move x -> y of length l is priced

    w(x -> y) = l (1 + lambda (1 - s_hat(x) . (y - x) / l))            (lambda = field_weight)

(l along the field, up to (1 + 2 lambda) l against it, (1 + lambda) l where the field is silent),
and the potential h(x) is the cheapest total price from x to a goal cell (Dijkstra on the grid).
Where the field is the exact geodesic one, h is the grid's geodesic distance; where it bends, h
bends with it. h has no minimum but the goals (a Dijkstra distance), so a robot that follows it
never stops at a spurious sink, and a goal that the field's obstacles seal off has h = inf from
outside: the robot goes to an instance it can reach, as the heat does.

The goals themselves come from the field: with the oracle the goal instances (the heat's sources);
with the learned field the minima of the smallest level's field on each region the grounding head
marks (field_sinks).
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage, sparse
from scipy.sparse.csgraph import dijkstra

from lhd.coordination.grid import MOVES, WAIT, CoordinationGrid
from lhd.fields import ScoreFields
from lhd.geometry.grid import cell_of_point, cell_size, grid_to_world
from lhd.geometry.readout import bilinear

SILENT = 1e-9           # |s| below this (units^-1): the field gives no direction there
NEAR_REGION = 1         # field cells: how near the grounding head's goal map a minimum of the field may lie
SMALL_REGION = 16       # field cells: a goal region this small may miss its object by NEAR_REGION cells


def field_directions(score0: np.ndarray, grid: CoordinationGrid) -> np.ndarray:
    """(K, n, 2) unit directions of the smallest level's score (K, H, W, 2) at the grid's cell
    centres (bilinear read-out), zero where the field is silent."""
    k = score0.shape[0]
    n = len(grid.centres)
    s = bilinear(score0, np.repeat(np.arange(k), n), np.tile(grid.centres, (k, 1))).reshape(k, n, 2)
    mag = np.linalg.norm(s, axis=-1, keepdims=True)
    return np.where(mag > SILENT, s / np.maximum(mag, SILENT), 0.0)


def move_prices(grid: CoordinationGrid, direction: np.ndarray, field_weight: float,
                wall_band: float = 0.0) -> sparse.csr_matrix:
    """(n, n) sparse prices w(x -> y) of the grid's moves (module docstring) for one field's
    directions (n, 2); wall_band > 0 (units): a move into a cell whose clearance exceeds the least
    free cell's by less than wall_band costs up to twice as much (obstacles known only from the image:
    the path keeps off their estimated edges where that is cheap)."""
    n = len(grid.centres)
    least = grid.clearance[grid.free].min() if wall_band > 0 else 0.0
    rows, cols, vals = [], [], []
    for m in range(len(MOVES)):
        if m == WAIT:
            continue
        x = np.flatnonzero(grid.neighbours[:, m] >= 0)
        y = grid.neighbours[x, m]
        step = grid.centres[y] - grid.centres[x]
        l = grid.lengths[m]
        along = (direction[x] * step).sum(-1) / l
        price = l * (1.0 + field_weight * (1.0 - along))
        if wall_band > 0:
            near = grid.clearance[y] - least
            price = price * (1.0 + np.clip(1.0 - near / wall_band, 0.0, 1.0))
        rows.append(x), cols.append(y), vals.append(price)
    return sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))


def navigation_potential(prices: sparse.csr_matrix, goal_cells: np.ndarray, each: bool = False) -> np.ndarray:
    """Cost-to-go (n,) to the nearest of the goal cells (m,) under the move prices (units), inf where
    no goal can be reached; each=True: (m, n), one potential per goal cell."""
    goal_cells = np.asarray(goal_cells, dtype=int)
    if not len(goal_cells):
        return np.full((0, prices.shape[0]) if each else prices.shape[0], np.inf)
    return dijkstra(prices.T.tocsr(), directed=True, indices=goal_cells, min_only=not each)


def field_sinks(fields: ScoreFields, k: int, exact: bool, tol: float, descent_steps: int = 30) -> np.ndarray:
    """(m, 2) goal points of target k from the field alone. exact (fields solved from the scene's own
    goal positions, the oracle): the heat's sources. Learned: the field's sinks. Candidates are the
    cells of least smallest-level |sigma s| on each region of the grounding head's goal map, and the
    field's local minima off the obstacles within NEAR_REGION cells of that map (its region of an
    instance may be too small or shifted; far from it a minimum is not the instruction's object);
    each is refined by a noise-free descent (descend) and kept where the field vanishes there
    (sigma_min^2 |s| < tol units: a robot comes to rest), flows in from every side (a sink, not a
    saddle in a door) and lies on the goal map, or within NEAR_REGION cells of one of its regions
    smaller than SMALL_REGION cells (a region that small may be off its object by a cell). A sink
    just off a larger region is dropped: next to an object of another instruction the field can run
    out of the region into that object's well, a mix-up the goal map does not make (Table III's
    crowded scenes). Sinks within a cell of each other are one. Where no region keeps a sink, the
    regions' centroids are the goals (region_centres); where the goal map has no region for the
    instruction (a wording the grounding head does not know), every sink of the field counts."""
    if exact:
        return np.asarray(fields.sources[k], dtype=float).reshape(-1, 2)
    s0 = fields.score[0, k]                                              # (H, W, 2)
    strength = np.linalg.norm(s0, axis=-1) * fields.sigma[0]
    if fields.obstacles is not None:
        strength = np.where(fields.obstacles, np.inf, strength)
    minima = (strength == ndimage.minimum_filter(strength, size=3)) & np.isfinite(strength)
    regions, count, allowed = None, 0, None
    if fields.goal_regions is not None and fields.goal_regions[k].any():   # a minimum counts near the map only
        own = fields.goal_regions[k]
        minima &= ndimage.binary_dilation(own, iterations=NEAR_REGION)
        regions, count = ndimage.label(own)
        sizes = np.bincount(regions.ravel(), minlength=count + 1)
        small = (sizes < SMALL_REGION)[regions] & own
        allowed = own | ndimage.binary_dilation(small, iterations=NEAR_REGION)
    cells = [np.argwhere(minima)]
    for label in range(1, count + 1):
        inside = np.where(regions == label, strength, np.inf)
        if np.isfinite(inside).any():
            cells.append(np.array([np.unravel_index(np.argmin(inside), inside.shape)]))
    cell = cell_size(fields.shape)[0]
    starts = grid_to_world(np.concatenate(cells).astype(float), strength.shape)
    points: list[np.ndarray] = []
    if len(starts):
        x = descend(fields, k, starts, descent_steps)
        keep = is_sink(fields, k, x, tol, cell)
        if allowed is not None:
            keep &= allowed[cell_index(x, allowed.shape)]
        for p in x[keep]:
            if all(np.linalg.norm(p - q) > cell for q in points):
                points.append(p)
    if not points and count:
        points = region_centres(regions, count, strength)
    return np.array(points).reshape(-1, 2)


def cell_index(x: np.ndarray, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols) of the cells holding points x (m, 2), clipped to the grid: an index into (H, W)."""
    return tuple(cell_of_point(x, shape).T)


def region_centres(regions: np.ndarray, count: int, strength: np.ndarray) -> list[np.ndarray]:
    """The centroids (2,) of the labelled regions 1..count of `regions` (H, W) whose cell is off the
    obstacles (finite `strength`)."""
    out = []
    for label in range(1, count + 1):
        centre = grid_to_world(np.array([ndimage.center_of_mass(regions == label)]), regions.shape)
        if np.isfinite(strength[cell_index(centre, regions.shape)]).all():
            out.append(centre[0])
    return out


def bare_region_centres(fields: ScoreFields, k: int, sinks: np.ndarray) -> np.ndarray:
    """(m, 2) the centroids of target k's goal-map regions (learned field) that hold none of its sinks
    (m', 2), within NEAR_REGION cells, off the obstacles: instances the grounding head marks whose field
    has no sink. Goals only for robots that found no slot otherwise (lhd.coordination.prioritised): as
    goals for every robot they fixed 16 of 71 failed Table III problems and broke 2 of 41 that succeeded."""
    if fields.goal_regions is None or not fields.goal_regions[k].any():
        return np.zeros((0, 2))
    regions, count = ndimage.label(fields.goal_regions[k])
    near = ndimage.grey_dilation(regions, size=2 * NEAR_REGION + 1)      # a sink just off its region holds it
    held = set(near[cell_index(np.asarray(sinks).reshape(-1, 2), regions.shape)].tolist())
    free = np.zeros(regions.shape) if fields.obstacles is None else np.where(fields.obstacles, np.inf, 0.0)
    bare = np.where(np.isin(regions, sorted(held)), 0, regions)
    bare, count = ndimage.label(bare > 0)
    return np.array(region_centres(bare, count, free)).reshape(-1, 2)


def is_sink(fields: ScoreFields, k: int, x: np.ndarray, tol: float, cell: float) -> np.ndarray:
    """(m,) whether target k's smallest-level field vanishes at each point of x (m, 2)
    (sigma_min^2 |s| < tol) and points back toward it from a cell away on all four sides."""
    side = cell * np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    around = x[:, None] + side[None]                                                    # (m, 4, 2)
    s = bilinear(fields.score[0], np.full(len(x), k), x)
    s_around = bilinear(fields.score[0], np.full(4 * len(x), k), around.reshape(-1, 2)).reshape(-1, 4, 2)
    inward = ((s_around * -side[None]).sum(-1) > 0).all(axis=1)
    return (np.linalg.norm(s, axis=1) * fields.sigma[0] ** 2 < tol) & inward


def descend(fields: ScoreFields, k: int, x: np.ndarray, steps: int) -> np.ndarray:
    """Points x (m, 2) moved `steps` times along sigma_min^2 s / 2 of target k's smallest level (each
    step at most half a field cell): the bottom of the field's well near each."""
    cap = 0.5 * cell_size(fields.shape)[0]
    x = np.array(x, dtype=float)
    target = np.full(len(x), k)
    for _ in range(steps):
        step = 0.5 * fields.sigma[0] ** 2 * bilinear(fields.score[0], target, x)
        norm = np.linalg.norm(step, axis=1, keepdims=True)
        x = x + np.where(norm <= cap, step, step * cap / np.maximum(norm, 1e-300))
    return x
