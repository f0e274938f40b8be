"""Validation: the one judge of every plan, ours and every baseline's alike.

`check_starts` runs before planning (a bad start is a ProblemError). `validate_plan`
runs once after it: it judges a Trajectory against the problem alone, never against
what a planner computed on the way:

* obstacles: each robot's segments against every real (not inflated) obstacle box and
  the workspace border, exact (segment-box distance), radius r;
* robot pairs: each pair over each synchronised segment, exact, d_safe; the closed form
  here (`closest_approach`, the minimum of the quadratic |d0 + t v|^2) is this module's
  own and not the sampler's shield code, and a test compares the two;
* reachability: a robot's goal candidates are the instances of its object in the free
  space of its start for a disc of radius r (the validator's own; the planner's check before
  planning, check_reachable, uses its insulators, r plus the heat margin); none: unreachable;
* goals: the final position within eps of the nearest candidate.
Where the scene has no geometry (an image only), obstacles and reachability cannot be
checked; where it names no objects either, the planner's own claim `Trajectory.arrived`
stands, with status NOT_VALIDATED.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy import ndimage

from lhd.config import RobotConfig
from lhd.geometry.grid import cell_centres, cell_of_point, grid_size_error, grid_to_world, nearest_free_cell
from lhd.planning.interface import Problem, ProblemError, RobotResult, RobotStatus
from lhd.planning.trajectory import Trajectory
from lhd.scenes.geometry import inflate_mask
from lhd.scenes.scene import Scene
from lhd.scenes.instructions import InstructionError, parse_instruction
from lhd.scenes.tasks import task_sources


# -- before planning ---------------------------------------------------------------------------
def check_start_clearance(starts: np.ndarray, clearance, radius: float, where: str) -> None:
    """Raise ProblemError naming the first start (N, 2) whose clearance(starts) (N,) is below the radius."""
    c = np.asarray(clearance(starts))
    bad = np.flatnonzero(c < radius)
    if len(bad):
        i = int(bad[0])
        p = starts[i]
        raise ProblemError(f"start of robot {i} ({p[0]:.3f}, {p[1]:.3f}) {where} "
                           f"(clearance {c[i]:.3f} < robot radius {radius})")


def check_starts(problem: Problem, radius: float, d_safe: float) -> None:
    """Raise ProblemError naming the first bad start."""
    s = problem.starts
    if problem.num_robots <= 0:
        raise ProblemError("the number of robots must be positive")
    if s.shape != (problem.num_robots, 2):
        raise ProblemError(f"got {len(s)} starts for {problem.num_robots} robots")
    ws = problem.scene.workspace
    for i in np.flatnonzero(~ws.contains(s)):
        p = s[i]
        raise ProblemError(f"start of robot {i} ({p[0]:.3f}, {p[1]:.3f}) is outside the workspace "
                           f"[{-ws.half_width:g}, {ws.half_width:g}] x [{-ws.half_height:g}, {ws.half_height:g}]")
    if problem.scene.has_geometry:
        check_start_clearance(s, problem.scene.clearance, radius, "is inside an obstacle or the border")
    i, j, d = closest_pair(s)
    if d < d_safe:
        raise ProblemError(f"starts of robots {i} and {j} are {d:.3f} apart, closer than d_safe = {d_safe}")


def closest_pair(points: np.ndarray) -> tuple[int, int, float]:
    """(i, j, distance) of the closest two of points (n, 2), i < j; (0, 0, inf) for fewer than two."""
    if len(points) < 2:
        return 0, 0, float("inf")
    d = np.linalg.norm(points[:, None] - points[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    i, j = np.unravel_index(np.argmin(d), d.shape)
    return int(min(i, j)), int(max(i, j)), float(d[i, j])


def check_point_goals(problem: Problem, robot: RobotConfig) -> None:
    """Raise ProblemError naming the first goal (an instance of its object or a point) outside the
    workspace, or a goal point on or closer than r to an obstacle or closer than d_safe to another."""
    ws, scene = problem.scene.workspace, problem.scene
    for i in range(problem.num_robots):
        cands = goal_candidates(problem, i)
        for g in cands[~ws.contains(cands)][:1]:
            raise ProblemError(f"goal of robot {i} ({g[0]:.3f}, {g[1]:.3f}) is outside the workspace")
    idx = [i for i, t in enumerate(problem.tasks) if t.goal is not None]
    if not idx:
        return
    goals = np.array([problem.tasks[i].goal for i in idx], dtype=float)
    if scene.has_geometry:
        c = scene.clearance(goals)
        for k in np.flatnonzero(c < robot.radius):
            raise ProblemError(f"goal of robot {idx[k]} ({goals[k, 0]:.3f}, {goals[k, 1]:.3f}) is inside an obstacle "
                               f"or the border (clearance {c[k]:.3f} < robot radius {robot.radius})")
    a, b, d = closest_pair(goals)
    if d < robot.safe_distance:
        raise ProblemError(f"goals of robots {idx[a]} and {idx[b]} are {d:.3f} apart, "
                           f"closer than d_safe = {robot.safe_distance}: both cannot stand there")


def check_problem(problem: Problem, robot: RobotConfig) -> None:
    """Everything that can be known before planning, each a ProblemError of one line: the starts
    (check_starts), goals given as points (check_point_goals) and, where the scene has geometry,
    that each robot's disc can reach an instance of its goal (check_reachable)."""
    if problem.scene.has_geometry and grid_size_error(problem.scene.shape):
        raise ProblemError(grid_size_error(problem.scene.shape))
    check_starts(problem, robot.radius, robot.safe_distance)
    check_point_goals(problem, robot)
    check_shared_goals(problem, robot)
    if problem.scene.has_geometry:
        check_reachable(problem, robot)


def check_reachable(problem: Problem, robot: RobotConfig) -> None:
    """Raise ProblemError for the first robot whose start is connected to no goal candidate for a robot
    of this radius, naming the narrowest passage on its widest way and the largest radius that passes."""
    for i in range(problem.num_robots):
        cands = goal_candidates(problem, i)
        if len(cands) and not connected_goals(problem.scene, problem.starts[i], cands, robot).any():
            raise ProblemError(f"robot {i} ({problem.tasks[i].label}) cannot reach its goal: "
                               + widest_way(problem.scene, problem.starts[i], cands, robot))


def widest_way(scene: Scene, start: np.ndarray, goals: np.ndarray, robot: RobotConfig) -> str:
    """Where the way from start (2,) to the nearest-connected of goals (k, 2) is narrowest, in words:
    the bottleneck rho* = max over 4-connected grid paths of the least cell-centre clearance on them
    (a robot passes where its inflation r + margin < rho*), found by bisection over thresholds."""
    shape = scene.shape
    clr = scene.clearance(cell_centres(shape))
    cells = cell_of_point(np.vstack([start[None], goals]), shape)
    s, g = tuple(cells[0]), [tuple(c) for c in cells[1:]]

    def joined(rho: float) -> np.ndarray | None:
        labels, _ = ndimage.label(clr >= rho)
        hit = [labels[c] for c in g if labels[s] and labels[c] == labels[s]]
        return (labels == labels[s]) if hit else None

    values = np.unique(clr[clr > 0])
    lo, hi = 0, len(values) - 1
    if not len(values) or joined(values[0]) is None:
        return "no free path connects its start to any of its goals"
    while lo < hi:                                   # the largest threshold that still joins them
        mid = (lo + hi + 1) // 2
        lo, hi = (mid, hi) if joined(values[mid]) is not None else (lo, mid - 1)
    rho = values[lo]
    narrow = np.argwhere(joined(rho) & (clr == rho))             # the cells where the widest way is narrowest
    at = narrow[np.argmin(np.linalg.norm(narrow - narrow.mean(axis=0), axis=1))]
    where = scene.workspace.to_metres(grid_to_world(at, shape))
    m = scene.metres_per_unit
    r_max = largest_radius(rho, robot)
    return (f"its widest way narrows to {2 * rho * m:.2f} m at ({where[0]:.2f}, {where[1]:.2f}) m, closed by this "
            f"robot's insulators ({robot.inflation * m:.3f} m: radius {robot.radius * m:.3f} m + heat margin); "
            f"a radius below {r_max * m:.3f} m would pass")


def largest_radius(rho: float, robot: RobotConfig) -> float:
    """The largest radius whose inflation (radius + its heat margin) stays below rho (units)."""
    lo, hi = 0.0, rho
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if replace(robot, radius=max(mid, 1e-12)).inflation < rho else (lo, mid)
    return lo


# -- collisions --------------------------------------------------------------------------------
def obstacle_violations(scene: Scene, pos: np.ndarray, times: np.ndarray, radius: float) -> list[list[str]]:
    """Per robot reasons for pos (T, N, 2)."""
    n = pos.shape[1]
    out: list[list[str]] = [[] for _ in range(n)]
    if len(pos) < 2:
        clr = scene.clearance(pos[0])[None]
    else:
        # a lower bound from the endpoints' clearances (1-Lipschitz along the segment); the exact
        # segment distance only where the bound does not already clear the robot
        d = scene.clearance(pos)
        length = np.linalg.norm(pos[1:] - pos[:-1], axis=-1)
        clr = 0.5 * (d[:-1] + d[1:] - length)                           # (T-1, N)
        near = clr < radius + 1e-6
        if near.any():
            clr[near] = scene.exact_clearance.segment(pos[:-1][near], pos[1:][near])
    for i in range(n):
        bad = np.flatnonzero(clr[:, i] < radius - 1e-9)
        if len(bad):
            out[i].append(f"collides with an obstacle at t={times[bad[0]]:.2f}s "
                          f"(clearance {clr[bad[0], i]:.3f} < r = {radius})")
    return out


def closest_approach(d0: np.ndarray, d1: np.ndarray) -> np.ndarray:
    """(...,) min over t in [0, 1] of |d0 + t (d1 - d0)| for separations d0, d1 (..., 2): the
    quadratic a t^2 + 2 b t + c (a = |v|^2, b = d0.v, c = |d0|^2) at its vertex t* = -b/a when
    that lies inside the step, else at the nearer end."""
    v = d1 - d0
    a = np.einsum("...i,...i->...", v, v)
    b = np.einsum("...i,...i->...", d0, v)
    c = np.einsum("...i,...i->...", d0, d0)
    inside = (b < 0) & (a + b > 0)
    vertex = c - b * b / np.where(inside, a, 1.0)
    ends = np.minimum(c, a + 2 * b + c)
    return np.sqrt(np.maximum(np.where(inside, vertex, ends), 0.0))


def pair_violations(pos: np.ndarray, times: np.ndarray, d_safe: float) -> list[list[str]]:
    """Per robot reasons for pos (T, N, 2): pairs closer than d_safe on some segment (exact)."""
    n = pos.shape[1]
    out: list[list[str]] = [[] for _ in range(n)]
    if n < 2:
        return out
    p0, p1 = (pos[:1], pos[:1]) if len(pos) < 2 else (pos[:-1], pos[1:])
    d0 = np.linalg.norm(p0[:, :, None] - p0[:, None, :], axis=-1)              # (T-1, N, N)
    step = np.linalg.norm(p1 - p0, axis=-1)                                     # (T-1, N)
    # a pair can close in by at most the sum of its two step lengths: only those that may are solved
    t, i, j = np.nonzero((d0 - step[:, :, None] - step[:, None, :] < d_safe) & np.triu(np.ones((n, n), bool), 1))
    dmin = closest_approach(p0[t, i] - p0[t, j], p1[t, i] - p1[t, j])
    bad = dmin < d_safe - 1e-9
    first: dict[tuple[int, int], tuple[int, float]] = {}
    for tt, ii, jj, dd in zip(t[bad], i[bad], j[bad], dmin[bad]):         # time-major: the first is kept
        first.setdefault((int(ii), int(jj)), (int(tt), float(dd)))
    for (ii, jj), (tt, dd) in sorted(first.items()):
        msg = f"closer than d_safe = {d_safe} to robot {{}} at t={times[tt]:.2f}s ({dd:.3f})"
        out[ii].append(msg.format(jj))
        out[jj].append(msg.format(ii))
    return out


# -- reachability and goals ----------------------------------------------------------------------
_FREE_SPACE: dict = {}


def _free_space(scene: Scene, inflation: float) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]] | None:
    """(component labels (H, W) of the free space, nearest-free-cell maps) of a robot whose
    insulators are inflated by `inflation` units; None when nothing is free. Cached per map."""
    key = (scene.fingerprint, inflation)
    if key not in _FREE_SPACE:
        insulated = inflate_mask(scene.mask, scene.bounds, inflation)
        labels = None if insulated.all() else ndimage.label(~insulated)[0]
        _FREE_SPACE[key] = None if labels is None else (labels, nearest_free_cell(insulated))
        while len(_FREE_SPACE) > 32:
            _FREE_SPACE.pop(next(iter(_FREE_SPACE)))
    return _FREE_SPACE[key]


def component_at(labels: np.ndarray, nearest: tuple[np.ndarray, np.ndarray], points: np.ndarray) -> np.ndarray:
    """(n,) free-space component of points (n, 2): that of the nearest free cell of the point's cell."""
    rc = cell_of_point(points, labels.shape)
    ii, jj = nearest
    return labels[ii[rc[:, 0], rc[:, 1]], jj[rc[:, 0], rc[:, 1]]]


def connected_goals(scene: Scene, start: np.ndarray, candidates: np.ndarray, robot: RobotConfig) -> np.ndarray:
    """(k,) bool: which goal candidates (k, 2) lie in the free space of the start (2,) for a robot
    of this radius (the insulators the heat sees: inflated by robot.inflation)."""
    space = _free_space(scene, robot.inflation)
    if space is None or not len(candidates):
        return np.zeros(len(candidates), dtype=bool)
    labels, nearest = space
    return component_at(labels, nearest, candidates) == component_at(labels, nearest, np.asarray(start)[None])[0]


def connected_robots(problem: Problem, robot: RobotConfig | None = None) -> np.ndarray:
    """(n,) whether each robot's start is connected to an instance of its goal (scene geometry)."""
    robot = robot or RobotConfig()
    return np.array([connected_goals(problem.scene, problem.starts[i], task_sources(problem.scene, t), robot).any()
                     for i, t in enumerate(problem.tasks)])


def goal_candidates(problem: Problem, robot_index: int) -> np.ndarray:
    """(k, 2) positions the robot may end at: every instance of its object, or its goal; (0, 2)
    when the scene names no objects (an image only)."""
    task, scene = problem.tasks[robot_index], problem.scene
    if task.goal is None and not scene.objects:
        return np.zeros((0, 2))
    return task_sources(scene, task)


def nearest_goal(final: np.ndarray, candidates: np.ndarray) -> tuple[np.ndarray, float]:
    """The candidate (k, 2) nearest to a final position (2,), and its distance."""
    d = np.linalg.norm(candidates - final, axis=-1)
    k = int(np.argmin(d))
    return candidates[k], float(d[k])


# -- shared goals ------------------------------------------------------------------------------
def task_groups(problem: Problem) -> np.ndarray:
    """(N,) group of each robot: robots whose instructions name the same object kind (from the words
    alone) share a goal; a goal point is its robot's own (two closer than d_safe are refused)."""
    keys: dict = {}
    out = []
    for i, t in enumerate(problem.tasks):
        try:
            key = ("goal", i) if t.goal is not None else ("kind", parse_instruction(t.instruction))
        except InstructionError as e:
            raise ProblemError(str(e)) from None
        out.append(keys.setdefault(key, len(keys)))
    return np.array(out)


def packing_rings(k: int) -> int:
    """Rings of a hexagonal packing that hold k robots around an object: ring j holds 6 j spots, so
    j(k) = the smallest j with 1 + 3 j (j + 1) >= k (0 for a single robot)."""
    j = 0
    while 1 + 3 * j * (j + 1) < k:
        j += 1
    return j


def packing_radius(k: int, d_safe: float, eps: float) -> float:
    """The distance from its object within which each of k robots sharing it succeeds:
    R(k) = eps + j(k) d_safe (packing_rings; R(1) = eps, the single-robot rule)."""
    return eps + packing_rings(k) * d_safe


def free_spots(scene: Scene, centre: np.ndarray, k: int, robot: RobotConfig) -> int:
    """How many spots d_safe apart (a hexagonal lattice on the object) within j(k) d_safe of the object a
    robot's disc fits on (clearance >= r)."""
    j, d = packing_rings(k), robot.safe_distance
    a, b = np.meshgrid(np.arange(-2 * j - 1, 2 * j + 2), np.arange(-2 * j - 1, 2 * j + 2))
    pts = centre + d * np.stack([a + 0.5 * b, b * np.sqrt(3) / 2], axis=-1).reshape(-1, 2)
    pts = pts[np.linalg.norm(pts - centre, axis=1) <= j * d + 1e-9]
    return int((scene.clearance(pts) >= robot.radius).sum()) if scene.has_geometry else len(pts)


def check_shared_goals(problem: Problem, robot: RobotConfig) -> None:
    """Raise ProblemError where more robots share an object than spots fit around its nearest instance."""
    groups = task_groups(problem)
    for g in np.unique(groups):
        members = np.flatnonzero(groups == g)
        cands = goal_candidates(problem, members[0])
        if len(members) < 2 or not len(cands):
            continue
        spots = max(free_spots(problem.scene, c, len(members), robot) for c in cands)
        if spots < len(members):
            raise ProblemError(f"{len(members)} robots share the goal of robot {members[0]} "
                               f"({problem.tasks[members[0]].label}), but only {spots} spots d_safe = "
                               f"{robot.safe_distance} apart fit around it")


# -- the judge ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Validation:
    robots: tuple[RobotResult, ...]
    checked: tuple[str, ...]         # what could be checked: robot pairs, obstacles, goals


def _goal_verdict(problem: Problem, i: int, final: np.ndarray, arrived: bool | None, robot: RobotConfig,
                  goal_eps: tuple[float, str]) -> tuple[np.ndarray | None, list[str], RobotStatus | None]:
    """(goal judged against, reasons, failure status or None) of robot i's end position; goal_eps: its
    tolerance and its name (tolerance)."""
    cands = goal_candidates(problem, i)
    if problem.scene.has_geometry and len(cands):
        ok = connected_goals(problem.scene, problem.starts[i], cands, robot)
        if not ok.any():
            return None, ["no goal instance is reachable from the start for a robot of this radius"], \
                RobotStatus.UNREACHABLE_GOAL
        cands = cands[ok]
    if not len(cands):                  # image only: no goal position to check against
        if arrived:
            return None, [], RobotStatus.NOT_VALIDATED
        return None, ["did not settle at the field's goal"], RobotStatus.GOAL_NOT_REACHED
    goal, dist = nearest_goal(final, cands)
    if dist > goal_eps[0]:
        return goal, [f"goal not reached: final distance {dist:.3f} > {goal_eps[1]} = {goal_eps[0]:.3f}"], \
            RobotStatus.GOAL_NOT_REACHED
    return goal, [], None


def tolerance(groups: np.ndarray, i: int, robot: RobotConfig, goal_eps: float) -> tuple[float, str]:
    """(robot i's tolerance, its name): eps alone, or the packing radius R(k) when k robots share its goal."""
    k = int((groups == groups[i]).sum())
    return (goal_eps, "eps") if k == 1 else (packing_radius(k, robot.safe_distance, goal_eps),
                                             f"the packing radius R({k})")


def validate_plan(problem: Problem, trajectory: Trajectory, robot: RobotConfig | None = None,
                  goal_eps: float = 0.05) -> Validation:
    """Judge a team's trajectory (every planner's output goes through here, once)."""
    robot = robot or RobotConfig()
    judge = replace(robot, heat_margin=0.0, inflation_cap=None)    # reachability for the disc itself, radius r
    states, times, n = trajectory.states, trajectory.times, problem.num_robots
    scene = problem.scene
    obst = obstacle_violations(scene, states, times, robot.radius) if scene.has_geometry else [[] for _ in range(n)]
    pair = pair_violations(states, times, robot.safe_distance)
    results, all_goals, groups = [], True, task_groups(problem)
    for i, task in enumerate(problem.tasks):
        arrived = None if trajectory.arrived is None else bool(trajectory.arrived[i])
        goal, goal_reasons, goal_status = _goal_verdict(problem, i, states[-1, i], arrived, judge,
                                                        tolerance(groups, i, robot, goal_eps))
        all_goals &= goal is not None or goal_status == RobotStatus.UNREACHABLE_GOAL
        status = (RobotStatus.OBSTACLE_COLLISION if obst[i] else RobotStatus.ROBOT_COLLISION if pair[i]
                  else goal_status or RobotStatus.REACHED)
        reasons = tuple(obst[i] + pair[i] + goal_reasons)
        results.append(RobotResult(i, task.label, tuple(map(float, problem.starts[i])),
                                   None if goal is None else tuple(map(float, goal)),
                                   np.column_stack([times, states[:, i]]), status.success and not reasons,
                                   reasons, status))
    checked = ("robot pairs",) + (("obstacles",) if scene.has_geometry else ()) + (("goals",) if all_goals else ())
    return Validation(tuple(results), checked)
