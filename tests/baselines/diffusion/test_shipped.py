"""The shipped baseline models: they load, fit their folders, and MPD plans with them."""
from __future__ import annotations

import pytest

from lhd.baselines.diffusion.planners import SHIPPED, DMPlanner, MPDPlanner, model_dir
from lhd.baselines.diffusion.train import load_trajectory_model
from lhd.config import DiffusionPlannerConfig
from lhd.planning.problems import sample_case


@pytest.mark.parametrize("robots", [1, 3, 6, 9])
def test_each_shipped_model_loads_with_its_team_size(robots):
    model, cfg, meta = load_trajectory_model(model_dir(SHIPPED, robots))
    assert cfg.model.robots == robots and meta["step"] == cfg.steps          # trained to its last step
    assert meta["metrics"]["val_loss"] < 0.5                                 # far below the untrained ~1


def test_mpd_with_the_shipped_single_model_reaches_goals_on_drop_region():
    planner = MPDPlanner(settings=DiffusionPlannerConfig(samples=16), time_budget=60)
    wins = sum(planner.plan(sample_case("drop_region", v, 1, 0), seed=v).success for v in range(4))
    assert wins >= 3


def test_dm_with_the_shipped_single_model_goes_round_the_boxes_the_global_code_missed():
    """Sanity cases 18, 23, 35 and 46 (variant i % 12, case i // 12): the first single-robot model,
    the map as one global code, cut a box in all four; the shipped one reads the map under its
    waypoints (local features)."""
    _, cfg, _ = load_trajectory_model(model_dir(SHIPPED, 1))
    assert cfg.model.local_features > 0
    planner = DMPlanner(time_budget=60)
    wins = sum(planner.plan(sample_case("drop_region", i % 12, 1, i // 12), seed=i).success for i in (18, 23, 35, 46))
    assert wins >= 3
