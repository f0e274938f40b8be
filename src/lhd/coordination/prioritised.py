"""Prioritised planning in space and time on the robots' own score fields.

Robots are planned one after another (space_time_astar), each avoiding the robots planned before
it, each guided by the navigation potential of its own field (lhd.coordination.potential). A
robot that finds no plan goes first in the next ordering (priority promotion; the rest of the
order is shuffled after the second try), until every robot has a plan, `restarts` orderings
were tried or the time budget is spent; the ordering with the most robots planned is kept, and
in it a robot without a plan stands at its start (the others avoid it), so the team stays
collision-free; a large-neighbourhood repair (TeamSearch.neighbourhoods) then plans each standing robot
again together with the robots its lone path would meet, and the validator reports the robots still
standing as short of their goals.

Goals: a robot with an object of its own goes to the nearest instance it can reach (the
potential's minimum; a sink joined to the grid by no clear leg, in a pocket with no free cell, is
none); k robots sharing an object go to k arrival slots packed around the instance of least total cost (lhd.coordination.slots), matched cheapest first (shared_slots: a slot
on another robot's start, or one the grounding head doubts, costs more), the slots nearest the object
planned first (a robot parked on an outer slot then never walls in an
inner one). The first ordering (cfg.ordering "in-the-way"): robots whose goals lie on fewer of the
others' paths first (a parked robot walls in those planned after it), then the longest cost-to-go
first; the second, longest cost-to-go first alone (each wins on some maps: warehouse at 100 agents
the first, maze at 50 the second); "longest": only the second.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.special import expit

from lhd.config import CoordinationConfig, RobotConfig
from lhd.coordination.grid import CoordinationGrid
from lhd.coordination.potential import (bare_region_centres, field_directions, field_sinks, move_prices,
                                        navigation_potential)
from lhd.coordination.slots import arrival_slots, off_region
from lhd.coordination.smoothing import shortcut
from lhd.coordination.spacetime import Reservations, safe_interval_astar, space_time_astar
from lhd.fields import ScoreFields
from lhd.geometry.clearance import Clearance
from lhd.geometry.grid import cell_of_point
from lhd.planning.validation import closest_approach, packing_radius

NEIGHBOURHOOD_TRIES = 20   # a standing robot is drawn for the neighbourhood repair at most this often
EFFORT = 30     # a robot's search in an ordering or a repair: this x its step limit in expansions


@dataclass(frozen=True, eq=False)
class RobotGoals:
    """points (N, 2) units: where each robot ends; cost_to_go (N, n): its potential on the grid;
    depth (N,): how far its slot lies from its object (0 for a goal of its own)."""
    points: np.ndarray
    cost_to_go: np.ndarray
    depth: np.ndarray


@dataclass(frozen=True, eq=False)
class CoordinationResult:
    """states (T, N, 2) units, one row per step; planned (N,) bool: the robot has a plan to its goal."""
    states: np.ndarray
    planned: np.ndarray
    orderings: int
    expansions: int


def robot_goals(grid: CoordinationGrid, fields: ScoreFields, starts: np.ndarray, groups: np.ndarray,
                clearance: Clearance, robot: RobotConfig, cfg: CoordinationConfig, eps: float,
                exact: bool) -> RobotGoals:
    """Each robot's goal point and cost-to-go (module docstring); with estimated obstacles (not exact)
    the moves near their edges cost more (move_prices' wall_band = cfg.wall_band)."""
    n_robots, n = len(starts), len(grid.centres)
    directions = field_directions(fields.score[0], grid)
    start_cells = grid.cell_of(starts)
    band = 0.0 if exact else cfg.wall_band
    prices = {int(k): move_prices(grid, directions[k], cfg.field_weight, band) for k in np.unique(fields.target_of_robot)}
    points, cost, depth = np.zeros((n_robots, 2)), np.full((n_robots, n), np.inf), np.zeros(n_robots)
    taken = []                                  # goal points chosen so far: a slot keeps d_park from each
    kinds = {int(t): set(groups[fields.target_of_robot == t].tolist()) for t in np.unique(fields.target_of_robot)}
    for g in sorted(np.unique(groups), key=lambda g: (groups == g).sum()):      # goals of their own first
        members = np.flatnonzero(groups == g)
        k = int(fields.target_of_robot[members[0]])
        sinks = field_sinks(fields, k, exact, 0.1 * eps)
        if not exact:
            sinks = unclaimed_sinks(fields, k, sinks, [j for j in kinds if not kinds[j] & kinds[k]])
        sinks = sinks[grid.joined(sinks)]       # a sink in a pocket the grid has no free cell in: unreachable
        if not len(sinks):
            continue
        per_sink = navigation_potential(prices[k], grid.cell_of(sinks), each=True)          # (m, n)
        if len(members) == 1:
            best = int(np.argmin(per_sink[:, start_cells[members[0]]]))
            points[members[0]], cost[members[0]] = sinks[best], per_sink[best]
            taken.append(sinks[best])
            continue
        radius = packing_radius(len(members), robot.safe_distance, eps) - 0.5 * eps   # half of eps left for
                                                                                         # the goal's own error
        pick, slot_depth = shared_slots(grid, fields, k, sinks, per_sink, members, starts, np.array(taken),
                                        clearance, robot, cfg, radius, exact)
        left = np.isnan(pick[:, 0])
        if left.any() and not exact:    # robots with no slot: the regions the grounding head marks without a sink
            bare = bare_region_centres(fields, k, sinks)
            bare = bare[grid.joined(bare)]
            if len(bare):
                more = navigation_potential(prices[k], grid.cell_of(bare), each=True)
                got = shared_slots(grid, fields, k, bare, more, members[left], starts,
                                   np.concatenate([np.array(taken).reshape(-1, 2), pick[~left]]),
                                   clearance, robot, cfg, radius, exact)
                pick[left], slot_depth[left] = got
        chosen = np.flatnonzero(~np.isnan(pick[:, 0]))
        if not len(chosen):
            continue
        exact_cost = navigation_potential(prices[k], grid.cell_of(pick[chosen]), each=True)
        for row, i in enumerate(members[chosen]):
            points[i], cost[i], depth[i] = pick[chosen[row]], exact_cost[row], slot_depth[chosen[row]]
            taken.append(points[i])
    return RobotGoals(points, cost, depth)


def shared_slots(grid: CoordinationGrid, fields: ScoreFields, k: int, sinks: np.ndarray, per_sink: np.ndarray,
                 members: np.ndarray, starts: np.ndarray, taken: np.ndarray, clearance: Clearance,
                 robot: RobotConfig, cfg: CoordinationConfig, radius: float,
                 exact: bool) -> tuple[np.ndarray, np.ndarray]:
    """(slot (r, 2), NaN where none; depth (r,)) of each of the r robots `members` sharing target k, from
    the arrival slots within `radius` of its sinks (m, 2) (per_sink (m, n): each sink's potential), kept
    d_park from the goal points `taken` (t, 2) of other robots, matched cheapest first (module docstring)."""
    d_park = robot.safe_distance * cfg.slack * 1.001
    out, out_depth = np.full((len(members), 2), np.nan), np.zeros(len(members))
    slots, owner, slot_depth = [], [], []
    region = None if exact or fields.goal_regions is None or not fields.goal_regions[k].any() \
        else fields.goal_regions[k]
    for m, centre in enumerate(sinks):
        found = arrival_slots(grid, clearance, centre, len(members), d_park, radius, robot.radius * cfg.slack,
                              per_sink[m], region)
        slots += list(found)
        owner += [m] * len(found)
        # a slot off the goal map counts as deep as the packing radius more: taken after those on it
        slot_depth += list(np.linalg.norm(found - centre, axis=1) + radius * off_region(found, centre, region))
    if not slots:
        return out, out_depth
    slots, owner, slot_depth = np.array(slots), np.array(owner), np.array(slot_depth)
    # a slot off an instance's centre costs slot_depth_weight x its depth more
    estimate = per_sink[owner][:, grid.cell_of(starts[members])].T + cfg.slot_depth_weight * slot_depth   # (r, s)
    # a slot on another robot's start counts as deep as the packing radius more: that robot would have
    # to leave before this one arrives
    covers = np.linalg.norm(slots[:, None] - starts[None], axis=-1) < d_park                       # (s, N)
    others = covers.sum(axis=1)[None] - covers[:, members].T                                        # (r, s)
    estimate = estimate + cfg.slot_depth_weight * radius * (others > 0)
    if not exact:   # and one the grounding head doubts is on the object, up to as deep as the radius more
        estimate = estimate + cfg.slot_depth_weight * radius * slot_doubt(fields, k, slots)[None]
    pick = greedy_slots(estimate, slots, robot.safe_distance * cfg.slack, taken.reshape(-1, 2))
    got = pick >= 0
    out[got], out_depth[got] = slots[pick[got]], slot_depth[pick[got]]
    return out, out_depth


def unclaimed_sinks(fields: ScoreFields, k: int, sinks: np.ndarray, rivals: list[int]) -> np.ndarray:
    """The sinks (m, 2) of target k that no rival target (one naming another object kind) claims: where
    a rival's goal logit is positive and above k's, the object there is the rival's (a place holds one
    object), and the sink is dropped, unless every sink would be. The grounding head tells a mug from a
    lemon beside it better than the field's wells do (Table III: a robot sent to the mug ended on the
    lemon)."""
    if fields.goal_logits is None or not rivals or not len(sinks):
        return sinks
    rows, cols = cell_of_point(sinks, fields.goal_logits.shape[1:]).T
    own = fields.goal_logits[k][rows, cols]
    other = fields.goal_logits[rivals][:, rows, cols].max(axis=0)
    keep = ~((other > 0) & (other > own))
    return sinks[keep] if keep.any() else sinks


def slot_doubt(fields: ScoreFields, k: int, slots: np.ndarray) -> np.ndarray:
    """(m,) in [0, 1]: how much the grounding head doubts each slot (m, 2) lies on target k's object,
    1 - sigmoid(goal logit) there (0 without logits). Table III at 30 robots (17 failed problems): of
    20 robots short of their object on a ring slot, 16 sat where their own logit was below -1; of 16
    on ring slots that arrived, 4."""
    if fields.goal_logits is None or not len(slots):
        return np.zeros(len(slots))
    rows, cols = cell_of_point(slots, fields.goal_logits.shape[1:]).T
    return expit(-fields.goal_logits[k][rows, cols])


def greedy_slots(costs: np.ndarray, slots: np.ndarray, spacing: float, fixed: np.ndarray) -> np.ndarray:
    """(r,) slot index of each of r robots (-1: none): the cheapest (robot, slot) pairs of costs (r, s)
    first, a slot taken only when at least `spacing` from every slot taken before and from the goal
    points `fixed` (m, 2) of other robots (slots of two instances, or of two objects, near each other
    must not overlap)."""
    out = np.full(costs.shape[0], -1)
    taken: list[int] = []
    free = np.linalg.norm(slots[:, None] - fixed[None], axis=-1).min(axis=1) >= spacing if len(fixed) else \
        np.ones(len(slots), bool)
    for flat in np.argsort(costs, axis=None, kind="stable"):
        i, s = divmod(int(flat), costs.shape[1])
        if out[i] >= 0 or not free[s] or not np.isfinite(costs[i, s]):
            continue
        if taken and np.linalg.norm(slots[taken] - slots[s], axis=1).min() < spacing:
            continue
        out[i] = s
        taken.append(s)
        if len(taken) == len(out):
            break
    return out


def descent_path(grid: CoordinationGrid, cost_to_go: np.ndarray, start_cell: int) -> np.ndarray:
    """(m,) cells of the path down a potential (n,) from a start cell, alone on the map: each step to the
    neighbour of least cost-to-go, until none is lower."""
    path, cell = [start_cell], start_cell
    for _ in range(len(cost_to_go)):
        nb = grid.neighbours[cell]
        nb = nb[nb >= 0]
        nxt = int(nb[np.argmin(cost_to_go[nb])])
        if not cost_to_go[nxt] < cost_to_go[cell]:
            break
        path.append(nxt)
        cell = nxt
    return np.array(path)


def in_the_way(grid: CoordinationGrid, goals: RobotGoals, starts: np.ndarray, start_cells: np.ndarray,
               d_safe: float) -> np.ndarray:
    """(N,) how many other robots' paths alone (descent_path) pass within d_safe of each robot's goal,
    less how many pass within d_safe of its start: a robot parked on its goal walls in the first
    kind for the robots planned after it, so it goes later; one still on its start, the second kind,
    so it goes earlier."""
    n = len(starts)
    score = np.zeros(n)
    for j in range(n):
        if not np.isfinite(goals.cost_to_go[j, start_cells[j]]):
            continue
        path = grid.centres[descent_path(grid, goals.cost_to_go[j], int(start_cells[j]))]
        near_goal = np.linalg.norm(path[:, None] - goals.points[None], axis=-1).min(axis=0) < d_safe
        near_start = np.linalg.norm(path[1:, None] - starts[None], axis=-1).min(axis=0, initial=np.inf) < d_safe
        near_goal[j] = near_start[j] = False
        score += near_goal.astype(float) - near_start.astype(float)
    return score


def first_ordering(goals: RobotGoals, start_cells: np.ndarray, groups: np.ndarray,
                   blocking: np.ndarray) -> list[int]:
    """Robots whose goals are least in the others' way first (in_the_way), then the longest cost-to-go
    first; within a shared goal, the places its robots hold in that order go to them slot by slot,
    nearest the object first."""
    length = goals.cost_to_go[np.arange(len(start_cells)), start_cells]
    order = list(np.lexsort((-np.where(np.isfinite(length), length, 0.0), blocking)))
    for g in np.unique(groups):
        members = [i for i in order if groups[i] == g]
        if len(members) > 1:
            places = [p for p, i in enumerate(order) if groups[i] == g]
            for p, i in zip(places, sorted(members, key=lambda m: goals.depth[m])):
                order[p] = i
    return [int(i) for i in order]


@dataclass
class TeamSearch:
    """One team's prioritised search: the robots planned one after another in an ordering."""
    grid: CoordinationGrid
    goals: RobotGoals
    starts: np.ndarray
    cfg: CoordinationConfig
    d_hard: float
    expansions: int = 0

    def __post_init__(self):
        self.start_cells = self.grid.cell_of(self.starts)
        goal_cells = self.grid.cell_of(self.goals.points)
        legs = np.concatenate([np.linalg.norm(self.grid.centres[self.start_cells] - self.starts, axis=1),
                               np.linalg.norm(self.grid.centres[goal_cells] - self.goals.points, axis=1)])
        # half the longest relative step: a move and a leg to a neighbour
        self.delta = float(self.grid.lengths.max()) + 0.5 * float(legs.max())
        # the cells within d_hard of each robot's start (start_penalty)
        self.start_discs = [np.flatnonzero(np.linalg.norm(self.grid.centres - s, axis=1) < self.d_hard)
                            for s in self.starts]

    def attempt(self, order: list[int]) -> tuple[dict, list[int]]:
        """(paths, robots without a plan) of one ordering: the robots planned in order (plan_each), a move
        onto the start of a robot still to come costing cfg.start_penalty cells more."""
        cfg, grid = self.cfg, self.grid
        paths: dict = {}
        res = self.reserved([])
        waiting = np.zeros(len(grid.centres), int)             # per cell: starts of robots not yet planned
        for i in order:
            waiting[self.start_discs[i]] += 1

        def penalty(i: int) -> np.ndarray | None:
            waiting[self.start_discs[i]] -= 1
            return np.where(waiting > 0, cfg.start_penalty * grid.cell, 0.0) if cfg.start_penalty else None
        return paths, self.plan_each(res, order, paths, EFFORT, penalty)

    def reserved(self, paths) -> Reservations:
        """Reservations holding the given paths (each (T, 2); a robot stays at its last point after)."""
        res = Reservations(self.grid, self.d_hard, self.delta)
        for path in paths:
            res.add(path)
        return res

    def standing_at_starts(self, paths: dict, standing: list[int]) -> Reservations:
        """Reservations holding the robots in `standing` at their starts for good (their paths too)."""
        for i in standing:
            paths[i] = self.starts[i][None]
        return self.reserved(paths[i] for i in standing)

    def budget(self, effort: int):
        """A search's expansions for its step limit t_max: effort x t_max, at most cfg.max_expansions."""
        return lambda t_max: min(self.cfg.max_expansions, effort * t_max)

    def plan_each(self, res: Reservations, order: list[int], paths: dict, effort: int,
                  penalty=lambda i: None) -> list[int]:
        """The robots of `order` planned one after another among res, each reserved once planned (at its
        start where it finds no plan), each search given effort x its step limit in expansions and
        penalty(i) (n,) or None; paths updated in place. Returns the robots without a plan."""
        failed = []
        for i in order:
            path = self.plan_one(res, i, self.budget(effort), penalty(i))
            if path is None:
                failed.append(i)
                path = self.starts[i][None]
            res.add(path)
            paths[i] = path
        return failed

    def plan_one(self, res: Reservations, i: int, budget, penalty=None) -> np.ndarray | None:
        """Robot i's path among the reservations, or None; budget(t_max) -> the expansions allowed."""
        cfg, grid, goals = self.cfg, self.grid, self.goals
        length = goals.cost_to_go[i, self.start_cells[i]]
        steps = (length if np.isfinite(length) else 0.0) / grid.cell + len(self.starts)
        t_max = int(cfg.horizon * steps) + 20
        search = safe_interval_astar if cfg.search == "sipp" else space_time_astar
        path, used = search(grid, res, self.starts[i], goals.points[i], goals.cost_to_go[i],
                            cfg.wait_cost * grid.cell, t_max, budget(t_max), cfg.heuristic_weight, penalty)
        self.expansions += used
        return path

    def repair(self, paths: dict, order: list[int], standing: list[int]) -> tuple[dict, list[int]]:
        """(paths, robots left without a plan) with the robots in `standing` at their starts for good:
        the paths of `order` that keep D from every standing start stay, the others are planned again,
        in order, around them (a robot planned before one that then failed may drive over its start;
        replanning everyone instead, as before, walled more robots in: at 30 robots on a crowded map,
        3 standing robots became 21)."""
        res = self.standing_at_starts(paths, standing)
        redo = [i for i in order if passes_near(paths[i], self.starts[standing], self.d_hard)]
        for i in order:
            if i not in redo:
                res.add(paths[i])
        return paths, self.plan_each(res, redo, paths, EFFORT)

    def neighbourhoods(self, paths: dict, standing: list[int], deadline: float,
                       rng: np.random.Generator) -> tuple[dict, list[int]]:
        """(paths, robots still standing): large-neighbourhood repair (after MAPF-LNS, Li et al. 2021) of a
        collision-free team whose robots in `standing` stand at their starts. A standing robot i, drawn at
        random, is planned alone on the map. Its neighbourhood, on two draws in three: the robots whose end
        points (a parked robot's goal, a standing one's start) that lone path comes within D of, planned
        again after i (they wait for it to pass: a robot parked in a maze's corridor walls in the robots
        planned after it, and moving robots i can wait for), in a random order; on the third, every robot
        whose path the lone path comes within D of, planned again with i in a random order; both around
        the others. The result is kept when fewer robots stand, no robot that had a plan lost it and
        every path keeps clear of the starts of those that stand again, so the team stays collision-free;
        until none stands, the deadline passes or each standing robot was drawn NEIGHBOURHOOD_TRIES
        times."""
        standing = list(standing)
        tries = dict.fromkeys(standing, 0)
        n = len(self.starts)
        while standing and time.perf_counter() < deadline:
            open_ = [i for i in standing if tries[i] < NEIGHBOURHOOD_TRIES]
            if not open_:
                break
            i = open_[int(rng.integers(len(open_)))]
            tries[i] += 1
            alone = self.plan_one(self.reserved([]), i, self.budget(EFFORT))
            if alone is None:                 # no path even alone: nothing to repair
                tries[i] = NEIGHBOURHOOD_TRIES
                continue
            others = [j for j in range(n) if j != i]
            if tries[i] % 3:                  # the robots parked (or standing) on i's way; i goes first
                ends = np.array([paths[j][-1] for j in others])
                hood = [others[m] for m in np.flatnonzero(conflicts(alone, ends[:, None], self.d_hard))]
                rng.shuffle(hood)
                group = [i] + hood
            else:                             # every robot i's way meets; all in a random order
                horizon = max(len(alone), *(len(paths[j]) for j in others))
                hits = conflicts(alone, padded([paths[j] for j in others], horizon), self.d_hard)
                group = [i] + [j for j, hit in zip(others, hits) if hit]
                rng.shuffle(group)
            # a standing robot's path is its start: the others are reserved as they are
            res = self.reserved(paths[j] for j in others if j not in group)
            trial = dict(paths)
            failed = self.plan_each(res, group, trial, EFFORT)
            # a robot that stands again must be kept clear by those planned before it in the group too
            clear = not failed or not any(passes_near(trial[j], self.starts[failed], self.d_hard)
                                          for j in group if j not in failed)
            if clear and set(failed) <= set(standing) and len(failed) < len([j for j in group if j in standing]):
                paths = trial
                standing = [j for j in standing if j not in group or j in failed]
        return paths, standing

    def finish(self, paths: dict, failed: list[int]) -> tuple[dict, list[int]]:
        """The robots an ordering left without a plan, planned after every other robot's path (as that
        ordering placed them) with a deeper search (cfg.final_expansions each): (paths, still without)."""
        res = self.reserved(path for i, path in paths.items() if i not in failed)
        still = []
        for i in failed:
            path = self.plan_one(res, i, lambda t_max: self.cfg.final_expansions)
            if path is None:
                still.append(i)
                continue
            res.add(path)
            paths[i] = path
        return paths, still


def padded(paths: list[np.ndarray], horizon: int) -> np.ndarray:
    """(M, horizon, 2): each path (T_m, 2) held at its last point up to `horizon` steps (T_m <= horizon)."""
    return np.stack([np.concatenate([p, np.repeat(p[-1:], horizon - len(p), 0)]) for p in paths]) if paths \
        else np.zeros((0, horizon, 2))


def conflicts(path: np.ndarray, others: np.ndarray, distance: float) -> np.ndarray:
    """(M,) whether a path (T, 2) comes closer than `distance` to each of M other paths (M, T', 2) at some
    instant, each robot moving linearly between its steps and staying at its last point after it."""
    horizon = max(len(path), others.shape[1])
    d = padded([path], horizon) - padded(list(others), horizon)             # (M, T, 2)
    if horizon < 2:
        return np.linalg.norm(d[:, 0], axis=-1) < distance
    return closest_approach(d[:, :-1], d[:, 1:]).min(axis=1) < distance


def passes_near(path: np.ndarray, points: np.ndarray, distance: float) -> bool:
    """Whether a path (T, 2), moving linearly between its steps, comes closer than `distance` to any of
    the still points (m, 2)."""
    return bool(conflicts(path, np.asarray(points, float).reshape(-1, 1, 2), distance).any())


def search_orderings(search: TeamSearch, orders: list[list[int]],
                     rng: np.random.Generator) -> tuple[list[int], list[int], dict, int]:
    """(the ordering with the fewest robots left without a plan, those robots, its paths, orderings
    tried): the given orderings first, then the best so far with its failed robots first, the rest
    shuffled from the second promotion on, until none fails, `restarts` orderings were tried or the
    time budget is spent."""
    deadline = time.perf_counter() + search.cfg.budget_s
    best, tried, order = None, 0, orders[0]
    while True:
        paths, failed = search.attempt(order)
        tried += 1
        if best is None or len(failed) < len(best[1]):
            best = (order, failed, paths)
        if not failed or tried > search.cfg.restarts or time.perf_counter() > deadline:
            return best[0], best[1], best[2], tried
        if tried < len(orders):
            order = orders[tried]
            continue
        rest = [i for i in best[0] if i not in best[1]]         # promote from the best ordering so far
        if tried > len(orders):
            rng.shuffle(rest)
        order = best[1] + rest


def prioritised_plan(grid: CoordinationGrid, goals: RobotGoals, starts: np.ndarray, groups: np.ndarray,
                     clearance: Clearance, robot: RobotConfig, cfg: CoordinationConfig, keep: float,
                     rng: np.random.Generator) -> CoordinationResult:
    """The team's states on the grid's clock (module docstring), shortcut when cfg.smooth keeping
    `keep` (units) from the obstacles, as the grid does."""
    n_robots = len(starts)
    search = TeamSearch(grid, goals, starts, cfg, robot.safe_distance * cfg.slack)
    longest = first_ordering(goals, search.start_cells, groups, np.zeros(n_robots))
    orders = [longest]
    if cfg.ordering == "in-the-way":     # then longest-first is the second ordering tried
        blocking = in_the_way(grid, goals, starts, search.start_cells, search.d_hard)
        orders = [first_ordering(goals, search.start_cells, groups, blocking), longest]
    order, failed, paths, tried = search_orderings(search, orders, rng)
    if failed and cfg.final_expansions:
        paths, failed = search.finish(paths, failed)
    standing: list[int] = []
    while failed:        # robots without a plan stand at their starts, and every other robot must know it
        standing += failed
        paths, failed = search.repair(paths, [i for i in order if i not in standing], standing)
    if standing and cfg.repair_s:
        paths, standing = search.neighbourhoods(paths, standing, time.perf_counter() + cfg.repair_s, rng)
    states = padded([paths[i] for i in range(n_robots)], max(len(p) for p in paths.values())).transpose(1, 0, 2)
    if cfg.smooth:
        states = shortcut(states, clearance, keep, search.d_hard)
    planned = np.ones(n_robots, bool)
    planned[standing] = False
    return CoordinationResult(states, planned, tried, search.expansions)
