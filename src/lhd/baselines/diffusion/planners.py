"""DM, MPD, MMD and SMD behind lhd's planner interface (lhd.baselines.base.BaselinePlanner).

Each solve() returns waypoints (K, N, 2) on one clock; BaselinePlanner time-stamps them at lhd's
speed limit and validate_plan judges them. Models: `checkpoints`/single (MPD, MMD) and
`checkpoints`/joint-N (DM, SMD; N = 3, 6, 9 shipped), default the package's shipped ones
(lhd/checkpoints/baselines; training commands in docs/baselines.md). A team size without a joint
model fails with that reason (recorded, the run goes on).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from lhd.baselines.base import BaselineFailure, BaselinePlanner
from lhd.baselines.diffusion import costs
from lhd.baselines.diffusion.projection import project
from lhd.baselines.diffusion.sampling import Guidance, guide_steps, sample
from lhd.baselines.diffusion.schedule import DDPMSchedule
from lhd.baselines.diffusion.search import cbs
from lhd.config import DiffusionPlannerConfig

SHIPPED = Path(__file__).resolve().parents[2] / "checkpoints" / "baselines"


def model_dir(checkpoints: Path, robots: int) -> Path:
    """Where the model for `robots` robots lives: single (1) or joint-N."""
    return checkpoints / ("single" if robots == 1 else f"joint-{robots}")


class DiffusionBaseline(BaselinePlanner):
    """What the four share: models loaded once, the map's clearance lattice, ends, clearances."""
    method = "diffusion"
    searches_map = False       # samples paths from a model: to a sealed goal it runs through the walls (the paper)

    def __init__(self, checkpoints: str | Path | None = None, settings: DiffusionPlannerConfig | None = None, **kw):
        super().__init__(**kw)
        self.settings = (settings or DiffusionPlannerConfig()).validate()
        self.checkpoints = Path(checkpoints) if checkpoints else SHIPPED
        self.solver = f"{self.method} (trajectory diffusion)"
        self._models: dict[int, tuple] = {}
        self._lattices: dict[str, tuple] = {}

    def model(self, robots: int):
        """(TrajectoryUNet, DDPMSchedule) for `robots` robots (1: the single-robot model)."""
        if robots not in self._models:
            from lhd.baselines.diffusion.train import load_trajectory_model
            d = model_dir(self.checkpoints, robots)
            if not (d / "config.json").is_file():
                raise BaselineFailure(f"no {robots}-robot trajectory model (looked in {d})")
            model, cfg, _ = load_trajectory_model(d)
            self._models[robots] = (model, DDPMSchedule(cfg.model))
        return self._models[robots]

    def lattice(self, scene):
        if scene.fingerprint not in self._lattices:
            if len(self._lattices) > 16:
                self._lattices.clear()
            self._lattices[scene.fingerprint] = costs.clearance_lattice(scene)
        return self._lattices[scene.fingerprint]

    @property
    def keep(self) -> tuple[float, float]:
        """(clearance from obstacles, distance between robots) the costs keep: r + m, d_safe + m."""
        robot, m = self.config.robot, self.settings.clearance_margin
        return robot.radius + m, robot.safe_distance + m

    def image(self, problem, model) -> np.ndarray:
        res = model.cfg.resolution
        if problem.scene.shape != (res, res):
            raise BaselineFailure(f"the trajectory models know {res} x {res} map images; this scene is "
                                  f"{problem.scene.shape[0]} x {problem.scene.shape[1]}")
        return problem.scene.image

    @staticmethod
    def ends(problem, goals) -> torch.Tensor:
        """(N, 4) start x, y, goal x, y per robot."""
        return torch.from_numpy(np.concatenate([problem.starts, goals], axis=1).astype(np.float32))

    @staticmethod
    def generator(rng: np.random.Generator) -> torch.Generator:
        return torch.Generator().manual_seed(int(rng.integers(1 << 62)))

    def best(self, x: torch.Tensor, lattice) -> np.ndarray:
        """The chosen sample (K, N, 2) of x (B, K, N, 2): fewest collisions by the map, then shortest."""
        return x[costs.best_sample(x, lattice, self.config.robot.radius, self.config.robot.safe_distance)].numpy()

    def warm_models(self, problem) -> None:
        """Untimed set-up before the first case: load the model(s) a team of this size uses."""
        try:
            self.model(self.model_robots(problem.num_robots))
        except BaselineFailure:
            pass

    def model_robots(self, n: int) -> int:
        return n


def single_cost(x: torch.Tensor, lattice, keep_obstacle: float, s: DiffusionPlannerConfig) -> torch.Tensor:
    """MPD's guidance cost of single-robot samples (B, K, 1, 2): obstacles + smoothness, (B,)."""
    return s.obstacle_weight * costs.obstacle_cost(x, lattice, keep_obstacle) + s.smooth_weight * costs.smoothness_cost(x)


def as_team(x: torch.Tensor, n: int, b: int) -> torch.Tensor:
    """Single-robot samples (N * b, K, 1, 2), robot-major, -> b team samples (b, K, N, 2)."""
    return x[:, :, 0].reshape(n, b, *x.shape[1:2], 2).permute(1, 2, 0, 3)


class MPDPlanner(DiffusionBaseline):
    """MPD: each robot from the single-robot model, guided in the last guide_fraction of the steps by
    obstacle + smoothness costs and, across the team's b-th samples, an inter-robot distance cost; of
    each robot's samples the best given the robots chosen before it (costs.best_per_robot)."""
    method = "mpd"

    def model_robots(self, n: int) -> int:
        return 1

    def solve(self, problem, goals, deadline, rng):
        s, n = self.settings, problem.num_robots
        model, schedule = self.model(1)
        lattice, (keep_o, keep_r), b = self.lattice(problem.scene), self.keep, s.samples
        ends = self.ends(problem, goals)[:, None].repeat_interleave(b, 0)          # (N b, 1, 4)

        def cost(x):
            return single_cost(x, lattice, keep_o, s).sum() + s.robot_weight * costs.robot_cost(
                as_team(x, n, b), keep_r).sum()
        guidance = Guidance(cost, guide_steps(schedule.steps, s.guide_fraction), s.guide_steps, s.guide_lr,
                            s.max_guide_step)
        x = sample(model, schedule, self.image(problem, model), ends, self.generator(rng), guidance)
        robot = self.config.robot
        return costs.best_per_robot(as_team(x, n, b), lattice, robot.radius, robot.safe_distance).numpy()


class DMPlanner(DiffusionBaseline):
    """DM: the team's joint model, no guidance; of `samples` samples the one with the fewest collisions."""
    method = "dm"

    def solve(self, problem, goals, deadline, rng):
        n, b = problem.num_robots, self.settings.samples
        model, schedule = self.model(n)
        ends = self.ends(problem, goals)[None].expand(b, n, 4)
        x = sample(model, schedule, self.image(problem, model), ends, self.generator(rng))
        return self.best(x, self.lattice(problem.scene))


class SMDPlanner(DiffusionBaseline):
    """SMD: the joint model, each sample projected onto the feasible set (projection.py) at the last
    project_steps reverse steps and at the end."""
    method = "smd"

    def solve(self, problem, goals, deadline, rng):
        s, n, b = self.settings, problem.num_robots, self.settings.samples
        model, schedule = self.model(n)
        lattice, (keep_o, keep_r) = self.lattice(problem.scene), self.keep

        def proj(x):
            return project(x, lattice, keep_o, keep_r, s.speed_limit, s.al_iterations, s.al_inner, s.al_rho,
                           s.al_growth, s.al_tol)
        ends = self.ends(problem, goals)[None].expand(b, n, 4)
        x = sample(model, schedule, self.image(problem, model), ends, self.generator(rng), project=proj,
                   project_below=s.project_steps)
        return self.best(x, lattice)


class MMDPlanner(DiffusionBaseline):
    """MMD: CBS (or ECBS) over robots, MPD with soft constraints as the low-level planner."""
    method = "mmd"

    def model_robots(self, n: int) -> int:
        return 1

    def low_level(self, problem, goals, requests, rng, paths: np.ndarray | None = None) -> list[np.ndarray]:
        """A path (K, 2) per (robot, constraints) request, all sampled in one batch of mmd_samples each:
        from scratch, or with the current paths (K, N, 2) given and mmd_renoise > 0, from each robot's
        current path re-noised mmd_renoise steps."""
        s = self.settings
        model, schedule = self.model(1)
        lattice, (keep_o, _), b = self.lattice(problem.scene), self.keep, s.mmd_samples
        robots = [r for r, _ in requests]
        ends = self.ends(problem, goals)[robots][:, None].repeat_interleave(b, 0)
        rho = s.rho_factor * self.config.robot.radius

        soft = [[(c.point, c.first, c.last) for c in constraints] for _, constraints in requests]

        def cost(x):
            total = single_cost(x, lattice, keep_o, s).sum()
            for q, cs in enumerate(soft):
                total = total + s.constraint_weight * costs.constraint_cost(x[q * b:(q + 1) * b], cs, rho).sum()
            return total
        guidance = Guidance(cost, guide_steps(schedule.steps, s.mmd_guide_fraction), s.guide_steps, s.guide_lr,
                            s.max_guide_step)
        init = None
        if paths is not None and s.mmd_renoise > 0:
            init = torch.from_numpy(paths[:, robots].transpose(1, 0, 2)[:, :, None]).float().repeat_interleave(b, 0)
        x = sample(model, schedule, self.image(problem, model), ends, self.generator(rng), guidance,
                   init=init, renoise=s.mmd_renoise)
        out = []
        for q, cs in enumerate(soft):
            xs = x[q * b:(q + 1) * b]
            hits = (costs.constraint_cost(xs, cs, rho) > 0).double() if cs else 0.0
            score = (costs.violations(xs, lattice, self.config.robot.radius, 1.0).double() + hits) * 1e6 \
                + costs.path_length(xs).double()
            out.append(xs[int(torch.argmin(score)), :, 0].numpy())
        return out

    def solve(self, problem, goals, deadline, rng):
        s, n = self.settings, problem.num_robots
        root = np.stack(self.low_level(problem, goals, [(i, ()) for i in range(n)], rng), axis=1)
        node, expanded = cbs(root, lambda reqs, paths: self.low_level(problem, goals, reqs, rng, paths), self.keep[1],
                             s.window, deadline, s.focal_weight if s.high_level == "ecbs" else None)
        if node is None:
            raise BaselineFailure(f"no conflict-free set of paths within the budget ({expanded} nodes expanded)")
        return node.paths
