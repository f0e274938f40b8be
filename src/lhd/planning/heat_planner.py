"""The heat-diffusion multi-robot planner, the paper's pipeline:

    check the starts -> score fields (provider) -> coordination -> time stamps -> validate

The coordination is prioritised planning in space and time on each robot's field (lhd.coordination,
the default) or the paper's annealed Langevin sampling (lhd.planning.sampler), by
PlannerConfig.coordination.method.

`HeatDiffusionPlanner.plan` reads as that pipeline; the provider decides where the
fields come from (lhd.heat.oracle: exact heat; lhd.planning.learned: the score network),
and validation is the one judge every planner's output goes through (validate_plan).
"""
from __future__ import annotations

import time
from collections import OrderedDict

import numpy as np

from lhd.config import METRES_PER_UNIT, PlannerConfig, SamplerConfig
from lhd.coordination import coordination_grid, grid_shape, prioritised_plan, robot_goals
from lhd.fields import FieldProvider, ScoreFields
from lhd.geometry.clearance import Clearance, GridClearance
from lhd.geometry.grid import cell_size
from lhd.heat.oracle import OracleFieldProvider
from lhd.planning.interface import Plan, Problem
from lhd.planning.sampler import LangevinSampler, SampleResult, annealed_langevin
from lhd.planning.trajectory import Trajectory
from lhd.planning.validation import check_problem, check_start_clearance, packing_radius, task_groups, validate_plan
from lhd.scenes.scene import Scene


def max_speed_units(cfg: SamplerConfig, scene: Scene) -> float:
    """The speed limit in units/s on this scene: `max_speed` is given in units of the paper's 18 m
    map (0.5 units/s = 4.5 m/s), so every scene gets the same speed in m/s."""
    return cfg.max_speed * METRES_PER_UNIT / scene.metres_per_unit


def shared_reach(groups: np.ndarray, d_safe: float, eps: float) -> np.ndarray:
    """(N,) how near its field's minimum a robot of a shared goal may count as arrived beside another
    (units): its packing radius less eps / 2 (the distance estimate reads low); 0 for a goal of its own."""
    k = np.bincount(groups)[groups]
    return np.array([packing_radius(n, d_safe, eps) - 0.5 * eps if n > 1 else 0.0 for n in k])


class HeatDiffusionPlanner:
    """Plans for a team from score fields; `provider` decides where the fields come from."""

    def __init__(self, provider: FieldProvider | None = None, config: PlannerConfig | None = None):
        self.config = (config or PlannerConfig()).validate()
        self.provider = provider or OracleFieldProvider(self.config.heat, self.config.robot)
        self.name = f"lhd-{self.provider.name}"
        self._grids: OrderedDict = OrderedDict()     # coordination grids of exact scenes (per map, as the solver)

    def warm_up(self, scene: Scene) -> None:
        """Per-map set-up ahead of timing: the provider's, and the coordination grid of an exact scene."""
        if self.provider.capabilities.warm_up:
            self.provider.warm_up(scene)
        cfg = self.config.coordination
        if cfg.method == "prioritised" and self.provider.capabilities.exact_obstacles:
            self.grid(scene, grid_shape(scene.shape, cfg.cell), scene.exact_clearance, self.keep(0.0))

    def keep(self, margin: float) -> float:
        """The clearance (units) a coordination grid cell keeps from the obstacles: slack * r, plus a margin."""
        return self.config.robot.radius * self.config.coordination.slack + margin

    def grid(self, scene: Scene, shape: tuple[int, int], clearance: Clearance, keep: float):
        """The coordination grid; kept per map for exact scenes (their segment clearances cost the most)."""
        if clearance is not scene.exact_clearance:
            return coordination_grid(shape, clearance, keep)
        key = (scene.fingerprint, tuple(shape), round(keep, 12))
        if key not in self._grids:
            self._grids[key] = coordination_grid(shape, clearance, keep)
            while len(self._grids) > 8:
                self._grids.popitem(last=False)
        self._grids.move_to_end(key)
        return self._grids[key]

    def plan(self, problem: Problem, seed: int = 0) -> Plan:
        robot, sampler_cfg = self.config.robot, self.config.sampler
        t0 = time.perf_counter()
        check_problem(problem, robot)
        # the prioritised coordination reads the smallest level only (Varadhan); the fallback asks for all
        levels = 1 if self.config.coordination.method == "prioritised" else None
        fields = self.provider.fields(problem.scene, problem.tasks, levels)
        t1 = time.perf_counter()
        groups = task_groups(problem)
        clearance = self.shield_clearance(problem, fields)
        rng = np.random.default_rng(seed)
        coordinate = self.prioritised if self.config.coordination.method == "prioritised" else self.langevin
        states, arrived, run_info = coordinate(problem, fields, groups, clearance, rng)
        t2 = time.perf_counter()
        trajectory = Trajectory.from_states(states, max_speed_units(sampler_cfg, problem.scene), arrived)
        validation = validate_plan(problem, trajectory, robot, sampler_cfg.goal_eps)
        t3 = time.perf_counter()
        # total: the planning time, the validator's check apart (as every planner's, lhd.baselines.base)
        timings = {"fields": t1 - t0, "sampling": t2 - t1, "validation": t3 - t2, "total": t2 - t0}
        if self.provider.capabilities.timings:
            timings.update({f"fields_{k}": v for k, v in self.provider.last_timings.items()})
        info = {**run_info, "seed": seed, "field": self.provider.name, "coordination": self.config.coordination.method,
                "validated": list(validation.checked), "levels": int(len(fields.sigma)), "config": self.config.to_dict()}
        return Plan(self.name, validation.robots, timings, info, problem.scene.workspace)

    def shield_clearance(self, problem: Problem, fields: ScoreFields) -> Clearance:
        """The obstacles the sampler's shield sees: the scene's exact boxes where the fields came from
        them; else the provider's own estimate from the image, keeping half a cell more (a predicted
        mask places an edge only to within a cell), and the starts are checked against it."""
        if self.provider.capabilities.exact_obstacles:
            return problem.scene.exact_clearance
        shield = GridClearance(fields.obstacles, margin=0.5 * max(cell_size(fields.obstacles.shape)))
        if not problem.scene.has_geometry:          # with geometry, check_starts has used the true obstacles
            check_start_clearance(problem.starts, shield.point, self.config.robot.radius,
                                  "lies on an obstacle seen in the image")
        return shield

    def langevin(self, problem: Problem, fields: ScoreFields, groups: np.ndarray, clearance: Clearance,
                 rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, dict]:
        """The paper's coordination: annealed Langevin dynamics with the inter-robot barrier
        (lhd.planning.sampler). (states (T, N, 2), arrived (N,), info)."""
        robot, cfg = self.config.robot, self.config.sampler
        sampler = LangevinSampler(fields.score, fields.sigma, fields.target_of_robot, cfg, robot, clearance,
                                  fields.goal_regions, groups, shared_reach(groups, robot.safe_distance, cfg.goal_eps))
        result, passes = self.sample(sampler, problem, rng)
        return result.states, result.arrived, {
            "steps": int(len(result.states) - 1), "settle_steps": int((result.level_of_step < 0).sum()),
            "sampling_passes": passes, "shield_holds": result.held}

    def prioritised(self, problem: Problem, fields: ScoreFields, groups: np.ndarray, clearance: Clearance,
                    rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, dict]:
        """The default coordination (prioritised_plan), with the paper's sampler as its fallback: when a
        robot is left without a plan, the sampler also runs and the team with more robots at their goals
        (each method's own claim) is kept. (states (T, N, 2), arrived (N,), info)."""
        states, arrived, info = self.coordinate(problem, fields, groups, clearance, rng)
        if not self.config.coordination.fallback or arrived.all():
            return states, arrived, info
        if len(fields.sigma) == 1:          # the sampler anneals through every level
            fields = self.provider.fields(problem.scene, problem.tasks)
        other = self.langevin(problem, fields, groups, clearance, rng)
        info["fallback"] = {"langevin_arrived": int(other[1].sum()), "prioritised_planned": int(arrived.sum())}
        if other[1].sum() > arrived.sum():
            return other[0], other[1], {**info, **other[2], "coordination_used": "langevin"}
        return states, arrived, info

    def coordinate(self, problem: Problem, fields: ScoreFields, groups: np.ndarray, clearance: Clearance,
                   rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, dict]:
        """Prioritised planning in space and time on each robot's field (lhd.coordination).
        (states (T, N, 2), planned (N,), info)."""
        robot, cfg = self.config.robot, self.config.coordination
        exact = self.provider.capabilities.exact_obstacles
        margins = (0.0,) if exact else (cfg.estimated_margin, 0.0)
        for margin in margins:          # a margin that walls a robot's start or goal in is dropped
            keep = self.keep(margin)
            grid = self.grid(problem.scene, grid_shape(fields.shape, cfg.cell), clearance, keep)
            if not grid.free.any():     # an image read as wall everywhere: nothing to plan on at this margin
                continue
            goals = robot_goals(grid, fields, problem.starts, groups, clearance, robot, cfg,
                                self.config.sampler.goal_eps, exact)
            if np.isfinite(goals.cost_to_go[np.arange(problem.num_robots), grid.cell_of(problem.starts)]).all():
                break
        if not grid.free.any():         # no free cell at any margin: every robot stays at its start, unplanned
            return problem.starts[None].copy(), np.zeros(problem.num_robots, bool), {
                "steps": 0, "orderings": 0, "expansions": 0, "grid": list(grid.shape), "free_cells": 0}
        # a shortcut pulls a path tight round a corner: where the corner is an estimate, it keeps a margin more
        result = prioritised_plan(grid, goals, problem.starts, groups, clearance, robot, cfg, keep + margin, rng)
        return result.states, result.planned, {
            "steps": int(len(result.states) - 1), "orderings": result.orderings, "expansions": result.expansions,
            "grid": list(grid.shape)}

    def sample(self, sampler: LangevinSampler, problem: Problem,
               rng: np.random.Generator) -> tuple[SampleResult, int]:
        """(the kept pass, passes run). A pass that leaves a robot short of its field's goal is run again
        with new noise (the team's dynamics are chaotic: a door jam or a stop at a spurious sink rarely
        repeats), up to `restarts` times for teams of at most restart_max_robots; the pass with the most
        robots arrived is kept, the first on a tie."""
        cfg = self.config.sampler
        restarts = cfg.restarts if problem.num_robots <= cfg.restart_max_robots else 0
        result, passes = None, 0
        while passes <= restarts and (result is None or not result.arrived.all()):
            again = annealed_langevin(sampler, problem.starts, rng)
            if result is None or again.arrived.sum() > result.arrived.sum():
                result = again
            passes += 1
        return result, passes
