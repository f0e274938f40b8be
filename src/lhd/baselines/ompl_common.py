"""What the two OMPL baselines share: loading the bindings quietly, states as arrays, geometry checks.

OMPL (PyPI `ompl`, the official bindings) has no multi-robot planner; lhd.baselines.ompl_joint
plans the team in its joint space, lhd.baselines.ompl_prioritised one robot at a time in
space-time. Both check states and motions with the same exact geometry the validator uses
(segment-box distance for obstacles, the closed-form closest approach for robot pairs), so a
motion OMPL accepts is one the validator accepts; the validator still judges the result.
"""
from __future__ import annotations

import functools

import numpy as np

from lhd.planning.validation import closest_approach
from lhd.scenes.scene import Scene


def load_ompl():
    """(ompl.base, ompl.geometric) with OMPL's console output off; ImportError with the install hint."""
    try:
        from ompl import base as ob, geometric as og, util as ou
    except ImportError as e:
        raise ImportError("the ompl baselines need PyPI ompl: pip install 'lhd[bench]'") from e
    if hasattr(ou, "setLogLevel") and hasattr(ou, "LogLevel"):
        ou.setLogLevel(ou.LogLevel.LOG_NONE)
    return ob, og


def state_array(state, dim: int) -> np.ndarray:
    """(dim,) array of an OMPL real-vector state."""
    return np.array([state[k] for k in range(dim)], dtype=float)


def set_state(state, values) -> None:
    for k, v in enumerate(values):
        state[k] = float(v)


def box_space(ob, low, high):
    """A RealVectorStateSpace with per-dimension bounds."""
    space = ob.RealVectorStateSpace(len(low))
    bounds = ob.RealVectorBounds(len(low))
    for k, (lo, hi) in enumerate(zip(low, high)):
        bounds.setLow(k, float(lo))
        bounds.setHigh(k, float(hi))
    space.setBounds(bounds)
    return space


def team_clear(scene: Scene, a: np.ndarray, b: np.ndarray, radius: float, d_safe: float) -> bool:
    """Whether the team moving linearly a -> b (N, 2) keeps clearance r from obstacles and the border
    and d_safe between every pair (exact: the validator's geometry). The robots' segments go one by one
    through BoxClearance.segment_keeps (plain Python, the first too near an obstacle ends the check), then
    every pair at once through closest_approach: this check is most of a joint planner's time, and the
    numpy form over all robots and boxes costs 3-4x as much on a motion that clears, 20-35x on one
    the first robot already fails."""
    clearance = scene.exact_clearance
    for p0, p1 in zip(a.tolist(), b.tolist()):
        if not clearance.segment_keeps(p0, p1, radius):
            return False
    if len(a) < 2:
        return True
    i, j = _pairs(len(a))
    return bool(np.all(closest_approach(a[i] - a[j], b[i] - b[j]) >= d_safe))


@functools.lru_cache(maxsize=64)
def _pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Every robot pair (i < j) of a team of n."""
    return np.triu_indices(n, 1)


def path_states(ob_path, dim: int) -> np.ndarray:
    """(T, dim) states of an OMPL PathGeometric."""
    return np.array([state_array(ob_path.getState(k), dim) for k in range(ob_path.getStateCount())])
