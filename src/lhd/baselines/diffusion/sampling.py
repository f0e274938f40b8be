"""The reverse process of the baselines (a pipeline: the model predicts, the schedule steps).

Start and goal are clamped at every step (MPD's hard conditioning); in the last steps the
posterior mean can be guided (gradient steps on a cost) and/or projected (SMD); the start and
goal waypoints of the result are exactly the given ones.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch

from lhd.baselines.diffusion.costs import guide
from lhd.baselines.diffusion.model import TrajectoryUNet
from lhd.baselines.diffusion.schedule import DDPMSchedule


@dataclass(frozen=True)
class Guidance:
    """Gradient steps on `cost` (x (B, K, N, 2) -> (B,)) at every reverse step k < below."""
    cost: Callable[[torch.Tensor], torch.Tensor]
    below: int
    steps: int
    lr: float
    max_step: float


def clamp_ends(x: torch.Tensor, ends: torch.Tensor) -> torch.Tensor:
    """x (B, K, N, 2) with waypoint 0 set to the starts and waypoint K-1 to the goals of ends (B, N, 4)."""
    x = x.clone()
    x[:, 0], x[:, -1] = ends[..., :2], ends[..., 2:]
    return x


def guide_steps(steps: int, fraction: float) -> int:
    """How many of the last reverse steps are guided: round(fraction * steps)."""
    return int(round(fraction * steps))


@torch.no_grad()
def denoise_step(model: TrajectoryUNet, schedule: DDPMSchedule, x: torch.Tensor, k: int,
                 context: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(epsilon, posterior mean) at step k."""
    kk = torch.full((len(x),), k, dtype=torch.long)
    eps = model.denoise(x, kk, context)
    return eps, schedule.posterior_mean(schedule.predict_x0(x, eps, kk), x, kk)


def sample(model: TrajectoryUNet, schedule: DDPMSchedule, image: np.ndarray, ends: torch.Tensor,
           generator: torch.Generator, guidance: Guidance | None = None,
           project: Callable[[torch.Tensor], torch.Tensor] | None = None, project_below: int = 0,
           init: torch.Tensor | None = None, renoise: int = 0) -> torch.Tensor:
    """Waypoints (B, K, N, 2) for ends (B, N, 4) on one map image (H, W, 3) uint8: from pure noise
    through all steps, or (init (B, K, N, 2) and renoise r >= 1: MMD's "x" variants) from init noised
    to step r - 1 through the last r steps."""
    b, n = ends.shape[:2]
    with torch.no_grad():
        context = model.condition(torch.from_numpy(np.ascontiguousarray(image))[None], ends)
    first = schedule.steps if init is None else min(renoise, schedule.steps)
    x = torch.randn((b, model.cfg.horizon, n, 2), generator=generator)
    if init is not None:
        x = schedule.add_noise(init, x, torch.full((b,), first - 1, dtype=torch.long))
    for k in reversed(range(first)):
        x = clamp_ends(x, ends)
        eps, mean = denoise_step(model, schedule, x, k, context)
        if guidance is not None and k < guidance.below:
            mean = guide(clamp_ends(mean, ends), guidance.cost, guidance.steps, guidance.lr, guidance.max_step)
        if project is not None and k < project_below:
            mean = project(clamp_ends(mean, ends))
        x = schedule.step(eps, k, x, generator, mean=mean)
    x = clamp_ends(x, ends)
    return x if project is None else project(x)
