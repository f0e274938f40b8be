"""Goal extraction for the baselines: a goal point per robot from its instruction.

The paper gives every baseline Lang-SAM (text -> mask -> point). Two sources here:

* "true": the object's true position (the baseline's best case); of several instances of the
  object, the one nearest the robot's start (no reachability check, as the baselines have none);
* "grounding": lhd's own grounding head on the same image and instruction (a fair
  vision-language front end): `LearnedFieldProvider.ground`'s goal map of the instruction (the head alone), and
  the centroid of its largest connected region (no region: the cell of the highest goal logit is
  not exposed, so the robot is given its own start and fails).

Tasks given as coordinates keep their coordinates under either source.
"""
from __future__ import annotations

import time

import numpy as np
from scipy import ndimage

from lhd.geometry.grid import grid_to_world
from lhd.planning.interface import Problem
from lhd.scenes.tasks import task_sources

GOAL_SOURCES = ("true", "grounding")


def true_goals(problem: Problem) -> np.ndarray:
    """(N, 2): per robot the instance of its object nearest its start."""
    out = []
    for start, task in zip(problem.starts, problem.tasks):
        cands = task_sources(problem.scene, task)
        out.append(cands[int(np.argmin(np.linalg.norm(cands - start, axis=-1)))])
    return np.array(out, dtype=float)


def region_point(goal_map: np.ndarray) -> np.ndarray | None:
    """(2,) workspace centroid of the largest connected region of a (H, W) bool map; None if empty."""
    labels, n = ndimage.label(goal_map)
    if n == 0:
        return None
    sizes = ndimage.sum(goal_map, labels, index=np.arange(1, n + 1))
    rows, cols = np.nonzero(labels == 1 + int(np.argmax(sizes)))
    return grid_to_world(np.array([rows.mean(), cols.mean()]), goal_map.shape)


class GroundingGoals:
    """Goal points from the grounding head of a LearnedFieldProvider (module docstring)."""

    def __init__(self, provider=None):
        self._provider = provider

    @property
    def provider(self):
        if self._provider is None:
            from lhd.planning.learned import LearnedFieldProvider
            self._provider = LearnedFieldProvider()
        return self._provider

    def __call__(self, problem: Problem) -> np.ndarray:
        texts = [t.instruction for t in problem.tasks if t.instruction is not None]
        maps = {}
        if texts:
            distinct = list(dict.fromkeys(texts))
            goal_maps, _ = self.provider.ground(problem.scene.image, distinct)
            maps = dict(zip(distinct, goal_maps))
        out = []
        for start, task in zip(problem.starts, problem.tasks):
            point = np.array(task.goal, float) if task.goal is not None else region_point(maps[task.instruction])
            out.append(start if point is None else point)
        return np.array(out, dtype=float)


def extract_goals(problem: Problem, source: str, grounding: GroundingGoals | None = None) -> tuple[np.ndarray, float]:
    """((N, 2) goal points, seconds it took) from the named source."""
    if source not in GOAL_SOURCES:
        raise ValueError(f"unknown goal source {source!r} (choose from {', '.join(GOAL_SOURCES)})")
    t0 = time.perf_counter()
    goals = true_goals(problem) if source == "true" else (grounding or GroundingGoals())(problem)
    return goals, time.perf_counter() - t0
