"""DDPM over waypoint sequences with MPD's exponential schedule (the scheduler owns the noise
levels and step(); the model only predicts epsilon).

Steps k = 0 .. K-1, k = K-1 the noisiest. beta_k grows geometrically from beta_start to beta_end
(clipped at 0.999); alpha_bar_k = prod_{j <= k} (1 - beta_j).
"""
from __future__ import annotations

import torch

from lhd.config import TrajectoryModelConfig

BETA_CAP = 0.999


def exponential_betas(steps: int, beta_start: float, beta_end: float) -> torch.Tensor:
    """(K,) beta_k = beta_start (beta_end / beta_start)^(k / (K - 1)), capped at BETA_CAP."""
    k = torch.arange(steps, dtype=torch.float64) / max(steps - 1, 1)
    return (beta_start * (beta_end / beta_start) ** k).clamp(max=BETA_CAP)


class DDPMSchedule:
    """Forward noising q(x_k | x_0) and the reverse step p(x_(k-1) | x_k) of epsilon prediction."""

    def __init__(self, cfg: TrajectoryModelConfig):
        self.steps = cfg.steps
        self.betas = exponential_betas(cfg.steps, cfg.beta_start, cfg.beta_end)
        self.alphas = 1.0 - self.betas
        self.alpha_bar = torch.cumprod(self.alphas, 0)
        prev = torch.cat([torch.ones(1, dtype=torch.float64), self.alpha_bar[:-1]])
        self.alpha_bar_prev = prev
        # q(x_(k-1) | x_k, x_0) = N(c0 x_0 + ck x_k, var)
        self.var = self.betas * (1 - prev) / (1 - self.alpha_bar)
        self.c0 = self.betas * prev.sqrt() / (1 - self.alpha_bar)
        self.ck = (1 - prev) * self.alphas.sqrt() / (1 - self.alpha_bar)

    def _at(self, a: torch.Tensor, k: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
        """a[k] shaped to broadcast over `like` (B, ...)."""
        return a.to(like.device)[k].to(like.dtype).reshape(-1, *([1] * (like.ndim - 1)))

    def add_noise(self, x0: torch.Tensor, eps: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        """x_k = sqrt(alpha_bar_k) x_0 + sqrt(1 - alpha_bar_k) eps; k (B,) step indices."""
        ab = self._at(self.alpha_bar, k, x0)
        return ab.sqrt() * x0 + (1 - ab).sqrt() * eps

    def predict_x0(self, x: torch.Tensor, eps: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        """x_0 implied by epsilon at step k, clipped to the workspace [-1, 1]."""
        ab = self._at(self.alpha_bar, k, x)
        return ((x - (1 - ab).sqrt() * eps) / ab.sqrt()).clamp(-1.0, 1.0)

    def posterior_mean(self, x0: torch.Tensor, x: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        """Mean of q(x_(k-1) | x_k, x_0)."""
        return self._at(self.c0, k, x) * x0 + self._at(self.ck, k, x) * x

    def step(self, eps: torch.Tensor, k: int, x: torch.Tensor, generator: torch.Generator | None = None,
             mean: torch.Tensor | None = None) -> torch.Tensor:
        """x_(k-1): the posterior mean (or a given, e.g. guided, `mean`) plus its noise (none at k = 0)."""
        kk = torch.full((x.shape[0],), k, dtype=torch.long)
        if mean is None:
            mean = self.posterior_mean(self.predict_x0(x, eps, kk), x, kk)
        if k == 0:
            return mean
        z = torch.randn(x.shape, generator=generator, dtype=x.dtype)
        return mean + self._at(self.var, kk, x).sqrt() * z
