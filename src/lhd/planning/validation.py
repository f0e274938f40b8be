"""Checks of a finished plan against the real (not inflated) obstacles, robot pairs and goals.

Everything is checked continuously along segments: a robot's segment against
every obstacle box (exact segment-box distance) and the workspace border, and
each pair of robots over each synchronised segment (exact minimum of the
linear relative motion).
"""
from __future__ import annotations

import numpy as np

from lhd.planning.interface import Problem, ProblemError
from lhd.planning.sampler import pair_candidates, pair_min_distance
from lhd.scenes.geometry import border_distance, segment_distance_to_boxes
from lhd.scenes.scene import Scene


def segment_clearance(scene: Scene, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Minimum distance (units) to obstacles and the border along segments p0 -> p1 (..., 2)."""
    obst = segment_distance_to_boxes(p0, p1, scene.bounds)
    border = np.minimum(border_distance(p0), border_distance(p1))    # the workspace is convex
    return np.minimum(obst, border)


def check_start_clearance(starts: np.ndarray, clearance, radius: float, where: str) -> None:
    """Raise ProblemError naming the first start (N, 2) whose clearance(starts) (N,) is below the radius."""
    c = np.asarray(clearance(starts))
    bad = np.flatnonzero(c < radius)
    if len(bad):
        i = int(bad[0])
        p = starts[i]
        raise ProblemError(f"start of robot {i} ({p[0]:.3f}, {p[1]:.3f}) {where} "
                           f"(clearance {c[i]:.3f} < robot radius {radius})")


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
    if problem.scene.has_geometry:
        check_start_clearance(s, problem.scene.clearance, radius, "is inside an obstacle or the border")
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
        # a lower bound from the endpoints' clearances (1-Lipschitz along the segment); the exact
        # segment distance only where the bound does not already clear the robot
        d = scene.clearance(pos)
        length = np.linalg.norm(pos[1:] - pos[:-1], axis=-1)
        clr = 0.5 * (d[:-1] + d[1:] - length)                           # (T-1, N)
        near = clr < radius + 1e-6
        if near.any():
            clr[near] = segment_clearance(scene, pos[:-1][near], pos[1:][near])
    for i in range(n):
        bad = np.flatnonzero(clr[:, i] < radius - 1e-9)
        if len(bad):
            out[i].append(f"collides with an obstacle at t={times[bad[0]]:.2f}s "
                          f"(clearance {clr[bad[0], i]:.3f} < r = {radius})")
    return out


def pair_violations(pos: np.ndarray, times: np.ndarray, d_safe: float) -> list[list[str]]:
    """Per robot reasons for pos (T, N, 2): pairs closer than d_safe on some segment (exact)."""
    n = pos.shape[1]
    out: list[list[str]] = [[] for _ in range(n)]
    if n < 2:
        return out
    p0, p1 = (pos[:1], pos[:1]) if len(pos) < 2 else (pos[:-1], pos[1:])
    d0 = np.linalg.norm(p0[:, :, None] - p0[:, None, :], axis=-1)              # (T-1, N, N)
    t, i, j = pair_candidates(d0, p0, p1, d_safe)
    dmin = pair_min_distance(p0, p1, (t, i, j))
    bad = dmin < d_safe - 1e-9
    first: dict[tuple[int, int], tuple[int, float]] = {}
    for tt, ii, jj, dd in zip(t[bad], i[bad], j[bad], dmin[bad]):         # time-major: the first is kept
        first.setdefault((int(ii), int(jj)), (int(tt), float(dd)))
    for (ii, jj), (tt, dd) in sorted(first.items()):
        msg = f"closer than d_safe = {d_safe} to robot {{}} at t={times[tt]:.2f}s ({dd:.3f})"
        out[ii].append(msg.format(jj))
        out[jj].append(msg.format(ii))
    return out


def nearest_goal(final: np.ndarray, candidates: np.ndarray) -> tuple[np.ndarray, float]:
    d = np.linalg.norm(candidates - final, axis=-1)
    k = int(np.argmin(d))
    return candidates[k], float(d[k])
