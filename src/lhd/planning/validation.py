"""Checks of a finished plan against the real (not inflated) obstacles, robot pairs and goals.

Everything is checked continuously along segments: a robot's segment against
every obstacle box (exact segment-box distance) and the workspace border, and
each pair of robots over each synchronised segment (exact minimum of the
linear relative motion).
"""
from __future__ import annotations

import numpy as np

from lhd.planning.interface import Problem, ProblemError
from lhd.planning.sampler import segment_pair_min_distance
from lhd.scenes.geometry import border_distance, segment_distance_to_boxes
from lhd.scenes.scene import Scene


def segment_clearance(scene: Scene, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Minimum distance (units) to obstacles and the border along segments p0 -> p1 (..., 2)."""
    obst = segment_distance_to_boxes(p0, p1, scene.bounds)
    border = np.minimum(border_distance(p0), border_distance(p1))    # the workspace is convex
    return np.minimum(obst, border)


def check_starts(problem: Problem, radius: float, d_safe: float) -> None:
    """Raise ProblemError naming the first bad start."""
    s = problem.starts
    if problem.num_robots <= 0:
        raise ProblemError("the number of robots must be positive")
    if s.shape != (problem.num_robots, 2):
        raise ProblemError(f"got {len(s)} starts for {problem.num_robots} robots")
    for i, p in enumerate(s):
        if not np.all(np.isfinite(p)) or np.any(np.abs(p) > 1.0):
            raise ProblemError(f"start of robot {i} ({p[0]:.3f}, {p[1]:.3f}) is outside the workspace [-1, 1]^2")
        c = float(problem.scene.clearance(p))
        if problem.scene.has_geometry and c < radius:
            raise ProblemError(f"start of robot {i} ({p[0]:.3f}, {p[1]:.3f}) is inside an obstacle or the border "
                               f"(clearance {c:.3f} < robot radius {radius})")
    if len(s) > 1:
        d = np.linalg.norm(s[:, None] - s[None], axis=-1)
        np.fill_diagonal(d, np.inf)
        i, j = np.unravel_index(np.argmin(d), d.shape)
        if d[i, j] < d_safe:
            raise ProblemError(f"starts of robots {min(i, j)} and {max(i, j)} are {d[i, j]:.3f} apart, "
                               f"closer than d_safe = {d_safe}")


def obstacle_violations(scene: Scene, pos: np.ndarray, times: np.ndarray, radius: float) -> list[list[str]]:
    """Per robot reasons for pos (T, N, 2)."""
    n = pos.shape[1]
    out: list[list[str]] = [[] for _ in range(n)]
    if len(pos) < 2:
        clr = scene.clearance(pos[0])[None]
    else:
        clr = segment_clearance(scene, pos[:-1], pos[1:])            # (T-1, N)
    for i in range(n):
        bad = np.flatnonzero(clr[:, i] < radius - 1e-9)
        if len(bad):
            out[i].append(f"collides with an obstacle at t={times[bad[0]]:.2f}s "
                          f"(clearance {clr[bad[0], i]:.3f} < r = {radius})")
    return out


def pair_violations(pos: np.ndarray, times: np.ndarray, d_safe: float) -> list[list[str]]:
    n = pos.shape[1]
    out: list[list[str]] = [[] for _ in range(n)]
    if n < 2:
        return out
    if len(pos) < 2:
        dmin = np.linalg.norm(pos[0][:, None] - pos[0][None], axis=-1)[None]
    else:
        dmin = segment_pair_min_distance(pos[:-1], pos[1:])                 # (T-1, N, N)
    for i in range(n):
        for j in range(i + 1, n):
            bad = np.flatnonzero(dmin[:, i, j] < d_safe - 1e-9)
            if len(bad):
                msg = f"closer than d_safe = {d_safe} to robot {{}} at t={times[bad[0]]:.2f}s ({dmin[bad[0], i, j]:.3f})"
                out[i].append(msg.format(j))
                out[j].append(msg.format(i))
    return out


def nearest_goal(final: np.ndarray, candidates: np.ndarray) -> tuple[np.ndarray, float]:
    d = np.linalg.norm(candidates - final, axis=-1)
    k = int(np.argmin(d))
    return candidates[k], float(d[k])
