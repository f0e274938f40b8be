"""The grid MAPF stand-in for EECBS: bounded-suboptimal conflict-based search with disc conflicts.

EECBS (Li, Ruml, Koenig, AAAI 2021) is conflict-based search whose high level expands, among the
constraint-tree nodes whose cost is within w (1.2) of the lowest, the one with the fewest
conflicts (focal search, as in ECBS), with a bounded-suboptimal low level. This stand-in keeps
that high level (focal search, w = 1.2 by default) and takes its low level from PyPI `pymapf`
(`pymapf.space_time_astar`, constraint-aware space-time A*, here with the exact breadth-first
distance as its heuristic). What it changes is the conflict: pymapf's own solvers (and EECBS)
treat agents as points (same cell, or a swap), but robots here are discs, and two discs in
neighbouring cells of the 32 x 32 grid are closer than d_safe. A conflict here is the first
step at which two agents, moving linearly between cell centres, come closer than d_safe
(lhd.baselines.grid.pair_conflict, the validator's rule); a branch forbids one agent its move
of that step (an edge constraint, or a vertex constraint on a parked agent's goal).

Why not pymapf's LaCAM (measured fast on MovingAI maps): its conflicts are the point conflicts
above, and its paths fail the continuous disc check whenever two robots pass in neighbouring
cells; the search over disc conflicts is the part a fair comparison needs.

On a grid whose cells are at least sqrt(2) d_safe (lhd.baselines.eecbs.safe_grid_size), point
conflicts are enough: there a plan free of vertex and swap conflicts keeps every pair d_safe apart.
`point_cbs` plans there with pymapf's own bounded-suboptimal CBS (`WeightedCBS`, focal search
with the same w) over point conflicts, as EECBS itself plans; 9 robots on a 14 x 14 Room grid in
0.02-0.04 s, where the disc-conflict search above took up to 90 s. But on Room and Shelf at 9
robots (doors one cell wide on that grid) it spent the whole 180 s on some problems that the
official binary solves in 10-30 ms. So the stand-in there is `point_mapf`: the weighted CBS for a
few seconds, then pymapf's LaCAM (Okumura, AAAI 2023; the solver of benchmarks/movingai.py),
complete and fast (those problems in 6-18 ms) with longer paths, for the rest of the budget.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from lhd.baselines.grid import Cell, PlanningGrid, at
from lhd.planning.validation import closest_approach


class MAPFFailure(RuntimeError):
    """No conflict-free grid plan was found (time budget, node limit, or no path)."""


class UnreachableGoal(MAPFFailure):
    """A robot's start cell has no grid path to its goal cell: no solver can plan it."""


def _pymapf_problem(blocked: np.ndarray, starts: list[Cell], goals: list[Cell]):
    """pymapf's MAPFProblem of a grid (blocked (H, W) bool) and its robots, agent k named "r{k}"."""
    import pymapf
    agents = [pymapf.Agent(f"r{k}", tuple(s), tuple(g)) for k, (s, g) in enumerate(zip(starts, goals))]
    return pymapf.MAPFProblem(pymapf.GridMap(np.asarray(blocked).astype(int).tolist()), agents)


def _pymapf_paths(solution, n: int) -> list[list[Cell]]:
    """The n robots' paths (cells) of a pymapf solution of _pymapf_problem."""
    return [[tuple(c) for c in solution.paths[f"r{k}"]] for k in range(n)]


@dataclass
class _Node:
    constraints: list       # agent index -> pymapf Constraints
    paths: list             # agent index -> list of cells
    cost: int
    conflicts: int


def first_conflict(grid: PlanningGrid, paths: list[list[Cell]], d_safe: float):
    """(t, i, j) of the earliest step t -> t+1 at which agents i < j come closer than d_safe, and the
    number of conflicting pairs; (None, 0) when there is none. The starts' cells are given, and two
    of them may already be closer than d_safe: the first step is judged at its end, and on the way
    only where a pair comes closer than it started (a swap, a head-on move), not for starting close.
    Two agents both parked on their goal cells are left to the validator (neither can move)."""
    horizon = max(len(p) for p in paths)
    pos = grid.centre(np.array([[at(p, t) for p in paths] for t in range(horizon + 1)]))   # (T+1, N, 2)
    i, j = np.triu_indices(len(paths), 1)
    d = closest_approach(pos[:-1, i] - pos[:-1, j], pos[1:, i] - pos[1:, j])             # (T, M)
    start, end = (np.linalg.norm(pos[k, i] - pos[k, j], axis=-1) for k in (0, 1))
    d[0] = np.where(d[0] < np.minimum(start, d_safe) - 1e-9, d[0], end)
    lengths = np.array([len(p) for p in paths])
    steps = np.arange(horizon)[:, None]
    parked = (steps >= lengths[i] - 1) & (steps >= lengths[j] - 1)
    bad = (d < d_safe - 1e-9) & ~parked
    if not bad.any():
        return None, 0
    t, m = np.argwhere(bad)[0]
    return (int(t), int(i[m]), int(j[m])), int(bad.any(axis=0).sum())


def goal_distances(grid: PlanningGrid, starts: list[Cell], goals: list[Cell]) -> list[dict[Cell, int]]:
    """Per robot, the breadth-first step counts to its goal cell (PlanningGrid.distances_to: the search's
    exact heuristic; one search per distinct goal, robots sharing a goal share its table); MAPFFailure
    (UnreachableGoal) naming the first robot whose start cell cannot reach its goal."""
    by_goal = {g: grid.distances_to(g) for g in dict.fromkeys(goals)}
    tables = [by_goal[g] for g in goals]
    for k, (s, table) in enumerate(zip(starts, tables)):
        if s not in table:
            raise UnreachableGoal(f"robot {k}: no grid path from its start cell to its goal cell")
    return tables


class FocalCBS:
    """Bounded-suboptimal CBS over disc conflicts (module docstring); `solve` honours a deadline."""

    def __init__(self, grid: PlanningGrid, d_safe: float, weight: float = 1.2, max_nodes: int = 20000):
        import pymapf
        self.grid, self.d_safe, self.weight, self.max_nodes = grid, d_safe, weight, max_nodes
        self._pm = pymapf
        self._map = pymapf.GridMap(grid.blocked.astype(int).tolist())

    def low_level(self, start: Cell, goal: Cell, constraints, table: dict[Cell, int]):
        h = (lambda cell, _goal: float(table.get(cell, 1e9)))
        return self._pm.space_time_astar(self._map, start, goal, constraints=constraints, heuristic=h)

    def _node(self, constraints, paths) -> _Node:
        _, n = first_conflict(self.grid, paths, self.d_safe)
        return _Node(constraints, paths, sum(len(p) - 1 for p in paths), n)

    def _child(self, node: _Node, conflict, agent: int, starts, goals, tables) -> _Node | None:
        t = conflict[0]
        path = node.paths[agent]
        cons = list(node.constraints)
        cons[agent] = node.constraints[agent].copy()
        u, v = at(path, t), at(path, t + 1)
        if t + 1 >= len(path) - 1:
            cons[agent].add_vertex(goals[agent], t + 1)     # parked (or arriving): not on the goal then
        else:
            cons[agent].add_edge(u, v, t + 1)
        new = self.low_level(starts[agent], goals[agent], cons[agent], tables[agent])
        if new is None:
            return None
        paths = list(node.paths)
        paths[agent] = new
        return self._node(cons, paths)

    def solve(self, starts: list[Cell], goals: list[Cell], deadline: float) -> list[list[Cell]]:
        tables = goal_distances(self.grid, starts, goals)
        cons = [self._pm.Constraints() for _ in starts]
        root = self._node(cons, [self.low_level(s, g, c, tb) for s, g, c, tb in zip(starts, goals, cons, tables)])
        open_nodes, expanded = [root], 0
        while open_nodes:
            if time.perf_counter() > deadline:
                raise MAPFFailure(f"time budget spent after {expanded} nodes")
            if expanded >= self.max_nodes:
                raise MAPFFailure(f"node limit {self.max_nodes} reached")
            bound = self.weight * min(n.cost for n in open_nodes)
            k = min((idx for idx, n in enumerate(open_nodes) if n.cost <= bound),
                    key=lambda idx: (open_nodes[idx].conflicts, open_nodes[idx].cost))
            node = open_nodes.pop(k)
            expanded += 1
            conflict, _ = first_conflict(self.grid, node.paths, self.d_safe)
            if conflict is None:
                return node.paths
            for agent in conflict[1:]:
                child = self._child(node, conflict, agent, starts, goals, tables)
                if child is not None:
                    open_nodes.append(child)
        raise MAPFFailure("constraint tree exhausted")


def point_cbs(grid: PlanningGrid, starts: list[Cell], goals: list[Cell], deadline: float,
              weight: float = 1.2, max_nodes: int = 200000) -> list[list[Cell]]:
    """Paths (cells, one per step, each ending on its goal) free of vertex and swap conflicts, by pymapf's
    WeightedCBS (focal search within `weight` of the lowest cost) with a wall-clock budget up to
    `deadline` (time.perf_counter()); MAPFFailure when it finds none. Valid for discs only on a grid of
    cells >= sqrt(2) d_safe (module docstring)."""
    import pymapf
    tables = dict(zip(goals, goal_distances(grid, starts, goals)))
    budget = deadline - time.perf_counter()
    if budget <= 0:
        raise MAPFFailure("time budget spent before the search")
    problem = _pymapf_problem(grid.blocked, starts, goals)
    exact = lambda cell, goal: float(tables[goal].get(cell, 1e9))     # noqa: E731  (the BFS distance)
    solution = pymapf.WeightedCBS(weight=weight, heuristic=exact, max_expansions=max_nodes,
                                  time_limit=budget).solve(problem)
    if solution is None or not solution.paths:
        spent = time.perf_counter() > deadline
        raise MAPFFailure("time budget spent" if spent else f"no conflict-free plan within {max_nodes} nodes")
    return _pymapf_paths(solution, len(starts))


def lacam(blocked: np.ndarray, starts: list[Cell], goals: list[Cell], time_limit: float) -> list[list[Cell]]:
    """Paths (cells, one per step, each ending on its goal) free of vertex and swap conflicts, by pymapf's
    LaCAM within `time_limit` seconds; blocked (H, W) bool, cells (row, col). MAPFFailure when it finds
    none. Valid for discs only on a grid of cells >= sqrt(2) d_safe (module docstring)."""
    import pymapf
    if time_limit <= 0:
        raise MAPFFailure("time budget spent before the search")
    try:
        solution = pymapf.LaCAM(time_limit=time_limit).solve(_pymapf_problem(blocked, starts, goals))
    except Exception as e:                      # noqa: BLE001 - pymapf raises its own errors for no solution
        raise MAPFFailure(f"LaCAM found no plan ({type(e).__name__}: {e})"[:200]) from None
    if solution is None or not solution.paths:
        raise MAPFFailure("LaCAM found no plan within the budget")
    paths = _pymapf_paths(solution, len(starts))
    if any(p[-1] != tuple(g) for p, g in zip(paths, goals)):
        raise MAPFFailure("LaCAM returned a plan that leaves a robot off its goal")
    return paths


def point_mapf(grid: PlanningGrid, starts: list[Cell], goals: list[Cell], deadline: float,
               cbs_seconds: float = 5.0, weight: float = 1.2) -> tuple[list[list[Cell]], str]:
    """(paths, the solver that found them): point_cbs for at most `cbs_seconds` (bounded-suboptimal, as
    EECBS), then lacam for the rest of the budget up to `deadline` (time.perf_counter()); MAPFFailure
    when neither finds a plan, UnreachableGoal at once when a robot has no grid path (LaCAM is not
    tried). Point conflicts: for a safe grid only (module docstring)."""
    try:
        return point_cbs(grid, starts, goals, min(deadline, time.perf_counter() + cbs_seconds), weight), "weighted-cbs"
    except UnreachableGoal:
        raise
    except MAPFFailure:
        pass
    return lacam(grid.blocked, starts, goals, deadline - time.perf_counter()), "lacam"
