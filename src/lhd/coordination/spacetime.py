"""Space-time search for one robot among robots already planned (prioritised planning).

Robots are discs: two are in conflict when their centres come closer than D = slack * d_safe at
any instant, moving linearly between waypoints over a step, the validator's rule. `Reservations`
holds the planned robots' positions at every step (a finished robot stays on its goal for good)
and two masks per step over the grid: `hard`, the cells whose centre lies within D of a planned
robot (a robot there is in conflict at that instant), and `soft`, within sqrt(D^2 + delta^2)
where delta bounds a step's length. A move whose two ends lie outside every soft disc cannot
conflict mid-step (two positions at least sqrt(D^2 + delta^2) from the other robot, joined by a
relative chord no longer than 2 delta, stay at least D from it); a move that touches a soft disc
is checked exactly (closest_approach against every planned robot). A third mask, `still`, marks the
cells where a robot standing at the centre over step t -> t+1 comes within D of a planned robot
(exact), which makes a cell's safe intervals (safe_intervals).

`space_time_astar` finds the cheapest conflict-free sequence of grid moves and waits from the
start point to the goal point under the robot's cost-to-go (lhd.coordination.potential), and
only ends where it can then stay on its goal without conflict for the rest of the plan; the start
and goal points join the grid by clear legs only (CoordinationGrid.legs), and without one there is no
plan. `safe_interval_astar` finds the same kind of plan by safe-interval path planning (SIPP,
Phillips & Likhachev, ICRA 2011): its states are (cell, safe interval) with the earliest arrival, not
(cell, step), so a robot that waits for a corridor to clear is one state, not one per step.
"""
from __future__ import annotations

import heapq
import itertools

import numpy as np

from lhd.coordination.grid import CoordinationGrid
from lhd.geometry.grid import world_to_grid
from lhd.planning.validation import closest_approach

START, GOAL = -1, -2       # the two off-grid nodes: the exact start and goal points
UNBOUNDED = 1 << 40        # the end of a safe interval that lasts past the plan's horizon


class Reservations:
    """The robots planned so far (module docstring)."""

    def __init__(self, grid: CoordinationGrid, d_safe: float, delta: float):
        self.grid, self.d_hard = grid, d_safe
        self.d_soft = float(np.hypot(d_safe, delta))
        n = len(grid.centres)
        self.hard = np.zeros((1, n), bool)
        self.soft = np.zeros((1, n), bool)
        self.still = np.zeros((1, n), bool)
        self.positions = np.zeros((1, 0, 2))           # (T, M, 2); the last step holds for every later one
        self.soft_of: list[dict[int, list[int]]] = [{}]   # per step: cell -> the planned robots whose soft disc holds it
        self.rows: list = [[]]                          # positions as plain Python lists, (T, M, 2)
        self.touched = np.zeros(n, bool)                # cells some hard or still mark falls on, at any step

    @property
    def horizon(self) -> int:
        return len(self.hard)

    def hard_at(self, t: int) -> np.ndarray:
        return self.hard[min(t, len(self.hard) - 1)]

    def soft_at(self, t: int) -> np.ndarray:
        return self.soft[min(t, len(self.soft) - 1)]

    def at(self, t: int) -> np.ndarray:
        return self.positions[min(t, len(self.positions) - 1)]

    def _stamp(self, t0: int, points: np.ndarray) -> None:
        """Mark, for steps t0, t0 + 1, ..., the cells whose centres lie within the hard and soft radii
        of the points (T, 2), one point per step."""
        h, w = self.grid.shape
        cell = self.grid.cell
        step = float(np.linalg.norm(np.diff(points, axis=0), axis=1).max(initial=0.0))
        reach = int(np.ceil(max(self.d_soft, self.d_hard + step) / cell)) + 1
        off = np.arange(-reach, reach + 1)
        dr, dc = (a.ravel() for a in np.meshgrid(off, off, indexing="ij"))
        rc = np.round(world_to_grid(points, self.grid.shape)).astype(int)                 # (T, 2)
        rows, cols = rc[:, :1] + dr[None], rc[:, 1:] + dc[None]                            # (T, S)
        inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
        flat = np.where(inside, rows.clip(0, h - 1) * w + cols.clip(0, w - 1), 0)
        dist = np.linalg.norm(self.grid.centres[flat] - points[:, None], axis=-1)
        steps = np.broadcast_to(np.arange(t0, t0 + len(points))[:, None], flat.shape)
        hard, soft = inside & (dist < self.d_hard), inside & (dist < self.d_soft)
        self.hard[steps[hard], flat[hard]] = True
        self.soft[steps[soft], flat[soft]] = True
        self.touched[flat[hard]] = True
        robot = self.positions.shape[1] - 1
        for t, c in zip(steps[soft].tolist(), flat[soft].tolist()):
            self.soft_of[t].setdefault(c, []).append(robot)
        # still: standing at a centre while the point moves to the next step's (the last one holds)
        nxt = np.concatenate([points[1:], points[-1:]])
        near = inside & (dist < self.d_hard + np.linalg.norm(nxt - points, axis=1)[:, None])
        t_idx, s_idx = np.nonzero(near)
        cells = flat[t_idx, s_idx]
        gap = closest_approach(self.grid.centres[cells] - points[t_idx], self.grid.centres[cells] - nxt[t_idx])
        hit = gap < self.d_hard
        self.still[steps[t_idx[hit], s_idx[hit]], cells[hit]] = True
        self.touched[cells[hit]] = True

    def add(self, path: np.ndarray) -> None:
        """Reserve a robot's positions (T, 2), one per step from step 0; it stays at the last after."""
        extra = len(path) - len(self.hard)
        if extra > 0:
            self.hard = np.concatenate([self.hard, np.repeat(self.hard[-1:], extra, 0)])
            self.soft = np.concatenate([self.soft, np.repeat(self.soft[-1:], extra, 0)])
            self.still = np.concatenate([self.still, np.repeat(self.still[-1:], extra, 0)])
            self.positions = np.concatenate([self.positions, np.repeat(self.positions[-1:], extra, 0)])
            last = self.soft_of[-1]
            self.soft_of += [{c: list(who) for c, who in last.items()} for _ in range(extra)]
            self.rows += [list(self.rows[-1]) for _ in range(extra)]
        full = np.concatenate([path, np.repeat(path[-1:], len(self.hard) - len(path), 0)])
        self.positions = np.concatenate([self.positions, full[:, None]], axis=1)
        for row, point in zip(self.rows, full.tolist()):
            row.append(point)
        self._stamp(0, full)

    def moves_ok(self, a: np.ndarray, b: np.ndarray, t: int) -> np.ndarray:
        """(m,) whether a robot moving from a (2,) to each of b (m, 2) over step t -> t+1 stays D from
        every planned robot (exact)."""
        if self.positions.shape[1] == 0:
            return np.ones(len(b), bool)
        d0 = (a - self.at(t))[None]                                   # (1, M, 2)
        d1 = b[:, None] - self.at(t + 1)[None]                        # (m, M, 2)
        return closest_approach(np.broadcast_to(d0, d1.shape), d1).min(axis=1) >= self.d_hard

    def move_ok(self, a_cell: int, b_cell: int, a: tuple, b: tuple, t: int) -> bool:
        """Whether a robot moving from cell a_cell at point a (x, y) to b_cell at b over step t -> t+1 stays
        D from every planned robot (exact): only the robots whose soft discs hold a at t or b at t+1 can
        come closer (module docstring), each checked in plain Python."""
        last = len(self.rows) - 1
        t0, t1 = (t, t + 1) if t < last else (last, last)
        now, then = self.rows[t0], self.rows[t1]
        d2 = self.d_hard * self.d_hard
        for who in (self.soft_of[t0].get(a_cell, ()), self.soft_of[t1].get(b_cell, ())):
            for j in who:
                (px, py), (qx, qy) = now[j], then[j]
                d0x, d0y = a[0] - px, a[1] - py
                vx, vy = b[0] - qx - d0x, b[1] - qy - d0y
                va, vb, vc = vx * vx + vy * vy, d0x * vx + d0y * vy, d0x * d0x + d0y * d0y
                gap = vc - vb * vb / va if vb < 0 and va + vb > 0 else min(vc, va + 2 * vb + vc)
                if gap < d2:
                    return False
        return True

    def point_steps(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(hard (T,), still (T,)) of a point p (2,) off the grid's centres, as the masks hold them for
        a centre (exact)."""
        if self.positions.shape[1] == 0:
            return np.zeros(self.horizon, bool), np.zeros(self.horizon, bool)
        d = p - self.positions                                        # (T, M, 2)
        nxt = np.concatenate([d[1:], d[-1:]])
        return (np.linalg.norm(d, axis=-1).min(axis=1) < self.d_hard,
                closest_approach(d, nxt).min(axis=1) < self.d_hard)

    def stay_ok(self, p: np.ndarray, t: int) -> bool:
        """Whether a robot standing at p from step t on stays D from every planned robot (exact)."""
        if self.positions.shape[1] == 0:
            return True
        later = self.positions[min(t, len(self.positions) - 1):]
        if len(later) == 1:
            return bool(np.linalg.norm(p - later[0], axis=-1).min() >= self.d_hard)
        return bool(closest_approach(p - later[:-1], p - later[1:]).min() >= self.d_hard)


def space_time_astar(grid: CoordinationGrid, res: Reservations, start: np.ndarray, goal: np.ndarray,
                     cost_to_go: np.ndarray, wait_cost: float, t_max: int, max_expansions: int,
                     heuristic_weight: float = 1.0, penalty: np.ndarray | None = None) -> tuple[np.ndarray | None, int]:
    """(positions (T, 2) from the start point at step 0 to the goal point, or None; states expanded).

    Nodes are (cell, step); the start point and the goal point are nodes of their own, joined to their
    nearest free cell and its neighbours (a robot parked beside a goal may cover the goal's cell centre
    and leave the goal itself free). A move costs its length, a wait `wait_cost` units; the heuristic is the
    robot's cost-to-go (n,) (units, inf where the goal cannot be reached), times heuristic_weight (> 1:
    weighted A*, greedier: a robot held up by another tries fewer waits and detours before it goes on);
    penalty (n,) units is added to every move into a cell (the starts of robots planned later)."""
    start_cell = int(grid.cell_of(start[None])[0])
    if not np.isfinite(cost_to_go[start_cell]) or not res.stay_ok(goal, res.horizon - 1):
        return None, 0                          # no way to the goal, or a planned robot ends on it
    centres, moves_of = grid.centres, grid.moves
    h = (heuristic_weight * cost_to_go).tolist()
    entry = grid.legs(start)                                          # clear legs only (CoordinationGrid.legs)
    exits = {c for c, _ in grid.legs(goal)}                           # a parked neighbour may hold the goal cell
    if not entry or not exits:
        return None, 0
    def pos(c): return start if c == START else goal if c == GOAL else centres[c]   # noqa: E704
    tie = itertools.count()
    open_ = [(h[start_cell], 0.0, next(tie), 0.0, START, 0)]
    parent = {(START, 0): None}
    best = {(START, 0): 0.0}
    closed = set()
    expanded = 0
    while open_ and expanded < max_expansions:
        _, _, _, g, cell, t = heapq.heappop(open_)
        if (cell, t) in closed:
            continue
        closed.add((cell, t))
        expanded += 1
        if cell == GOAL:
            return _unwind(parent, (cell, t), pos), expanded
        if t >= t_max:
            continue
        if cell == START:
            moves = [(START, wait_cost)] + entry
        else:
            moves = [(to, wait_cost if to == cell else length) for to, length in moves_of[cell]]
            if cell in exits:
                moves.append((GOAL, float(np.linalg.norm(goal - centres[cell]))))
        soft_here = cell < 0 or res.soft_at(t)[cell]
        hard_next, soft_next = res.hard_at(t + 1), res.soft_at(t + 1)
        ok, check = [], []
        for to, cost in moves:
            if (to, t + 1) in closed or (to >= 0 and hard_next[to]):
                continue
            (check if soft_here or to < 0 or soft_next[to] else ok).append((to, cost))
        if check:
            free = res.moves_ok(pos(cell), np.array([pos(to) for to, _ in check]), t)
            ok += [m for m, f in zip(check, free) if f and (m[0] != GOAL or res.stay_ok(goal, t + 1))]
        for to, cost in ok:
            g_new = g + cost + (penalty[to] if penalty is not None and to >= 0 and to != cell else 0.0)
            key = (to, t + 1)
            if g_new >= best.get(key, np.inf):
                continue
            best[key], parent[key] = g_new, (cell, t)
            f = g_new + (0.0 if to == GOAL else h[start_cell if to == START else to])
            heapq.heappush(open_, (f, -g_new, next(tie), g_new, to, t + 1))     # ties: deeper first
    return None, expanded


def safe_intervals(hard: np.ndarray, still: np.ndarray) -> list[tuple[int, int]]:
    """The safe intervals [(a, b)] of a place from its masks (T,) (Reservations): the maximal runs of
    steps a..b at each of which it is free of every planned robot, and across each step of which a
    robot standing there stays D from them; b = UNBOUNDED where the run lasts past the horizon."""
    free = ~hard
    joined = free[:-1] & ~still[:-1] & free[1:]                  # (T-1,) step t -> t+1 can be waited across
    first = free & ~np.concatenate([[False], joined])
    last = free & ~np.concatenate([joined, [False]])
    out = list(zip(np.flatnonzero(first).tolist(), np.flatnonzero(last).tolist()))
    if out and out[-1][1] == len(hard) - 1 and not still[-1]:
        out[-1] = (out[-1][0], UNBOUNDED)
    return out


def safe_interval_astar(grid: CoordinationGrid, res: Reservations, start: np.ndarray, goal: np.ndarray,
                        cost_to_go: np.ndarray, wait_cost: float, t_max: int, max_expansions: int,
                        heuristic_weight: float = 1.0,
                        penalty: np.ndarray | None = None) -> tuple[np.ndarray | None, int]:
    """space_time_astar's plan (same arguments, the same moves, costs and conflict rule) by
    safe-interval path planning: a state is a place and one of its safe intervals, reached at its
    earliest step; an arrival no earlier than one already expanded is dropped (whatever it costs: the
    robot can wait there from the earlier one, so no plan is lost; keeping the cheaper later arrivals
    too, as before, expanded each state twice on average for team paths under 1% shorter). A move
    from a state leaves at the first step its own interval allows at which the move is conflict-free
    and lands in a safe interval of the next place; the goal is reached only in its last, unbounded
    interval (the robot then stays there for good)."""
    start_cell = int(grid.cell_of(start[None])[0])
    if not np.isfinite(cost_to_go[start_cell]) or not res.stay_ok(goal, res.horizon - 1):
        return None, 0
    centres, moves_of = grid.centres, grid.moves
    h = (heuristic_weight * cost_to_go).tolist()
    pen = penalty.tolist() if penalty is not None else None
    entry, exits = grid.legs(start), {c for c, _ in grid.legs(goal)}
    if not entry or not exits:
        return None, 0
    def pos(c): return start if c == START else goal if c == GOAL else centres[c]   # noqa: E704
    cache: dict[int, list[tuple[int, int]]] = {}

    touched, always = res.touched, [(0, UNBOUNDED)]

    def intervals(node: int) -> list[tuple[int, int]]:
        if node not in cache:
            if node >= 0 and not touched[node]:
                cache[node] = always
            else:
                masks = res.point_steps(pos(node)) if node < 0 else (res.hard[:, node], res.still[:, node])
                cache[node] = safe_intervals(*masks)
        return cache[node]

    if not intervals(START) or intervals(START)[0][0] != 0:
        return None, 0
    rows = grid.centre_list
    states = [(START, 0, -1)]                     # (place, arrival step, parent state)
    tie = itertools.count()
    open_ = [(h[start_cell], 0.0, next(tie), 0.0, 0, START, 0, 0)]
    earliest: dict[tuple[int, int], int] = {}    # state -> its earliest arrival expanded
    expanded = 0
    while open_ and expanded < max_expansions:
        _, _, _, g, sid, node, k, t = heapq.heappop(open_)
        if t >= earliest.get((node, k), UNBOUNDED):
            continue
        earliest[node, k] = t
        expanded += 1
        if node == GOAL:
            return _unwind_intervals(states, sid, pos), expanded
        last = min(intervals(node)[k][1], t_max - 1)          # the latest step it may leave at
        if t > last:
            continue
        if node == START:
            moves = entry
        else:
            moves = [(to, length) for to, length in moves_of[node] if to != node]
            if node in exits:
                moves.append((GOAL, float(np.linalg.norm(goal - centres[node]))))
        here = pos(node)
        for to, length in moves:
            cost = length + (pen[to] if pen is not None and to >= 0 else 0.0)
            there = pos(to)
            for j, (a, b) in enumerate(intervals(to)):
                if b < t + 1 or (to == GOAL and b != UNBOUNDED):
                    continue
                if a > last + 1:
                    break
                for tau in range(max(t, a - 1), min(last, b - 1) + 1):
                    if node < 0 or to < 0:
                        if not res.moves_ok(here, there[None], tau)[0]:
                            continue
                    elif not res.move_ok(node, to, rows[node], rows[to], tau):
                        continue
                    g_new = g + wait_cost * (tau - t) + cost
                    if tau + 1 < earliest.get((to, j), UNBOUNDED):
                        states.append((to, tau + 1, sid))
                        f = g_new + (0.0 if to == GOAL else h[start_cell if to == START else to])
                        heapq.heappush(open_, (f, -g_new, next(tie), g_new, len(states) - 1, to, j, tau + 1))
                    break
    return None, expanded


def _unwind_intervals(states: list, sid: int, pos) -> np.ndarray:
    """The positions (T, 2), one per step, of the chain of states ending at sid: each place held from
    its arrival until the next place's arrival."""
    chain = []
    while sid >= 0:
        chain.append(states[sid][:2])
        sid = states[sid][2]
    chain = chain[::-1]
    out = []
    for (node, t), (_, t_next) in zip(chain, chain[1:] + [(None, chain[-1][1] + 1)]):
        out += [pos(node)] * (t_next - t)
    return np.array(out)


def _unwind(parent: dict, key, pos) -> np.ndarray:
    out = []
    while key is not None:
        out.append(pos(key[0]))
        key = parent[key]
    return np.array(out[::-1])
