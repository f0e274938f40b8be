"""Time stamps for sampler states under a maximum speed."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def time_stamps(states: np.ndarray, max_speed: float) -> tuple[np.ndarray, np.ndarray]:
    """Synchronised time stamps for states (T, N, 2).

    Each step lasts as long as its fastest robot needs at `max_speed` (units/s), so
    every robot stays at or under the speed limit and all robots share one clock;
    steps in which no robot moves are dropped. Returns (times (T',), states (T', N, 2)).
    """
    disp = np.linalg.norm(np.diff(states, axis=0), axis=-1).max(axis=1)     # (T-1,)
    keep = np.concatenate([[True], disp > 1e-12])
    states = states[keep]
    dt = disp[disp > 1e-12] / max_speed
    return np.concatenate([[0.0], np.cumsum(dt)]), states


def resample_uniform(times: np.ndarray, states: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Linear interpolation of synchronised states (T, N, 2) on a uniform clock of step dt (s)."""
    t = np.arange(0.0, times[-1] + 1e-12, dt) if times[-1] > 0 else np.array([0.0])
    out = np.stack([np.stack([np.interp(t, times, states[:, i, a]) for a in range(2)], -1)
                    for i in range(states.shape[1])], axis=1)
    return t, out


@dataclass(frozen=True, eq=False)
class Trajectory:
    """What a planner hands to validation: synchronised waypoints of the whole team.

    times (T,) seconds; states (T, N, 2) units; arrived (N,) bool or None: the planner's own
    claim that a robot reached its goal, used only where no goal position is known (image only).
    """
    times: np.ndarray
    states: np.ndarray
    arrived: np.ndarray | None = None

    @classmethod
    def from_states(cls, states: np.ndarray, max_speed: float, arrived: np.ndarray | None = None) -> "Trajectory":
        """Time-stamp sampler states (T, N, 2) at max_speed (time_stamps)."""
        times, kept = time_stamps(states, max_speed)
        return cls(times, kept, arrived)
