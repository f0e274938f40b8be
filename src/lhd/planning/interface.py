"""The planner contract every planner implements (ours, the oracle, learned, baselines).

A Problem holds the scene, per-robot starts and tasks; `Planner.plan(problem, seed)`
returns a Plan: per-robot trajectories with time stamps, goals, success and
failure reasons, team success and timings.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Protocol, Sequence

import numpy as np

from lhd.geometry.grid import Workspace
from lhd.scenes.scene import Scene
from lhd.scenes.tasks import ProblemError, Task  # noqa: F401  (part of the planner contract)


@dataclass(frozen=True, eq=False)
class Problem:
    scene: Scene
    starts: np.ndarray            # (N, 2) units
    tasks: tuple[Task, ...]       # N

    @property
    def num_robots(self) -> int:
        return len(self.tasks)

    @classmethod
    def from_instructions(cls, scene: Scene, starts, instructions: Sequence[str]) -> "Problem":
        return cls(scene, np.asarray(starts, dtype=float).reshape(-1, 2), tuple(Task(instruction=i) for i in instructions))

    @classmethod
    def from_goals(cls, scene: Scene, starts, goals) -> "Problem":
        goals = np.asarray(goals, dtype=float).reshape(-1, 2)
        return cls(scene, np.asarray(starts, dtype=float).reshape(-1, 2),
                   tuple(Task(goal=(float(g[0]), float(g[1]))) for g in goals))


class RobotStatus(str, Enum):
    """Outcome of one robot, as judged by lhd.planning.validation.validate_plan (OMPL-style)."""
    REACHED = "reached"                          # ended within eps of a reachable goal, collision-free
    GOAL_NOT_REACHED = "goal_not_reached"        # collision-free, but ended farther than eps
    OBSTACLE_COLLISION = "obstacle_collision"    # a segment comes closer than r to an obstacle or the border
    ROBOT_COLLISION = "robot_collision"          # a segment comes closer than d_safe to another robot
    UNREACHABLE_GOAL = "unreachable_goal"        # no instance of its goal is connected to its start
    NOT_VALIDATED = "not_validated"              # image only: no goal position to judge against; the
                                                 # robot settled at its field's goal (success stands)

    @property
    def success(self) -> bool:
        return self in (RobotStatus.REACHED, RobotStatus.NOT_VALIDATED)


@dataclass(frozen=True)
class RobotResult:
    """One robot's outcome; plan.json's robot entry has the same names (plus *_m in metres)."""
    robot: int                               # index i of the robot in the problem
    instruction: str                         # its instruction, or "goal (x, y)" for a goal position
    start: tuple[float, float]
    goal: tuple[float, float] | None        # the goal the robot was judged against
    waypoints: np.ndarray                    # (T, 3): t (s), x, y (units)
    success: bool
    reasons: tuple[str, ...] = ()
    status: RobotStatus | None = None        # None: not judged by validate_plan (a hand-made result)


@dataclass(frozen=True)
class Plan:
    planner: str
    robots: tuple[RobotResult, ...]
    timings: dict[str, float] = field(default_factory=dict)   # seconds: fields, sampling, validation; total =
                                                              # the planning time (the validation apart)
    info: dict = field(default_factory=dict)
    workspace: Workspace = field(default_factory=Workspace)     # the scene's rectangle and its metres

    @property
    def success(self) -> bool:
        return all(r.success for r in self.robots)

    @property
    def num_robots(self) -> int:
        return len(self.robots)

    def positions(self) -> np.ndarray:
        """(T, N, 2) synchronised positions (all robots share time stamps)."""
        return np.stack([r.waypoints[:, 1:] for r in self.robots], axis=1)

    def times(self) -> np.ndarray:
        return self.robots[0].waypoints[:, 0]

    def to_dict(self) -> dict:
        """plan.json: positions in workspace units (start, goal, waypoints [t, x, y]) and in metres
        (start_m, goal_m, waypoints_m [t, x_m, y_m]), with the workspace that relates the two."""
        ws = self.workspace
        metres = lambda p: np.round(ws.to_metres(p), 6).tolist()       # noqa: E731
        return {
            "planner": self.planner,
            "team_success": self.success,
            "timings": {k: float(v) for k, v in self.timings.items()},
            "workspace": {"extent_units": list(ws.extent), "size_m": list(ws.size_m),
                          "metres_per_unit": ws.metres_per_unit, "origin_m": list(ws.origin_m),
                          "positions": "units: the workspace rectangle, longer side [-1, 1]; *_m: metres, "
                                       "m = origin_m + metres_per_unit * units; t in seconds"},
            "robots": [{
                "robot": r.robot, "instruction": r.instruction, "start": list(r.start),
                "goal": None if r.goal is None else list(r.goal),
                "start_m": metres(r.start), "goal_m": None if r.goal is None else metres(r.goal),
                "waypoints": np.round(r.waypoints, 6).tolist(),
                "waypoints_m": np.round(np.column_stack([r.waypoints[:, 0], ws.to_metres(r.waypoints[:, 1:])]),
                                        6).tolist(),
                "success": r.success, "status": None if r.status is None else r.status.value,
                "reasons": list(r.reasons)} for r in self.robots],
            "info": self.info,
        }


class Planner(Protocol):
    """Every planner (ours, baselines): a problem in, a Plan judged by validate_plan out."""
    name: str

    def plan(self, problem: Problem, seed: int = 0) -> Plan:
        ...
