"""The grid MAPF stand-in for EECBS: bounded-suboptimal conflict-based search with disc conflicts.

EECBS (Li, Ruml, Koenig, AAAI 2021) is conflict-based search whose high level expands, among the
constraint-tree nodes whose cost is within w (1.2) of the lowest lower bound, the one with the
fewest conflicts (focal search, as in ECBS), and whose low level is bounded-suboptimal too. The
stand-in is ECBS (Barer, Sharon, Stern, Felner, SoCS 2014) at both levels: the high level above,
and a space-time low level (`focal_astar`) that, among the paths within w of the agent's lower
bound, prefers the one with the fewest conflicts with the other agents' current paths, which is
what keeps the constraint tree small. EECBS's further parts (explicit estimation, bypassing,
prioritised conflicts, symmetry reasoning) are not written here. Without corridor reasoning the
search can stall where robots cross a door two cells wide from both sides (11 of Table II's 1,440
problems spent the 180 s so), so after `search_seconds` (10 s) the stand-in falls back to
prioritised planning with the same low level, the others' paths as obstacles (`FocalCBS.prioritised`;
those 11 in about 50 ms), as the safe-grid stand-in falls back to LaCAM. Until 2026-12-25 the low level was
PyPI pymapf's plain space-time A* (`pymapf.space_time_astar`): on 12 Room problems with 9 robots
it spent 20 s on 8 of them, where this one solves 11 in 0.02-0.4 s.
What the stand-in changes is the conflict: pymapf's own solvers (and EECBS)
treat agents as points (same cell, or a swap), but robots here are discs, and two discs in
neighbouring cells of the 32 x 32 grid are closer than d_safe. A conflict here is the first
step at which two agents, moving linearly between cell centres, come closer than d_safe
(lhd.baselines.grid.pair_conflict, the validator's rule); a branch forbids one agent its move
of that step (an edge constraint, or a vertex constraint on its goal when it parks or arrives there). The low
level's count of conflicts is cheaper (`conflict_table`: end-of-step cells within d_safe of
another agent's); the high level judges with the exact rule.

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

import heapq
import itertools
import math
import time
from dataclasses import dataclass

import numpy as np

from lhd.baselines.grid import Cell, PlanningGrid, at
from lhd.geometry.grid import cell_size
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


@dataclass(frozen=True)
class Constraints:
    """One agent's constraint-tree constraints: vertex (cell, t) it may not occupy at step t, and edge
    (u, v, t) moves u -> v arriving at step t it may not make (a wait is the move u -> u)."""
    vertex: frozenset = frozenset()
    edge: frozenset = frozenset()

    def forbid_vertex(self, cell: Cell, t: int) -> "Constraints":
        return Constraints(self.vertex | {(cell, t)}, self.edge)

    def forbid_edge(self, u: Cell, v: Cell, t: int) -> "Constraints":
        return Constraints(self.vertex, self.edge | {(u, v, t)})

    def parks_from(self, goal: Cell) -> int:
        """The last step at which a constraint bars the agent from ending on `goal`: a path may end there
        at this step or later, its arrival checked against the constraints like any move."""
        times = [t for c, t in self.vertex if c == goal] + [t for u, v, t in self.edge if u == v == goal]
        return max(times, default=0)

    @property
    def last(self) -> int:
        return max([t for _, t in self.vertex] + [t for *_, t in self.edge], default=0)


def disc_offsets(grid: PlanningGrid, d_safe: float) -> list[tuple[int, int]]:
    """Cell offsets (dr, dc) whose centres are closer than d_safe: two robots that end a step that far
    apart conflict (the neighbouring cells of the module docstring, for d_safe = 0.1 on 32 x 32)."""
    cell = cell_size(grid.shape)[0]
    reach = int(np.ceil(d_safe / cell))
    return [(dr, dc) for dr in range(-reach, reach + 1) for dc in range(-reach, reach + 1)
            if np.hypot(dr, dc) * cell < d_safe - 1e-9]


def grid_moves(grid: PlanningGrid) -> dict[Cell, list[Cell]]:
    """Per free cell, the cells one step reaches: itself first (a wait), then its free 4-neighbours."""
    cells = [(int(r), int(c)) for r, c in np.argwhere(~grid.blocked)]
    return {cell: [cell] + grid.neighbours(cell) for cell in cells}


def conflict_table(paths: list[list[Cell]], offsets) -> list[dict[Cell, int]]:
    """Per step t, how many of these paths end step t within d_safe of each cell (after its last step a
    path parks on its last cell): the low level's count of conflicts with the other agents."""
    horizon = max((len(p) for p in paths), default=1)
    table = [dict() for _ in range(horizon)]
    for path in paths:
        for t in range(horizon):
            r, c = at(path, t)
            counts = table[t]
            for dr, dc in offsets:
                key = (r + dr, c + dc)
                counts[key] = counts.get(key, 0) + 1
    return table


def focal_astar(moves: dict[Cell, list[Cell]], start: Cell, goal: Cell, cons: Constraints,
                h: dict[Cell, int], table: list[dict[Cell, int]], weight: float, deadline: float,
                avoid: bool = False):
    """ECBS's low level (Barer et al., SoCS 2014): space-time search that expands, among the open nodes
    whose f = t + h is within `weight` of the lowest, the one with the fewest conflicts with the other
    agents' paths (`table`), the path ending once the agent can park on its goal (its conflicts while
    parked counted). moves: cell -> the cells one step reaches (itself first: a wait); h: the exact
    breadth-first distance. (path, lower bound on the cost of any path under these constraints), or
    None where no path exists within the horizon. MAPFFailure when the deadline passes. avoid: the
    others' paths are obstacles (prioritised planning): no step may end within d_safe of one."""
    if start not in h:
        return None
    last, park = len(table) - 1, cons.parks_from(goal)
    horizon = cons.last + len(h) + 1
    count = lambda cell, t: table[min(t, last)].get(cell, 0)                     # noqa: E731
    nodes = [(start, 0, 0, -1, False)]                 # (cell, t, conflicts, parent, terminal)
    best = {(start, 0): (0, 0)}                        # state -> (fewest conflicts, its node)
    open_f, focal, pending = [(h[start], 0)], [], [(h[start], 0)]
    dead = [False]
    bound, expanded = -1.0, 0

    def push(cell, t, conflicts, parent, terminal=False):
        f = t + h[cell]
        nodes.append((cell, t, conflicts, parent, terminal))
        dead.append(False)
        i = len(nodes) - 1
        heapq.heappush(open_f, (f, i))
        if f <= bound:
            heapq.heappush(focal, (conflicts, f, -t, i))
        else:
            heapq.heappush(pending, (f, i))

    def park_node(i):
        cell, t, conflicts, _, _ = nodes[i]
        tail = sum(count(goal, s) for s in range(t + 1, last + 1))     # while the others still move
        if not (avoid and tail):
            push(cell, t, conflicts + tail, i, terminal=True)

    if start == goal and park == 0:
        park_node(0)
    while True:
        while open_f and dead[open_f[0][1]]:
            heapq.heappop(open_f)
        if not open_f:
            return None
        f_min = open_f[0][0]
        if weight * f_min > bound:
            bound = weight * f_min
            while pending and pending[0][0] <= bound:
                f, i = heapq.heappop(pending)
                if not dead[i]:
                    heapq.heappush(focal, (nodes[i][2], f, -nodes[i][1], i))
        _, _, _, i = heapq.heappop(focal)
        if dead[i]:
            continue
        dead[i] = True
        cell, t, conflicts, _, terminal = nodes[i]
        if terminal:
            path = []
            while i >= 0:
                path.append(nodes[i][0])
                i = nodes[i][3]
            return path[::-1][:-1] or [start], f_min           # the terminal copy repeats its parent's cell
        expanded += 1
        if expanded % 512 == 0 and time.perf_counter() > deadline:
            raise MAPFFailure("time budget spent in the low level")
        if t >= horizon:
            continue
        for nxt in moves[cell]:
            s = t + 1
            if (nxt, s) in cons.vertex or (cell, nxt, s) in cons.edge:
                continue
            c = conflicts + count(nxt, s)
            if avoid and c:
                continue
            seen = best.get((nxt, s))
            if seen is not None:
                if seen[0] <= c:
                    continue
                dead[seen[1]] = True                   # the same state with more conflicts
            push(nxt, s, c, i)
            best[(nxt, s)] = (c, len(nodes) - 1)
            if nxt == goal and s >= park:
                park_node(len(nodes) - 1)


@dataclass
class _Node:
    constraints: list       # agent index -> Constraints
    paths: list             # agent index -> list of cells
    bounds: list            # agent index -> the low level's lower bound on its cost
    cost: int
    conflicts: int


def close_goals(grid: PlanningGrid, starts: list[Cell], goals: list[Cell], d_safe: float) -> None:
    """MAPFFailure naming the first two robots whose goal cells are closer than d_safe: whichever arrives
    second conflicts with the other parked there, so no grid plan exists (unless both start on them).
    On a coarse grid two goals d_safe apart can snap to neighbouring cells."""
    centres = grid.centre(np.array(goals))
    for i, j in zip(*np.triu_indices(len(goals), 1)):
        if np.linalg.norm(centres[i] - centres[j]) < d_safe - 1e-9 and not (starts[i] == goals[i] and starts[j] == goals[j]):
            raise MAPFFailure(f"the goal cells of robots {i} and {j} are closer than d_safe on the grid")


class FocalCBS:
    """ECBS over disc conflicts (module docstring): focal search at both levels, then prioritised
    planning where it stalls; `solve` honours a deadline (time.perf_counter())."""
    name = "ecbs+prioritised"           # the solver its rows name, and their resume setting

    def __init__(self, grid: PlanningGrid, d_safe: float, weight: float = 1.2, max_nodes: int = 20000,
                 search_seconds: float = 10.0):
        if weight < 1.0:
            raise ValueError(f"the suboptimality weight must be at least 1, got {weight}")
        self.grid, self.d_safe, self.weight, self.max_nodes = grid, d_safe, weight, max_nodes
        self.search_seconds, self.solved_by = search_seconds, ""
        self.offsets = disc_offsets(grid, d_safe)
        self.moves = grid_moves(grid)

    def low_level(self, agent: int, paths: list, start: Cell, goal: Cell, cons: Constraints,
                  h: dict[Cell, int], deadline: float):
        """(path, lower bound) of `agent` against the other agents' `paths` (None: not planned yet)."""
        others = [p for k, p in enumerate(paths) if k != agent and p is not None]
        return focal_astar(self.moves, start, goal, cons, h, conflict_table(others, self.offsets),
                           self.weight, deadline)

    def _node(self, constraints, paths, bounds) -> _Node:
        _, n = first_conflict(self.grid, paths, self.d_safe)
        return _Node(constraints, paths, bounds, sum(len(p) - 1 for p in paths), n)

    def _child(self, node: _Node, conflict, agent: int, starts, goals, tables, deadline) -> _Node | None:
        t = conflict[0]
        path = node.paths[agent]
        u, v = at(path, t), at(path, t + 1)
        cons = list(node.constraints)
        if t + 1 >= len(path) - 1:
            cons[agent] = cons[agent].forbid_vertex(goals[agent], t + 1)    # parked (or arriving): not on the goal then
        else:
            cons[agent] = cons[agent].forbid_edge(u, v, t + 1)
        found = self.low_level(agent, node.paths, starts[agent], goals[agent], cons[agent], tables[agent], deadline)
        if found is None:
            return None
        paths, bounds = list(node.paths), list(node.bounds)
        paths[agent], bounds[agent] = found
        return self._node(cons, paths, bounds)

    def solve(self, starts: list[Cell], goals: list[Cell], deadline: float) -> list[list[Cell]]:
        """ECBS for up to `search_seconds`, then prioritised planning in other orders until `deadline`
        (time.perf_counter()); `self.solved_by` says which planned."""
        tables = goal_distances(self.grid, starts, goals)
        close_goals(self.grid, starts, goals, self.d_safe)
        try:
            self.solved_by = "ecbs"
            return self.search(starts, goals, tables, min(deadline, time.perf_counter() + self.search_seconds))
        except MAPFFailure as e:
            if time.perf_counter() >= deadline:
                raise
            first = e
        self.solved_by = "prioritised"
        return self.prioritised(starts, goals, tables, deadline, first)

    def prioritised(self, starts, goals, tables, deadline: float, failure: MAPFFailure,
                    max_orders: int = 48) -> list[list[Cell]]:
        """Prioritised planning (Erdmann and Lozano-Perez 1987): each robot in turn takes the shortest
        path whose steps end d_safe from the robots before it (`focal_astar(avoid=True)`); the given
        order first, then the farthest-first order, then others (every order of a small team, random
        ones of a larger), at most `max_orders`, until a plan passes first_conflict; MAPFFailure (naming
        the ECBS `failure` too) when none does or `deadline` (time.perf_counter()) passes."""
        n = len(starts)
        for tried, order in enumerate(self._orders(starts, tables, max_orders)):
            paths: list = [None] * n
            try:
                for k in order:
                    others = [p for p in paths if p is not None]
                    found = focal_astar(self.moves, starts[k], goals[k], Constraints(), tables[k],
                                        conflict_table(others, self.offsets), 1.0, deadline, avoid=True)
                    if found is None:
                        break
                    paths[k] = found[0]
                else:
                    if first_conflict(self.grid, paths, self.d_safe)[0] is None:
                        return paths
            except MAPFFailure as e:
                raise MAPFFailure(f"{failure}; then prioritised planning: {e} in order {tried + 1}") from None
            if time.perf_counter() > deadline:
                raise MAPFFailure(f"{failure}; then prioritised planning: time budget spent after {tried + 1} orders")
        raise MAPFFailure(f"{failure}; then prioritised planning found no plan in {tried + 1} orders")

    @staticmethod
    def _orders(starts, tables, max_orders: int):
        """The robots' planning orders for `prioritised`, each once."""
        n = len(starts)
        first = [tuple(range(n)), tuple(sorted(range(n), key=lambda k: -tables[k][starts[k]]))]
        rest = (itertools.permutations(range(n)) if math.factorial(n) <= max_orders else
                (tuple(int(k) for k in np.random.default_rng(i).permutation(n)) for i in range(100 * max_orders)))
        seen: set = set()
        for order in itertools.chain(first, rest):
            if order not in seen:
                seen.add(order)
                yield order
                if len(seen) >= max_orders:
                    return

    def search(self, starts: list[Cell], goals: list[Cell], tables, deadline: float) -> list[list[Cell]]:
        """ECBS until `deadline`: the high level over disc conflicts, focal_astar below it."""
        cons = [Constraints() for _ in starts]
        paths, bounds = [None] * len(starts), [0] * len(starts)
        for k in range(len(starts)):                    # each agent avoiding the ones planned before it
            paths[k], bounds[k] = self.low_level(k, paths, starts[k], goals[k], cons[k], tables[k], deadline)
        open_nodes, expanded = [self._node(cons, paths, bounds)], 0
        while open_nodes:
            if time.perf_counter() > deadline:
                raise MAPFFailure(f"time budget spent after {expanded} nodes")
            if expanded >= self.max_nodes:
                raise MAPFFailure(f"node limit {self.max_nodes} reached")
            bound = self.weight * min(sum(n.bounds) for n in open_nodes)
            k = min((idx for idx, n in enumerate(open_nodes) if n.cost <= bound),
                    key=lambda idx: (open_nodes[idx].conflicts, open_nodes[idx].cost), default=None)
            if k is None:                               # the lowest-bound node is always within its bound
                k = min(range(len(open_nodes)), key=lambda idx: sum(open_nodes[idx].bounds))
            node = open_nodes.pop(k)
            expanded += 1
            conflict, _ = first_conflict(self.grid, node.paths, self.d_safe)
            if conflict is None:
                return node.paths
            for agent in conflict[1:]:
                child = self._child(node, conflict, agent, starts, goals, tables, deadline)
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
