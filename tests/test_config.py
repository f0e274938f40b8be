"""Every validator of lhd.config: a bad value raises ConfigError naming the field; good values pass."""
import re
from dataclasses import replace

import pytest

from lhd.config import (ConfigError, DataConfig, HeatConfig, ModelConfig, PlannerConfig, RobotConfig, SamplerConfig,
                        TrainConfig)

BAD = [
    # RobotConfig
    (RobotConfig(radius=0.0), "robot radius must be positive, got 0.0"),
    (RobotConfig(radius=-1.0), "robot radius must be positive"),
    (RobotConfig(radius="big"), "radius must be a number, got 'big'"),
    (RobotConfig(d_safe=0.0), "d_safe must be positive"),
    (RobotConfig(heat_margin=-0.01), "heat_margin must be >= 0"),
    # HeatConfig
    (HeatConfig(num_levels=0), "num_levels must be >= 1, got 0"),
    (HeatConfig(sigma_min=0.0), "sigma_min must be positive"),
    (HeatConfig(sigma_min=0.5, sigma_max=0.4), "need 0 < sigma_min <= sigma_max, got 0.5, 0.4"),
    (HeatConfig(substeps=0), "substeps must be >= 1"),
    (HeatConfig(split_substeps=0), "split_substeps must be >= 1"),
    (HeatConfig(split_substeps_outside=0), "split_substeps_outside must be >= 1"),
    (HeatConfig(first_substeps=0), "first_substeps must be >= 1"),
    (HeatConfig(exact_from_cells=-1.0), "exact_from_cells must be >= 0"),
    (HeatConfig(smooth_from_sigma=0.0), "smooth_from_sigma must be positive"),
    (HeatConfig(band_from_cells=-1.0), "band_from_cells must be >= 0"),
    (HeatConfig(band_from_cells=9.0, band_to_cells=8.0), "need band_from_cells <= band_to_cells, got 9.0, 8.0"),
    # SamplerConfig
    *[(SamplerConfig(**{f: 0.0}), f"{f} must be positive, got 0.0")
      for f in ("step_scale", "max_step", "goal_eps", "max_speed", "arrive_tol", "settle_tol")],
    *[(SamplerConfig(**{f: -1}), f"{f} must be >= 0, got -1")
      for f in ("barrier_gain", "settle_steps", "noise_scale", "noise_cap", "swirl", "pursuit", "retreat_steps",
                "restarts", "restart_max_robots")],
    (SamplerConfig(steps_per_level=0), "steps_per_level must be >= 1"),
    (SamplerConfig(stall_steps=0), "stall_steps must be >= 1"),
    (SamplerConfig(yield_weight=1.5), "yield_weight must be in [0, 1], got 1.5"),
    (SamplerConfig(d_margin_factor=0.9), "d_margin_factor must be >= 1"),
    (SamplerConfig(step_cap=0.5), "step_cap"),
    (SamplerConfig(shield_slack=0.9), "shield_slack"),
    (SamplerConfig(max_step=float("nan")), "max_step must be positive, got nan"),
    # ModelConfig
    (ModelConfig(channels=(8,)), "channels must list >= 2 widths"),
    (ModelConfig(channels=(8, 6)), "each a positive multiple of 4, got (8, 6)"),
    *[(ModelConfig(**{f: 0}), f"{f} must be >= 1, got 0")
      for f in ("head_width", "embed_dim", "heads", "text_dim", "max_tokens")],
    (ModelConfig(embed_dim=63), "embed_dim must be even, got 63"),
    (ModelConfig(heads=3), "every channel width must divide by heads=3"),
    (ModelConfig(field_cap=0.0), "field_cap must be positive"),
    # DataConfig
    *[(DataConfig(**{f: 0}), f"{f} must be >= 1, got 0")
      for f in ("layouts", "kinds_per_layout", "validation_layouts", "shard_size")],
    (DataConfig(family_weights=(1.0,)), "families and family_weights must have the same, non-zero length"),
    (DataConfig(families=(), family_weights=()), "families and family_weights must have the same, non-zero length"),
    (DataConfig(resolution=8), "resolution must be a multiple of 8 and >= 16, got 8"),
    (DataConfig(resolution=60), "resolution must be a multiple of 8 and >= 16, got 60"),
    (DataConfig(duplicate_prob=1.5), "duplicate_prob must be in [0, 1]"),
    (DataConfig(sealed_prob=-0.1), "sealed_prob must be in [0, 1]"),
    (DataConfig(max_objects=1), "max_objects must be >= 2"),
    # TrainConfig, and the parts it holds
    (TrainConfig(objective="sparse"), "objective must be 'points' or 'dense', got 'sparse'"),
    (TrainConfig(instructions="all"), "instructions must be 'templates' or 'wide', got 'all'"),
    (TrainConfig(object_weight=-1), "object_weight must be >= 0, got -1"),
    (TrainConfig(grounding_alone_weight=-1), "grounding_alone_weight must be >= 0, got -1"),
    (TrainConfig(grounding_alone_weight=1.0), "grounding_alone_weight needs model.object_head > 0"),
    (TrainConfig(augment="photo"), "augment must be one of none, paper, robust, strong, camera, camera-clean, camera-lookalike, camera-hard, camera-sharp, camera-touch, camera-deblur, got 'photo'"),
    *[(TrainConfig(**{f: 0}), f"{f} must be >= 1, got 0")
      for f in ("batch_size", "steps", "points_per_level", "checkpoint_every", "validate_every", "log_every")],
    (TrainConfig(uniform_share=1.0), "uniform_share must be in [0, 1), got 1.0"),
    (TrainConfig(uniform_share=0.25, distractor_share=0.8), "distractor_share must be in [0, 1 - uniform_share)"),
    (TrainConfig(lr=0.0), "lr must be positive"),
    (TrainConfig(grad_clip=0.0), "grad_clip must be positive"),
    (TrainConfig(warmup_steps=-1), "warmup_steps must be >= 0"),
    (TrainConfig(weight_decay=-0.1), "weight_decay must be >= 0"),
    (TrainConfig(max_minutes=0.0), "max_minutes must be positive"),
    (TrainConfig(max_minutes="soon"), "max_minutes must be a number, got 'soon'"),
    (TrainConfig(model=ModelConfig(heads=0)), "heads must be >= 1"),
    (TrainConfig(data=DataConfig(max_objects=1)), "max_objects must be >= 2"),
    (TrainConfig(heat=HeatConfig(num_levels=0)), "num_levels must be >= 1"),
    (TrainConfig(robot=RobotConfig(radius=0.0)), "robot radius must be positive"),
    # PlannerConfig validates its three parts
    (PlannerConfig(robot=RobotConfig(d_safe=-1.0)), "d_safe must be positive"),
    (PlannerConfig(heat=HeatConfig(sigma_max=0.0)), "sigma_max must be positive"),
    (PlannerConfig(sampler=SamplerConfig(max_step=0.0)), "max_step must be positive"),
]


@pytest.mark.parametrize("cfg,needle", BAD, ids=[f"{type(c).__name__}-{n[:40]}" for c, n in BAD])
def test_a_bad_value_raises_config_error_naming_the_field(cfg, needle):
    with pytest.raises(ConfigError, match=re.escape(needle)) as e:
        cfg.validate()
    assert "\n" not in str(e.value)


@pytest.mark.parametrize("cfg", [
    RobotConfig(), RobotConfig(radius=0.01, d_safe=0.05, heat_margin=0.0), HeatConfig(),
    HeatConfig(num_levels=1, sigma_min=0.3, sigma_max=0.3, band_from_cells=0.0, band_to_cells=0.0),
    SamplerConfig(), SamplerConfig(barrier_gain=0.0, settle_steps=0, noise_scale=0.0, yield_weight=1.0, restarts=0,
                                   arrive_tol=0.01, settle_tol=0.005, d_margin_factor=1.0, retreat_steps=0),
    ModelConfig(), ModelConfig(channels=(8, 16), heads=2, embed_dim=2, field_cap=0.5),
    DataConfig(), DataConfig(layouts=1, resolution=16, duplicate_prob=1.0, sealed_prob=0.0, max_objects=2,
                             families=("room",), family_weights=(1.0,)),
    TrainConfig(), TrainConfig(objective="dense", uniform_share=0.0, distractor_share=0.5, warmup_steps=0,
                               max_minutes=0.5, steps=1, batch_size=1),
    PlannerConfig(), PlannerConfig().with_robot_radius(0.012),
], ids=lambda c: type(c).__name__)
def test_good_values_pass_and_validate_returns_the_config(cfg):
    assert cfg.validate() is cfg


def test_robot_defaults_follow_the_radius():
    """d_safe = 2 r and inflation = r + min(0.03, 0.6 r) unless given."""
    assert RobotConfig(radius=0.1).safe_distance == pytest.approx(0.2)
    assert RobotConfig(radius=0.1).inflation == pytest.approx(0.13)
    assert RobotConfig(radius=0.02).inflation == pytest.approx(0.032)
    assert RobotConfig(radius=0.1, d_safe=0.25, heat_margin=0.0).safe_distance == 0.25
    assert RobotConfig(radius=0.1, heat_margin=0.0).inflation == pytest.approx(0.1)


def test_planner_config_dict_records_the_values_used():
    """PlannerConfig.to_dict (plan.json's info.config) resolves every None default; given values stay."""
    d = PlannerConfig().with_robot_radius(0.1).to_dict()
    assert d["robot"]["d_safe"] == pytest.approx(0.2) and d["robot"]["heat_margin"] == pytest.approx(0.03)
    assert d["robot"]["inflation"] == pytest.approx(0.13)                       # r + margin
    assert d["sampler"]["arrive_tol"] == pytest.approx(0.025) and d["sampler"]["settle_tol"] == pytest.approx(0.01)
    given = replace(PlannerConfig(), sampler=replace(SamplerConfig(), settle_tol=0.004)).to_dict()
    assert given["sampler"]["settle_tol"] == 0.004


@pytest.mark.parametrize("d,needle", [
    ({"stepz": 3}, "train config: unknown setting(s) stepz; known: model, data"),
    ({"model": {"chanels": [8, 16]}}, "train config.model: unknown setting(s) chanels"),
    ({"steps": "many"}, "train config.steps: expected int, got 'many'"),
    ({"steps": 2.5}, "train config.steps: expected int, got 2.5"),
    ({"steps": True}, "train config.steps: expected int, got True"),
    ({"lr": "fast"}, "train config.lr: expected float, got 'fast'"),
    ({"objective": 1}, "train config.objective: expected str, got 1"),
    ({"model": {"channels": "8,16"}}, "train config.model.channels: expected a list, got '8,16'"),
    ({"model": 3}, "train config.model: expected an object, got int"),
    ({"heat": {"num_levels": 2.0}}, "train config.heat.num_levels: expected int, got 2.0"),
])
def test_from_dict_names_unknown_keys_and_wrong_types(d, needle):
    with pytest.raises(ConfigError, match=re.escape(needle)):
        TrainConfig.from_dict(d)


def test_from_dict_reads_what_to_dict_writes_and_widens_ints_to_floats():
    cfg = TrainConfig(model=ModelConfig(channels=(8, 16)), data=DataConfig(families=("room",), family_weights=(1.0,)),
                      heat=HeatConfig(num_levels=6), steps=7, lr=1e-3, max_minutes=2.5, init_from="ck")
    assert TrainConfig.from_dict(cfg.to_dict()) == cfg
    assert TrainConfig.from_dict({}) == TrainConfig()
    widened = TrainConfig.from_dict({"lr": 1, "robot": {"radius": 1}})
    assert widened.lr == 1.0 and isinstance(widened.lr, float) and isinstance(widened.robot.radius, float)
    assert replace(widened, lr=TrainConfig().lr, robot=RobotConfig()) == TrainConfig()
    with pytest.raises(ConfigError, match="train config: expected an object, got list"):
        TrainConfig.from_dict([])
