"""Noise schedule: L levels of sigma (units) and the matching heat times.

Level 0 is the smallest sigma; sampling walks the levels from L-1 down to 0.
Heat time t = sigma^2 / 2, so that for du/dt = Laplacian(u) in open space the
kernel at level l is the Gaussian N(x0, sigma_l^2 I).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lhd.config import HeatConfig


def geometric_sigmas(sigma_min: float, sigma_max: float, num_levels: int) -> np.ndarray:
    """(L,) sigmas from sigma_min to sigma_max, equally spaced in log sigma."""
    if num_levels == 1:
        return np.array([sigma_min], dtype=float)
    return np.exp(np.linspace(np.log(sigma_min), np.log(sigma_max), num_levels))


def heat_time(sigma: np.ndarray) -> np.ndarray:
    """t = sigma^2 / 2 (units^2)."""
    return 0.5 * np.asarray(sigma, dtype=float) ** 2


@dataclass(frozen=True)
class HeatSchedule:
    sigmas: tuple[float, ...]          # ascending, units

    @classmethod
    def from_config(cls, cfg: HeatConfig) -> "HeatSchedule":
        cfg.validate()
        return cls(tuple(float(s) for s in geometric_sigmas(cfg.sigma_min, cfg.sigma_max, cfg.num_levels)))

    @property
    def sigma(self) -> np.ndarray:
        return np.asarray(self.sigmas)

    @property
    def times(self) -> np.ndarray:
        return heat_time(self.sigma)

    def __len__(self) -> int:
        return len(self.sigmas)
