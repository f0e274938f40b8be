"""What one robot must do (an instruction or a goal position) and where that puts heat sources."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lhd.scenes.instructions import InstructionError, parse_instruction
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


def task_sources(scene: Scene, task: Task) -> np.ndarray:
    """(n, 2) goal candidates of a task: every instance of the named object, or the goal."""
    if task.goal is not None:
        return np.array([task.goal], dtype=float)
    try:
        kind = parse_instruction(task.instruction)
    except InstructionError as e:
        raise ProblemError(str(e)) from None
    inst = scene.instances(kind)
    if not inst:
        present = ", ".join(scene.kinds) or "none"
        raise ProblemError(f"instruction {task.instruction!r} names {kind!r}, which is not in the scene "
                           f"(objects present: {present})")
    return np.array([o.position for o in inst], dtype=float)
