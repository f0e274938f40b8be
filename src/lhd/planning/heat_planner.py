"""The heat-diffusion multi-robot planner: field provider + annealed Langevin + validation."""
from __future__ import annotations

import time

import numpy as np

from lhd.config import PlannerConfig
from lhd.planning.fields import FieldProvider, OracleFieldProvider
from lhd.planning.interface import Plan, Problem, RobotResult
from lhd.planning.sampler import annealed_langevin
from lhd.planning.trajectory import time_stamps
from lhd.planning.validation import (check_starts, nearest_goal, obstacle_violations, pair_violations,
                                     segment_clearance)
from lhd.scenes.geometry import cell_size, world_to_grid


def reachable_at(reachable: np.ndarray, points: np.ndarray, band: float) -> np.ndarray:
    """(n,) whether a reachable cell lies within `band` (units) plus a cell of each point (n, 2)
    (a point in the inflation band is served by the escape field)."""
    shape = reachable.shape
    rc = world_to_grid(points, shape)
    k = int(np.ceil(band / min(cell_size(shape)))) + 1
    out = np.zeros(len(points), dtype=bool)
    for n, (r, c) in enumerate(np.round(rc).astype(int)):
        out[n] = bool(reachable[max(r - k, 0):r + k + 1, max(c - k, 0):c + k + 1].any())
    return out


class HeatDiffusionPlanner:
    """Plans for a team from score fields; `provider` decides where the fields come from."""

    def __init__(self, provider: FieldProvider | None = None, config: PlannerConfig | None = None):
        self.config = (config or PlannerConfig()).validate()
        self.provider = provider or OracleFieldProvider(self.config.heat, self.config.robot)
        self.name = f"lhd-{self.provider.name}"

    def plan(self, problem: Problem, seed: int = 0) -> Plan:
        cfg, robot = self.config.sampler, self.config.robot
        t0 = time.perf_counter()
        check_starts(problem, robot.radius, robot.safe_distance)
        fields = self.provider.fields(problem.scene, problem.tasks)
        t1 = time.perf_counter()
        rng = np.random.default_rng(seed)
        result = annealed_langevin(problem.starts, fields.score, fields.sigma, fields.target_of_robot, cfg, robot,
                                   problem.scene.clearance, lambda a, b: segment_clearance(problem.scene, a, b), rng)
        t2 = time.perf_counter()
        times, states = time_stamps(result.states, cfg.max_speed)
        obst = obstacle_violations(problem.scene, states, times, robot.radius)
        pair = pair_violations(states, times, robot.safe_distance)
        robots = []
        band = self.config.robot.inflation
        for i, task in enumerate(problem.tasks):
            reasons = obst[i] + pair[i]
            cands = fields.sources[fields.target_of_robot[i]]
            if fields.reachable is not None:
                reach = fields.reachable[fields.target_of_robot[i]]
                ok = reachable_at(reach, cands, band)
                if not ok.any():
                    reasons.append("no goal instance is reachable for a robot of this radius")
                elif not reachable_at(reach, problem.starts[i:i + 1], band)[0]:
                    reasons.append("start is not connected to any goal instance")
                cands = cands[ok] if ok.any() else cands
            goal, dist = nearest_goal(states[-1, i], cands)
            if dist > cfg.goal_eps:
                reasons.append(f"goal not reached: final distance {dist:.3f} > eps = {cfg.goal_eps}")
            wp = np.column_stack([times, states[:, i]])
            robots.append(RobotResult(i, task.label, tuple(map(float, problem.starts[i])),
                                      tuple(map(float, goal)), wp, not reasons, tuple(reasons)))
        t3 = time.perf_counter()
        timings = {"fields": t1 - t0, "sampling": t2 - t1, "validation": t3 - t2, "total": t3 - t0}
        info = {"steps": int(len(result.states) - 1), "settle_steps": int((result.level_of_step < 0).sum()),
                "shield_holds": result.held, "seed": seed,
                "levels": int(len(fields.sigma)), "config": self.config.to_dict()}
        return Plan(self.name, tuple(robots), timings, info)
