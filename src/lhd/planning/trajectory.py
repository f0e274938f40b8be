"""Time stamps for sampler states under a maximum speed."""
from __future__ import annotations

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
