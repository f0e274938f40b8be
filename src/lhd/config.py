"""All tunable settings of lhd in one typed place.

Units: lengths are workspace units (the map is the square [-1, 1]^2; one unit
is 9 m when reporting metres), times of the heat equation are in units^2
(t = sigma^2 / 2), speeds in units per second.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from typing import Any

WORKSPACE_EXTENT = (-1.0, 1.0)   # both axes
METRES_PER_UNIT = 9.0            # paper: the 2x2 workspace is 18x18 m


class ConfigError(ValueError):
    """Impossible or inconsistent settings."""


@dataclass(frozen=True)
class RobotConfig:
    radius: float = 0.05          # robot disk radius r (units)
    d_safe: float | None = None   # minimum centre distance between robots; None -> 2 r
    heat_margin: float | None = None  # insulators are inflated by radius + heat_margin; None -> min(0.03, 0.6 r)

    @property
    def safe_distance(self) -> float:
        return 2.0 * self.radius if self.d_safe is None else self.d_safe

    @property
    def inflation(self) -> float:
        margin = min(0.03, 0.6 * self.radius) if self.heat_margin is None else self.heat_margin
        return self.radius + margin

    def validate(self) -> "RobotConfig":
        if not self.radius > 0:
            raise ConfigError(f"robot radius must be positive, got {self.radius}")
        if self.heat_margin is not None and self.heat_margin < 0:
            raise ConfigError(f"heat_margin must be >= 0, got {self.heat_margin}")
        if self.d_safe is not None and not self.d_safe > 0:
            raise ConfigError(f"d_safe must be positive, got {self.d_safe}")
        return self


@dataclass(frozen=True)
class HeatConfig:
    num_levels: int = 20          # L noise levels (paper: 20)
    sigma_min: float = 0.02       # smallest sigma (units)
    sigma_max: float = 1.0        # largest sigma (units)
    substeps: int = 3             # time steps between consecutive levels
    first_substeps: int = 2       # steps from t = 0 to the first level

    def validate(self) -> "HeatConfig":
        if self.num_levels < 1:
            raise ConfigError(f"num_levels must be >= 1, got {self.num_levels}")
        if not 0 < self.sigma_min <= self.sigma_max:
            raise ConfigError(f"need 0 < sigma_min <= sigma_max, got {self.sigma_min}, {self.sigma_max}")
        if self.substeps < 1 or self.first_substeps < 1:
            raise ConfigError("substeps and first_substeps must be >= 1")
        return self


@dataclass(frozen=True)
class SamplerConfig:
    steps_per_level: int = 16     # K annealed Langevin steps per level (Algorithm 1)
    settle_steps: int = 150       # extra steps at sigma_min while any robot is still away from its goal
    step_scale: float = 0.3       # alpha_t = step_scale * sigma_t  (alpha_t proportional to sigma_t)
    noise_scale: float = 0.05     # noise std = noise_scale * alpha_t, capped at noise_cap
    noise_cap: float = 0.002      # units per step
    max_step: float = 0.02        # trust region: largest score displacement per step (units)
    pursuit: float = 0.5          # robots not yet arrived move at least pursuit * max_step along the score
    d_margin_factor: float = 1.35 # d_margin = factor * d_safe (paper: slightly larger than d_safe)
    barrier_gain: float = 0.0025  # barrier displacement at distance d is gain * d_safe/d... (units)
    yield_weight: float = 0.35    # share of a pair's repulsion taken by the higher-priority robot
    swirl: float = 0.6            # tangential (right-hand) share of repulsion that breaks head-on symmetry
    arrive_tol: float | None = None  # a robot counts as arrived within this distance; None -> goal_eps / 2
    goal_eps: float = 0.05        # success: final distance to goal <= goal_eps
    max_speed: float = 0.5        # units/s, for time stamps of the waypoints

    def validate(self) -> "SamplerConfig":
        positive = ("step_scale", "max_step", "barrier_gain", "goal_eps", "max_speed")
        non_negative = ("settle_steps", "noise_scale", "noise_cap", "swirl", "pursuit")
        for name in positive:
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be positive, got {getattr(self, name)}")
        for name in non_negative:
            if getattr(self, name) < 0:
                raise ConfigError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.steps_per_level < 1:
            raise ConfigError(f"steps_per_level must be >= 1, got {self.steps_per_level}")
        if not 0 <= self.yield_weight <= 1:
            raise ConfigError(f"yield_weight must be in [0, 1], got {self.yield_weight}")
        if self.arrive_tol is not None and not self.arrive_tol > 0:
            raise ConfigError(f"arrive_tol must be positive, got {self.arrive_tol}")
        if self.d_margin_factor < 1.0:
            raise ConfigError("d_margin_factor must be >= 1 (d_margin slightly larger than d_safe)")
        return self


@dataclass(frozen=True)
class PlannerConfig:
    robot: RobotConfig = field(default_factory=RobotConfig)
    heat: HeatConfig = field(default_factory=HeatConfig)
    sampler: SamplerConfig = field(default_factory=SamplerConfig)

    def validate(self) -> "PlannerConfig":
        self.robot.validate(), self.heat.validate(), self.sampler.validate()
        return self

    def to_dict(self) -> dict[str, Any]:
        return {f.name: {g.name: getattr(getattr(self, f.name), g.name)
                         for g in fields(getattr(self, f.name))} for f in fields(self)}

    def with_robot_radius(self, radius: float) -> "PlannerConfig":
        return replace(self, robot=replace(self.robot, radius=radius))
