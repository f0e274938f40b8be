"""What every baseline shares: goal extraction, a time budget, time stamps and the one judge.

A baseline implements `solve(problem, goals, deadline, rng) -> states (T, N, 2)` (synchronised
waypoints, any spacing) or raises; `BaselinePlanner.plan` does the rest the same way for all:
the starts are checked, the goals extracted (timed on their own), the waypoints time-stamped at
the same speed limit as lhd's (max_speed_units: each step as long as its fastest robot needs), and the trajectory
judged by `validate_plan` against the problem alone. A solver that fails returns its starts as
the trajectory, so every robot is judged (GOAL_NOT_REACHED) and the reason is kept in info.
A goal the map seals off from its robot's start (sealed_goals) fails a searching planner at once,
before its solver runs (`searches_map`): no planner can reach it, and a sampling planner would
otherwise spend its whole budget finding that out (the reachability experiment's sealed apple).
The diffusion baselines sample paths without searching the map, so they are left to run to it.
"""
from __future__ import annotations

import time

import numpy as np

from lhd.baselines.goals import GroundingGoals, extract_goals
from lhd.config import PlannerConfig, RobotConfig
from lhd.planning.heat_planner import max_speed_units
from lhd.planning.interface import Plan, Problem
from lhd.planning.trajectory import Trajectory
from lhd.planning.validation import check_starts, connected_goals, validate_plan

POINT_ROBOT = RobotConfig(radius=1e-6, heat_margin=0.0)   # the thinnest robot: what it cannot reach, none can


class BaselineFailure(RuntimeError):
    """The baseline found no plan within its budget (recorded as a failed plan, not a crash)."""


def sealed_goals(problem: Problem, goals: np.ndarray) -> np.ndarray:
    """(N,) bool: robots whose goal (N, 2) lies in no free space connected to their start on the scene's
    grid, for a point robot (cells whose centre is inside an obstacle box or on the border are walls,
    4-connected): a passage any robot fits through is open, so a True is a goal no planner reaches."""
    return np.array([not connected_goals(problem.scene, problem.starts[i], np.asarray(goals[i])[None], POINT_ROBOT)[0]
                     for i in range(problem.num_robots)], dtype=bool)


class BaselinePlanner:
    """Base of the baselines; subclasses set `method` and implement `solve`."""
    method = "baseline"
    searches_map = True        # a search over the map's free space: a sealed goal fails before solve

    def __init__(self, goal_source: str = "true", time_budget: float = 180.0, config: PlannerConfig | None = None,
                 grounding: GroundingGoals | None = None):
        self.goal_source, self.time_budget = goal_source, float(time_budget)
        self.config = (config or PlannerConfig()).validate()
        self.grounding = grounding
        self.name = f"{self.method}-{goal_source}"

    def solve(self, problem: Problem, goals: np.ndarray, deadline: float, rng: np.random.Generator) -> np.ndarray:
        """(T, N, 2) states from the starts to `goals` by time.perf_counter() `deadline`, or BaselineFailure;
        what it puts in self.notes (reset for each plan) goes into the plan's info."""
        raise NotImplementedError

    def plan(self, problem: Problem, seed: int = 0) -> Plan:
        robot, sampler = self.config.robot, self.config.sampler
        t0 = time.perf_counter()
        check_starts(problem, robot.radius, robot.safe_distance)
        goals, goal_time = extract_goals(problem, self.goal_source, self.grounding)
        t1 = time.perf_counter()
        info = {"goal_source": self.goal_source, "goals": np.round(goals, 6).tolist(), "seed": seed,
                "solver": getattr(self, "solver", self.method)}
        self.notes = {}
        try:
            sealed = np.flatnonzero(sealed_goals(problem, goals)) if self.searches_map else ()
            if len(sealed):
                who = f"robot {sealed[0]} is" if len(sealed) == 1 else f"robots {', '.join(map(str, sealed))} are"
                raise BaselineFailure(f"the goal of {who} sealed off from its start by the map's walls "
                                      "(no path for any planner)")
            states = self.solve(problem, goals, t1 + max(self.time_budget - (t1 - t0), 0.0),
                                np.random.default_rng(seed))
            info["solved"] = True
        except BaselineFailure as e:
            states = np.asarray(problem.starts, float)[None]
            info.update(solved=False, failure=str(e))
        info.update(self.notes)
        t2 = time.perf_counter()
        if len(states) == 1:
            trajectory = Trajectory(np.zeros(1), states)
        else:
            trajectory = Trajectory.from_states(states, max_speed_units(sampler, problem.scene))
        validation = validate_plan(problem, trajectory, robot, sampler.goal_eps)
        t3 = time.perf_counter()
        info["validated"] = list(validation.checked)
        timings = {"goal_extraction": goal_time, "planning": t2 - t1, "validation": t3 - t2, "total": t2 - t0}
        return Plan(self.name, validation.robots, timings, info, problem.scene.workspace)
