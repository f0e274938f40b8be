"""The ablation "no heat kernel": the same sampler on a plain Gaussian kernel that ignores obstacles.

Heat in free space with no insulators is a Gaussian: at level sigma, u(x) = sum over the goal
instances g of exp(-|x - g|^2 / (2 sigma^2)), and its score grad log u = sum_g w_g (g - x) / sigma^2
(w the softmax weights of the instances). It points straight at the goals, through walls. The
sampler's shields still see the scene's boxes (capabilities.exact_obstacles), as they do with the
exact heat, so the row isolates the kernel.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from lhd.config import HeatConfig
from lhd.fields import ProviderCapabilities, ScoreFields
from lhd.geometry.grid import cell_centres
from lhd.heat.schedule import HeatSchedule
from lhd.scenes.scene import Scene
from lhd.scenes.tasks import Task, task_sources


def gaussian_score(points: np.ndarray, sources: np.ndarray, sigma: np.ndarray) -> np.ndarray:
    """(L, H, W, 2) score of the Gaussian mixture of `sources` (n, 2) at `points` (H, W, 2) per sigma (L,)."""
    diff = sources[None, None, :, :] - points[:, :, None, :]                  # (H, W, n, 2)
    d2 = (diff ** 2).sum(-1)
    out = []
    for s in sigma:
        logit = -d2 / (2 * s * s)
        w = np.exp(logit - logit.max(-1, keepdims=True))
        w /= w.sum(-1, keepdims=True)
        out.append((w[..., None] * diff).sum(-2) / (s * s))
    return np.stack(out).astype(np.float32)


class GaussianFieldProvider:
    """Score fields of the obstacle-free heat kernel (module docstring)."""
    name = "gaussian"
    capabilities = ProviderCapabilities(exact_obstacles=True, estimated_obstacles=False, goal_regions=False,
                                        reachability=False, timings=False, warm_up=False)

    def __init__(self, heat: HeatConfig | None = None):
        self.sigma = HeatSchedule.from_config(heat or HeatConfig()).sigma

    def fields(self, scene: Scene, tasks: Sequence[Task], levels: int | None = None) -> ScoreFields:
        keys: dict[tuple, int] = {}
        sources, target = [], []
        for t in tasks:
            src = task_sources(scene, t)
            key = tuple(np.round(src, 9).ravel())
            if key not in keys:
                keys[key] = len(sources)
                sources.append(src)
            target.append(keys[key])
        pts = cell_centres(scene.shape)
        sigma = self.sigma[:levels]
        score = np.stack([gaussian_score(pts, s, sigma) for s in sources], axis=1)   # (L, K, H, W, 2)
        return ScoreFields(sigma, score, np.array(target), tuple(sources), None, None)
