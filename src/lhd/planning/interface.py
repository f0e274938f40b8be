"""The planner contract every planner implements (ours, the oracle, learned, baselines).

A Problem holds the scene, per-robot starts and tasks; `Planner.plan(problem, seed)`
returns a Plan: per-robot trajectories with time stamps, goals, success and
failure reasons, team success and timings.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, Sequence

import numpy as np

from lhd.scenes.scene import Scene


class ProblemError(ValueError):
    """A planning problem that cannot be planned as given (bad start, unknown object, ...)."""


@dataclass(frozen=True)
class Task:
    """What one robot must do: follow an instruction, or reach given goal coordinates."""
    instruction: str | None = None
    goal: tuple[float, float] | None = None

    def __post_init__(self):
        if (self.instruction is None) == (self.goal is None):
            raise ProblemError("a task has exactly one of an instruction or a goal position")

    @property
    def label(self) -> str:
        return self.instruction if self.instruction is not None else f"goal ({self.goal[0]:.3f}, {self.goal[1]:.3f})"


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


@dataclass(frozen=True)
class RobotResult:
    robot: int
    task: str
    start: tuple[float, float]
    goal: tuple[float, float] | None        # the goal the robot was judged against
    waypoints: np.ndarray                    # (T, 3): t (s), x, y (units)
    success: bool
    reasons: tuple[str, ...] = ()


@dataclass(frozen=True)
class Plan:
    planner: str
    robots: tuple[RobotResult, ...]
    timings: dict[str, float] = field(default_factory=dict)   # seconds: fields, sampling, validation, total
    info: dict = field(default_factory=dict)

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
        return {
            "planner": self.planner,
            "team_success": self.success,
            "timings": {k: float(v) for k, v in self.timings.items()},
            "robots": [{
                "id": r.robot, "instruction": r.task, "start": list(r.start),
                "goal": None if r.goal is None else list(r.goal),
                "waypoints": np.round(r.waypoints, 6).tolist(),
                "success": r.success, "reasons": list(r.reasons)} for r in self.robots],
            "info": self.info,
        }


class Planner(Protocol):
    name: str

    def plan(self, problem: Problem, seed: int = 0) -> Plan:
        ...
