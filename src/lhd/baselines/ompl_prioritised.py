"""`ompl-prrt`: prioritised planning (Erdmann and Lozano-Perez 1987) with RRT* (Karaman and Frazzoli
2011) for each robot in space-time.

Robots are planned in index order. Robot k plans in (x, y, tau), tau = t * max_speed (units, so
the speed limit is the cone |d(x, y)| <= d tau), tau in [0, TAU_MAX]; the robots before it are
moving obstacles along their space-time paths and, after their last state, parked on their
goals. A motion is valid when tau increases, the speed limit holds, the robot keeps r from the
obstacles (exact segment distance) and d_safe from every earlier robot over the whole motion
(the closed-form closest approach on each piece between the earlier robots' breakpoints). The
goal region is the robot's goal point (within GOAL_TOL) at a time from which it can stay parked
without an earlier robot coming closer than d_safe; goal states are sampled there.

RRT* is anytime: it runs in chunks of up to CHUNK seconds until it holds an exact solution or the
robot's share of the case's budget is spent (an even split of what is left over the robots still
to plan). A robot that finds no path fails the case.
"""
from __future__ import annotations

import time

import numpy as np

from lhd.baselines.base import BaselineFailure, BaselinePlanner
from lhd.baselines.ompl_common import box_space, load_ompl, path_states, set_state, state_array
from lhd.planning.interface import Problem
from lhd.planning.validation import closest_approach

TAU_MAX, GOAL_TOL, CHUNK = 8.0, 0.01, 1.0


class SpaceTimeObstacles:
    """Earlier robots' space-time paths: (tau (T_k,), xy (T_k, 2)) each, parked after the end."""

    def __init__(self, d_safe: float):
        self.paths: list[tuple[np.ndarray, np.ndarray]] = []
        self.d_safe = d_safe

    def add(self, taus: np.ndarray, xy: np.ndarray) -> None:
        self.paths.append((np.asarray(taus, float), np.asarray(xy, float)))

    def clear(self, p0: np.ndarray, tau0: float, p1: np.ndarray, tau1: float) -> bool:
        """Whether a robot moving linearly p0 @ tau0 -> p1 @ tau1 keeps d_safe from every earlier robot."""
        for taus, xy in self.paths:
            cut = np.unique(np.concatenate([[tau0, tau1], taus[(taus > tau0) & (taus < tau1)]]))
            frac = (cut - tau0) / max(tau1 - tau0, 1e-12)
            me = p0 + frac[:, None] * (p1 - p0)
            other = np.stack([np.interp(cut, taus, xy[:, 0]), np.interp(cut, taus, xy[:, 1])], -1)
            sep = me - other
            if len(cut) == 1:
                sep = np.concatenate([sep, sep])
            if np.any(closest_approach(sep[:-1], sep[1:]) < self.d_safe):
                return False
        return True

    def can_park(self, p: np.ndarray, tau: float) -> bool:
        """Whether a robot standing at p from tau on keeps d_safe from every earlier robot."""
        end = max([tau] + [float(t[-1]) for t, _ in self.paths]) + 1.0
        return self.clear(p, tau, p, end)


def _checkers(ob, si, scene, robot, obstacles: SpaceTimeObstacles):
    """(state validity function, MotionValidator instance) of one robot in space-time."""
    r = robot.radius

    def valid(state) -> bool:
        x = state_array(state, 3)
        return bool(scene.clearance(x[:2]) >= r) and obstacles.clear(x[:2], x[2], x[:2], x[2])

    class Motion(ob.MotionValidator):
        def checkMotion(self, s1, s2, *_):
            a, b = state_array(s1, 3), state_array(s2, 3)
            if b[2] <= a[2] or np.linalg.norm(b[:2] - a[:2]) > b[2] - a[2]:
                return False
            if scene.exact_clearance.segment(a[None, :2], b[None, :2])[0] < r:
                return False
            return obstacles.clear(a[:2], a[2], b[:2], b[2])

    return valid, Motion(si)


def _goal_region(ob, si, goal: np.ndarray, start: np.ndarray, obstacles: SpaceTimeObstacles, rng):
    """A sampleable goal region: the goal point at any tau from which the robot can stay parked."""
    earliest = float(np.linalg.norm(goal - start))

    class Goal(ob.GoalSampleableRegion):
        def distanceGoal(self, state):
            x = state_array(state, 3)
            d = float(np.linalg.norm(x[:2] - goal))
            return d if d > GOAL_TOL or obstacles.can_park(x[:2], x[2]) else 1.0 + d

        def sampleGoal(self, state):
            set_state(state, [goal[0], goal[1], rng.uniform(earliest, TAU_MAX)])

        def maxSampleCount(self):
            return 1 << 30

    region = Goal(si)
    region.setThreshold(GOAL_TOL)
    return region


class PrioritisedRRTStarPlanner(BaselinePlanner):
    method = "ompl-prrt"
    solver = "ompl RRTstar (prioritised, space-time)"

    def __init__(self, goal_source: str = "true", time_budget: float = 180.0, range_: float = 0.25,
                 chunk: float = CHUNK, **kw):
        super().__init__(goal_source, time_budget, **kw)
        self.range, self.chunk = range_, chunk

    def _plan_robot(self, ob, og, scene, start, goal, obstacles, deadline, rng) -> np.ndarray:
        space = box_space(ob, [-1.0, -1.0, 0.0], [1.0, 1.0, TAU_MAX])
        si = ob.SpaceInformation(space)
        valid, motion = _checkers(ob, si, scene, self.config.robot, obstacles)
        si.setStateValidityChecker(valid)
        si.setMotionValidator(motion)
        si.setup()
        pdef = ob.ProblemDefinition(si)
        s = si.allocState()
        set_state(s, [start[0], start[1], 0.0])
        pdef.addStartState(s)
        pdef.setGoal(_goal_region(ob, si, goal, start, obstacles, rng))
        pdef.setOptimizationObjective(ob.PathLengthOptimizationObjective(si))
        planner = og.RRTstar(si)
        planner.setRange(self.range)
        planner.setProblemDefinition(pdef)
        planner.setup()
        while not pdef.hasExactSolution() and time.perf_counter() < deadline:
            planner.solve(max(min(self.chunk, deadline - time.perf_counter()), 0.01))
        if not pdef.hasExactSolution():
            return None
        return path_states(pdef.getSolutionPath(), 3)

    def solve(self, problem: Problem, goals: np.ndarray, deadline: float, rng: np.random.Generator) -> np.ndarray:
        ob, og = load_ompl()
        if hasattr(ob, "RNG") and hasattr(ob.RNG, "setSeed"):
            ob.RNG.setSeed(int(rng.integers(1, 2 ** 31)))
        obstacles = SpaceTimeObstacles(self.config.robot.safe_distance)
        n = problem.num_robots
        for k in range(n):
            share = (deadline - time.perf_counter()) / (n - k)
            path = self._plan_robot(ob, og, problem.scene, problem.starts[k], np.asarray(goals[k]), obstacles,
                                    time.perf_counter() + share, rng)
            if path is None:
                raise BaselineFailure(f"RRT* found no space-time path for robot {k} (priority {k}) in its budget")
            obstacles.add(path[:, 2], path[:, :2])
        return synchronise(obstacles.paths)


def synchronise(paths: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """(T, N, 2) positions of every robot at the union of all breakpoints (parked after its end)."""
    taus = np.unique(np.concatenate([t for t, _ in paths]))
    return np.stack([np.stack([np.interp(taus, t, xy[:, 0]), np.interp(taus, t, xy[:, 1])], -1)
                     for t, xy in paths], axis=1)
