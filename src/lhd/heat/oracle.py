"""The oracle field provider: exact heat score fields from the obstacle mask and the goal positions.

The heat equation is solved on the inflated obstacle mask with heat sources at all
instances of each instruction's object (or at the given goal). Fields are cached per
(scene geometry, source set); all uncached source sets of one call are solved together.
It is the planner's reference field and the training target of the score network.
"""
from __future__ import annotations

from collections import OrderedDict
from typing import Sequence

import numpy as np
from scipy import ndimage

from lhd.config import HeatConfig, RobotConfig
from lhd.fields import ProviderCapabilities, ScoreFields, source_key
from lhd.geometry.grid import cell_size, grid_size_error, nearest_free_cell, world_to_grid
from lhd.heat.schedule import HeatSchedule
from lhd.heat.score import score_field
from lhd.heat.solver import SplitHeatSolver, reachable_from
from lhd.scenes.geometry import inflate_mask
from lhd.scenes.scene import Scene
from lhd.scenes.tasks import ProblemError, Task, task_sources


def splat_sources(points: np.ndarray, insulated: np.ndarray) -> np.ndarray:
    """(H, W) unit heat spread bilinearly onto the free cells around each point (equal share
    per point); a point whose four cells are all insulated goes to its nearest free cell."""
    shape = insulated.shape
    u = np.zeros(shape)
    free = ~insulated
    for p in np.asarray(points, dtype=float):
        rc = world_to_grid(p, shape)
        r0, c0 = int(np.floor(rc[0])), int(np.floor(rc[1]))
        fr, fc = rc[0] - r0, rc[1] - c0
        part = np.zeros(shape)
        for dr, dc, w in ((0, 0, (1 - fr) * (1 - fc)), (0, 1, (1 - fr) * fc), (1, 0, fr * (1 - fc)), (1, 1, fr * fc)):
            r, c = r0 + dr, c0 + dc
            if 0 <= r < shape[0] and 0 <= c < shape[1] and free[r, c]:
                part[r, c] += w
        if part.sum() <= 1e-12:
            ii, jj = nearest_free_cell(insulated)
            r, c = np.clip(np.round(rc).astype(int), 0, np.array(shape) - 1)
            part[ii[r, c], jj[r, c]] = 1.0
        u += part / part.sum()
    return u / len(points)


def require_geometry(scene: Scene) -> None:
    if not scene.has_geometry:
        raise ProblemError("the oracle field needs the obstacle geometry (a --mask, a --scene file or a map "
                           "family); this scene is an image only: plan it with --field learned")


class OracleFieldProvider:
    """Exact heat score fields from the obstacle mask and goal positions."""
    name = "oracle"
    capabilities = ProviderCapabilities(exact_obstacles=True, estimated_obstacles=False, goal_regions=False,
                                        reachability=True, timings=False, warm_up=True)

    def __init__(self, heat: HeatConfig | None = None, robot: RobotConfig | None = None, cache_size: int = 256):
        self.heat = (heat or HeatConfig()).validate()
        self.robot = (robot or RobotConfig()).validate()
        self.schedule = HeatSchedule.from_config(self.heat)
        self._solvers: OrderedDict = OrderedDict()
        self._cache: OrderedDict = OrderedDict()
        self.cache_size = cache_size
        self.last_timings: dict[str, float] = {}

    def warm_up(self, scene: Scene) -> None:
        """Build the solver of a scene (insulators, factorisations, kernels) ahead of timing."""
        solver = self._solver(scene)
        free = np.argwhere(~solver.insulated)[0]
        u0 = np.zeros((1,) + solver.insulated.shape)
        u0[0, free[0], free[1]] = 1.0
        solver.solve(u0, self.schedule.times)

    def insulated(self, scene: Scene) -> np.ndarray:
        return self._solver(scene).insulated

    def _solver(self, scene: Scene) -> SplitHeatSolver:
        require_geometry(scene)
        if grid_size_error(scene.shape):
            raise ProblemError(grid_size_error(scene.shape))
        key = (scene.fingerprint, self.robot.inflation)
        if key not in self._solvers:
            ins = inflate_mask(scene.mask, scene.bounds, self.robot.inflation)
            if ins.all():
                raise ProblemError(f"robot radius {self.robot.radius} leaves no free space on this map")
            dx, dy = cell_size(scene.shape)
            self._solvers[key] = SplitHeatSolver(ins, dx, dy, self.heat)
            while len(self._solvers) > 16:
                self._solvers.popitem(last=False)
        return self._solvers[key]

    def solve_heat(self, scene: Scene, source_sets: Sequence[np.ndarray], levels: int | None = None):
        """Uncached (u (L, K, H, W), score (L, K, H, W, 2), reachable (K, H, W)) for K source sets, at the
        smallest `levels` levels (None: all L; the heat is solved only up to the last one asked for)."""
        solver = self._solver(scene)
        u0 = np.stack([splat_sources(src, solver.insulated) for src in source_sets])
        u = solver.solve(u0, self.schedule.times[:levels])
        reach = reachable_from(u0, solver.insulated)
        return u, score_field(u, solver.insulated, reach, self.schedule.sigma[:levels], solver.dx, solver.dy), reach

    def solve_sources(self, scene: Scene, source_sets: Sequence[np.ndarray], levels: int | None = None):
        """(score (L, K, H, W, 2), reachable (K, H, W)) for K source sets, using the cache (levels as
        solve_heat; a source set cached with every level serves a request for fewer)."""
        require_geometry(scene)
        levels = None if levels is None or levels >= len(self.schedule) else int(levels)
        keys = [(scene.fingerprint, self.robot.inflation, source_key(s)) for s in source_sets]
        if levels is not None:       # the full entry where there is one, else one of these levels
            keys = [k if k in self._cache else k + (levels,) for k in keys]
        uniq: dict = {}                                   # uncached key -> first source set with it
        for i, k in enumerate(keys):
            if k not in self._cache:
                uniq.setdefault(k, i)
        if uniq:
            idx = list(uniq.values())
            _, s, reach = self.solve_heat(scene, [source_sets[i] for i in idx], levels)
            for j, i in enumerate(idx):
                self._cache[keys[i]] = (s[:, j], reach[j])
        for k in keys:
            self._cache.move_to_end(k)
        score = np.stack([self._cache[k][0][:levels] for k in keys], axis=1)
        reach = np.stack([self._cache[k][1] for k in keys])
        while len(self._cache) > self.cache_size:        # the oldest go, after this call has read its own
            self._cache.popitem(last=False)
        return score, reach

    def fields(self, scene: Scene, tasks: Sequence[Task], levels: int | None = None) -> ScoreFields:
        require_geometry(scene)
        labels: dict[tuple, int] = {}
        sources: list[np.ndarray] = []
        target = []
        for t in tasks:
            src = task_sources(scene, t)
            key = source_key(src)
            if key not in labels:
                labels[key] = len(sources)
                sources.append(src)
            target.append(labels[key])
        score, reach = self.solve_sources(scene, sources, levels)
        return ScoreFields(self.schedule.sigma[:score.shape[0]], score, np.array(target), tuple(sources), reach,
                           self._solver(scene).insulated)
