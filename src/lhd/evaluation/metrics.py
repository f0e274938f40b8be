"""Plan metrics, one function each. Lengths are reported in metres (`metres_per_unit`: the
scene's, 9 on the paper's 18 m maps).

Inputs are synchronised waypoints: times (T,) seconds and positions (T, N, 2) units.
Per-robot values are averaged over robots.
"""
from __future__ import annotations

import numpy as np

from lhd.config import METRES_PER_UNIT
from lhd.planning.interface import Plan
from lhd.planning.validation import closest_approach
from lhd.scenes.scene import Scene


def team_success(plans: list[Plan]) -> float:
    """Fraction of plans in which every robot succeeded."""
    return float(np.mean([p.success for p in plans])) if plans else float("nan")


def path_lengths(pos: np.ndarray, metres_per_unit: float = METRES_PER_UNIT) -> np.ndarray:
    """(N,) sum_t |q(t+1) - q(t)| of each robot, in metres."""
    return np.linalg.norm(np.diff(pos, axis=0), axis=-1).sum(axis=0) * metres_per_unit


def path_length(pos: np.ndarray, metres_per_unit: float = METRES_PER_UNIT) -> float:
    """Mean over robots of the path length, in metres."""
    return float(path_lengths(pos, metres_per_unit).mean())


def velocities(times: np.ndarray, pos: np.ndarray, metres_per_unit: float = METRES_PER_UNIT) -> np.ndarray:
    """(T-1, N, 2) velocities in m/s of each segment."""
    dt = np.diff(times)[:, None, None]
    return np.diff(pos, axis=0) * metres_per_unit / np.where(dt > 0, dt, np.inf)


def smoothness(times: np.ndarray, pos: np.ndarray, metres_per_unit: float = METRES_PER_UNIT) -> float:
    """Mean over robots and t of |v(t+1) - v(t)| in m/s (MMD's definition); 0 for a straight
    line at constant speed."""
    v = velocities(times, pos, metres_per_unit)
    if len(v) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(v, axis=0), axis=-1).mean())


def energy(times: np.ndarray, pos: np.ndarray, metres_per_unit: float = METRES_PER_UNIT) -> float:
    """Mean over robots of the kinetic-energy integral sum_t |v(t)|^2 dt for unit mass, in m^2/s
    (J per kg, times 2): lower means slower, shorter motion."""
    v = velocities(times, pos, metres_per_unit)
    dt = np.diff(times)[:, None]
    return float(((v ** 2).sum(-1) * dt).sum(axis=0).mean())


def min_obstacle_distance(scene: Scene, pos: np.ndarray) -> float:
    """Smallest distance between a robot centre and an obstacle or the border along the whole
    trajectory (segments checked exactly), in metres. Subtract r to get the body gap."""
    if len(pos) < 2:
        return float(scene.clearance(pos[0]).min() * scene.metres_per_unit)
    return float(scene.exact_clearance.segment(pos[:-1], pos[1:]).min() * scene.metres_per_unit)


def min_robot_distance(pos: np.ndarray, metres_per_unit: float = METRES_PER_UNIT) -> float:
    """Smallest centre distance between two robots at any time (continuous), in metres; inf for one robot."""
    if pos.shape[1] < 2:
        return float("inf")
    p0, p1 = (pos[:-1], pos[1:]) if len(pos) > 1 else (pos, pos)
    i, j = np.triu_indices(pos.shape[1], 1)
    return float(closest_approach(p0[:, i] - p0[:, j], p1[:, i] - p1[:, j]).min() * metres_per_unit)


def plan_metrics(scene: Scene, plan: Plan) -> dict[str, float]:
    """One plan's team-level numbers (per-robot values averaged over the team, minima over the team):

    success                  1.0 if every robot succeeded, else 0.0 (team)
    planning_time_s          seconds, the planner's total (team)
    path_length_m            metres, mean over robots of each robot's path length
    smoothness               m/s, mean over robots and steps of |v(t+1) - v(t)|
    energy                   m^2/s, mean over robots of sum |v|^2 dt (unit mass)
    min_obstacle_distance_m  metres, smallest robot-centre-to-obstacle distance of the team, any time
    min_robot_distance_m     metres, smallest centre distance of any two robots, any time (inf for one)

    Per-robot lengths: path_lengths(plan.positions(), scene.metres_per_unit).
    """
    t, p, m = plan.times(), plan.positions(), scene.metres_per_unit
    return {"success": float(plan.success), "planning_time_s": plan.timings.get("total", float("nan")),
            "path_length_m": path_length(p, m), "smoothness": smoothness(t, p, m), "energy": energy(t, p, m),
            "min_obstacle_distance_m": min_obstacle_distance(scene, p), "min_robot_distance_m": min_robot_distance(p, m)}
