"""The heat-diffusion multi-robot planner: field provider + annealed Langevin + validation."""
from __future__ import annotations

import time

import numpy as np

from lhd.config import PlannerConfig
from lhd.planning.fields import FieldProvider, OracleFieldProvider, nearest_free_cell
from lhd.planning.interface import Plan, Problem, RobotResult
from lhd.planning.clearance import GridClearance
from lhd.planning.sampler import annealed_langevin
from lhd.planning.trajectory import time_stamps
from lhd.planning.validation import (check_start_clearance, check_starts, nearest_goal, obstacle_violations,
                                     pair_violations, segment_clearance)
from lhd.scenes.geometry import cell_size, world_to_grid


def reachable_at(reachable: np.ndarray, nearest: tuple[np.ndarray, np.ndarray], points: np.ndarray) -> np.ndarray:
    """(n,) whether each point (n, 2) is served by the reachable heat domain: the nearest free
    cell of its cell (`nearest_free_cell`, as for the source splat) is reachable."""
    shape = reachable.shape
    rc = np.clip(np.round(world_to_grid(points, shape)).astype(int), 0, np.array(shape) - 1)
    ii, jj = nearest
    return reachable[ii[rc[:, 0], rc[:, 1]], jj[rc[:, 0], rc[:, 1]]]


def goal_connection(fields, nearest, robot: int, start: np.ndarray) -> tuple[np.ndarray, bool]:
    """For one robot, from fields with reachable marks (the oracle's): which of its goal
    candidates (k,) the reachable heat domain serves, and whether its start (2,) is served too."""
    reach = fields.reachable[fields.target_of_robot[robot]]
    ok = reachable_at(reach, nearest, fields.sources[fields.target_of_robot[robot]])
    return ok, bool(ok.any() and reachable_at(reach, nearest, np.asarray(start)[None])[0])


def connected_robots(problem: Problem, fields) -> np.ndarray:
    """(n,) whether each robot's start is connected to a reachable instance of its goal, for a
    robot of the fields' radius (fields with reachable marks: the oracle's)."""
    nearest = nearest_free_cell(fields.insulated)
    return np.array([goal_connection(fields, nearest, i, problem.starts[i])[1] for i in range(problem.num_robots)])


class HeatDiffusionPlanner:
    """Plans for a team from score fields; `provider` decides where the fields come from."""

    def __init__(self, provider: FieldProvider | None = None, config: PlannerConfig | None = None):
        self.config = (config or PlannerConfig()).validate()
        self.provider = provider or OracleFieldProvider(self.config.heat, self.config.robot)
        self.name = f"lhd-{self.provider.name}"

    def plan(self, problem: Problem, seed: int = 0) -> Plan:
        cfg, robot = self.config.sampler, self.config.robot
        scene = problem.scene
        t0 = time.perf_counter()
        check_starts(problem, robot.radius, robot.safe_distance)
        fields = self.provider.fields(scene, problem.tasks)
        t1 = time.perf_counter()
        if fields.obstacles is not None:
            # learned: the shield sees what the network sees in the image, not the true geometry, and keeps
            # half a cell more: the predicted mask places an edge only to within a cell
            shield = GridClearance(fields.obstacles, margin=0.5 * max(cell_size(fields.obstacles.shape)))
            point_clearance, seg_clearance = shield.point, shield.segment
            if not scene.has_geometry:          # with geometry, check_starts has used the true obstacles
                check_start_clearance(problem.starts, shield.point, robot.radius, "lies on an obstacle seen in the image")
        else:
            point_clearance, seg_clearance = scene.clearance, (lambda a, b: segment_clearance(scene, a, b))
        rng = np.random.default_rng(seed)
        result, passes = None, 0
        restarts = cfg.restarts if problem.num_robots <= cfg.restart_max_robots else 0
        while passes <= restarts and (result is None or not result.arrived.all()):
            # a pass that leaves a robot short of its field's goal is run again with new noise (the
            # team's dynamics are chaotic: a door jam or a stop at a spurious sink rarely repeats);
            # the pass with the most robots arrived is kept, the first on a tie
            again = annealed_langevin(problem.starts, fields.score, fields.sigma, fields.target_of_robot, cfg, robot,
                                      point_clearance, seg_clearance, rng, fields.goal_regions)
            if result is None or again.arrived.sum() > result.arrived.sum():
                result = again
            passes += 1
        t2 = time.perf_counter()
        times, states = time_stamps(result.states, cfg.max_speed)
        n = problem.num_robots
        obst = obstacle_violations(scene, states, times, robot.radius) if scene.has_geometry else [[] for _ in range(n)]
        pair = pair_violations(states, times, robot.safe_distance)
        robots = []
        nearest = None if fields.reachable is None else nearest_free_cell(fields.insulated)
        for i, task in enumerate(problem.tasks):
            reasons = obst[i] + pair[i]
            cands = fields.sources[fields.target_of_robot[i]]
            if fields.reachable is not None:
                ok, connected = goal_connection(fields, nearest, i, problem.starts[i])
                if not ok.any():
                    reasons.append("no goal instance is reachable for a robot of this radius")
                elif not connected:
                    reasons.append("start is not connected to any goal instance")
                cands = cands[ok] if ok.any() else cands
            if len(cands):
                goal, dist = nearest_goal(states[-1, i], cands)
                if dist > cfg.goal_eps:
                    reasons.append(f"goal not reached: final distance {dist:.3f} > eps = {cfg.goal_eps}")
            else:                               # image only: no goal position to check against
                goal = None
                if not result.arrived[i]:
                    reasons.append("did not settle at the field's goal")
            wp = np.column_stack([times, states[:, i]])
            robots.append(RobotResult(i, task.label, tuple(map(float, problem.starts[i])),
                                      None if goal is None else tuple(map(float, goal)), wp, not reasons,
                                      tuple(reasons)))
        t3 = time.perf_counter()
        timings = {"fields": t1 - t0, "sampling": t2 - t1, "validation": t3 - t2, "total": t3 - t0}
        checked = ["robot pairs"] + (["obstacles"] if scene.has_geometry else []) + \
            (["goals"] if all(len(s) for s in fields.sources) else [])
        info = {"steps": int(len(result.states) - 1), "settle_steps": int((result.level_of_step < 0).sum()),
                "sampling_passes": passes,
                "shield_holds": result.held, "seed": seed, "field": self.provider.name, "validated": checked,
                "levels": int(len(fields.sigma)), "config": self.config.to_dict()}
        if hasattr(self.provider, "last_timings"):
            timings.update({f"fields_{k}": v for k, v in self.provider.last_timings.items()})
        return Plan(self.name, tuple(robots), timings, info)

