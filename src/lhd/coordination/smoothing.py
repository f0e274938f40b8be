"""Shortcuts of a coordinated team's paths that keep every clearance.

A grid path turns at cell centres and waits in place; `shortcut` replaces a robot's positions
between steps a and b by the straight line from its position at a to its position at b, walked
at constant speed over the same steps, wherever that line keeps clearance >= r from the
obstacles (exact segment clearance) and the robot stays D = slack * d_safe from every other
robot on every step (closest_approach, the validator's rule). Robots are shortcut one after
another against the others' current paths, so the team stays conflict-free, every robot keeps
its clock (arrival steps only move earlier or stay), and a step is never longer than before:
the line is no longer than the path it replaces.
"""
from __future__ import annotations

import numpy as np

from lhd.geometry.clearance import Clearance
from lhd.planning.validation import closest_approach


def line_ok(path: np.ndarray, others: np.ndarray, a: int, b: int, clearance: Clearance, radius: float,
            d_safe: float) -> bool:
    """Whether a robot on `path` (T, 2) may walk straight from its state at step a to that at step b,
    among the other robots' states `others` (T, N - 1, 2)."""
    p, q = path[a], path[b]
    if not clearance.segment_keeps(p, q, radius):
        return False
    if others.shape[1] == 0:
        return True
    s = np.linspace(0.0, 1.0, b - a + 1)[:, None]
    rel = (p + s * (q - p))[:, None] - others[a:b + 1]               # (b - a + 1, N - 1, 2)
    return bool(closest_approach(rel[:-1], rel[1:]).min() >= d_safe)


def arrival_step(states: np.ndarray, i: int) -> int:
    """The first step from which robot i no longer moves."""
    moved = np.flatnonzero(np.linalg.norm(states[1:, i] - states[-1, i], axis=-1) > 1e-12)
    return 0 if not len(moved) else int(moved[-1]) + 1


def shortcut(states: np.ndarray, clearance: Clearance, radius: float, d_safe: float) -> np.ndarray:
    """(T, N, 2) states with each robot's path shortcut (module docstring)."""
    out = np.array(states, dtype=float)
    for i in range(out.shape[1]):
        end, a = arrival_step(out, i), 0
        others = np.delete(out, i, axis=1)                               # fixed while robot i is shortcut
        while a < end:
            lo, hi = a + 1, end                   # a -> a + 1 is the robot's own step: always allowed
            while lo < hi:                        # the farthest b the line reaches (bisection)
                mid = (lo + hi + 1) // 2
                if line_ok(out[:, i], others, a, mid, clearance, radius, d_safe):
                    lo = mid
                else:
                    hi = mid - 1
            if lo > a + 1:
                s = np.linspace(0.0, 1.0, lo - a + 1)[:, None]
                out[a:lo + 1, i] = out[a, i] + s * (out[lo, i] - out[a, i])
            a = lo
    return out
