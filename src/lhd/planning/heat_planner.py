"""The heat-diffusion multi-robot planner: field provider + annealed Langevin + validation."""
from __future__ import annotations

import time

import numpy as np

from lhd.config import PlannerConfig
from lhd.planning.fields import FieldProvider, OracleFieldProvider, nearest_free_cell
from lhd.planning.interface import Plan, Problem, RobotResult
from lhd.planning.sampler import annealed_langevin
from lhd.planning.trajectory import time_stamps
from lhd.planning.validation import (check_starts, nearest_goal, obstacle_violations, pair_violations,
                                     segment_clearance)
from lhd.scenes.geometry import world_to_grid


def reachable_at(reachable: np.ndarray, nearest: tuple[np.ndarray, np.ndarray], points: np.ndarray) -> np.ndarray:
    """(n,) whether each point (n, 2) is served by the reachable heat domain: the nearest free
    cell of its cell (`nearest_free_cell`, as for the source splat) is reachable."""
    shape = reachable.shape
    rc = np.clip(np.round(world_to_grid(points, shape)).astype(int), 0, np.array(shape) - 1)
    ii, jj = nearest
    return reachable[ii[rc[:, 0], rc[:, 1]], jj[rc[:, 0], rc[:, 1]]]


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
        nearest = None if fields.reachable is None else nearest_free_cell(fields.insulated)
        for i, task in enumerate(problem.tasks):
            reasons = obst[i] + pair[i]
            cands = fields.sources[fields.target_of_robot[i]]
            if fields.reachable is not None:
                reach = fields.reachable[fields.target_of_robot[i]]
                ok = reachable_at(reach, nearest, cands)
                if not ok.any():
                    reasons.append("no goal instance is reachable for a robot of this radius")
                elif not reachable_at(reach, nearest, problem.starts[i:i + 1])[0]:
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
