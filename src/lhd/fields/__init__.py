"""Score fields, the contract between a field provider and the planner.

A provider maps (scene, tasks) to ScoreFields: the score of every distinct target at
every noise level, and what else it knows (the reachable heat domain, its view of the
obstacles, goal regions). What a provider can give is declared once in its
`capabilities`, so that the planner and the benchmarks never probe with hasattr or
None checks. Providers: lhd.heat.oracle.OracleFieldProvider (exact heat),
lhd.planning.learned.LearnedFieldProvider (the score network).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np

from lhd.scenes.scene import Scene
from lhd.scenes.tasks import Task


@dataclass(frozen=True, eq=False)
class ScoreFields:
    """sigma (L,) ascending units; score (L, K, H, W, 2) units^-1 (x, y) for K distinct targets;
    target_of_robot (N,) index into K; reachable (K, H, W) or None when unknown (learned)."""
    sigma: np.ndarray
    score: np.ndarray
    target_of_robot: np.ndarray
    sources: tuple[np.ndarray, ...]          # per target (n_k, 2) units: goal candidates
    reachable: np.ndarray | None
    insulated: np.ndarray | None
    obstacles: np.ndarray | None = None      # (H, W) predicted obstacle mask (learned); None: the scene's own
    goal_regions: np.ndarray | None = None   # (K, H, W) bool: where target k's robots may count as arrived
                                             # (learned: the grounding head's map); None: anywhere
    goal_logits: np.ndarray | None = None    # (K, H, W) the grounding head's goal logits (learned); None: none

    @property
    def shape(self) -> tuple[int, int]:
        return self.score.shape[2:4]


@dataclass(frozen=True)
class ProviderCapabilities:
    """What a field provider gives besides the score."""
    exact_obstacles: bool       # fields come from the scene's true geometry: the shield may use it
    estimated_obstacles: bool   # ScoreFields.obstacles: its own obstacle map (the shield uses that instead)
    goal_regions: bool          # ScoreFields.goal_regions: where a robot may count as arrived
    reachability: bool          # ScoreFields.reachable: the heat domain of each target
    timings: bool               # last_timings: a break-down of its last fields() call (seconds)
    warm_up: bool               # warm_up(scene) builds per-map state worth keeping out of a timing


class FieldProvider(Protocol):
    name: str
    capabilities: ProviderCapabilities
    last_timings: dict[str, float]

    def fields(self, scene: Scene, tasks: Sequence[Task], levels: int | None = None) -> ScoreFields:
        """Score fields of the tasks' distinct targets on the scene; levels: the smallest this many
        noise levels are enough (a provider may give more; None: every level)."""

    def warm_up(self, scene: Scene) -> None:
        """Per-map set-up ahead of timing (a no-op where there is none)."""


def source_key(points: np.ndarray) -> tuple[float, ...]:
    """Order-independent key of a source set (n, 2): its points sorted as rows, rounded to 1e-9."""
    p = np.round(np.asarray(points, dtype=float).reshape(-1, 2), 9)
    return tuple(p[np.lexsort((p[:, 1], p[:, 0]))].ravel())
