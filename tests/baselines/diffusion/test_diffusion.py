"""The trajectory-diffusion baselines: schedule, model, data, training, costs, projection, search,
planners (tiny models trained for a few steps here; the shipped ones in test_shipped.py)."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import torch

from lhd.baselines.diffusion import costs
from lhd.baselines.diffusion.data import generate, load, resample_by_length, resample_by_time
from lhd.baselines.diffusion.model import TrajectoryUNet, read_features
from lhd.baselines.diffusion.planners import DMPlanner, MMDPlanner, MPDPlanner, SMDPlanner
from lhd.baselines.diffusion.projection import constraint_values, project
from lhd.baselines.diffusion.schedule import DDPMSchedule, exponential_betas
from lhd.baselines.diffusion.search import Constraint, cbs, conflicts
from lhd.baselines.diffusion.train import load_trajectory_model, symmetry, train
from lhd.config import ExpertDataConfig, TrajectoryModelConfig, TrajectoryTrainConfig
from lhd.geometry.grid import world_to_grid
from lhd.planning.interface import Problem, RobotStatus
from lhd.scenes.geometry import Box
from lhd.scenes.scene import make_scene

TINY_DATA = ExpertDataConfig(layouts=4, shard_size=2, teams=(2, 3), families=("drop_region", "empty"),
                             family_weights=(0.5, 0.5))
TINY_MODEL = dict(channels=(8, 16), horizon=16, cond_dim=32, embed_dim=16, steps=6)


def tiny_cfg(robots: int, steps: int = 4) -> TrajectoryTrainConfig:
    return TrajectoryTrainConfig(model=TrajectoryModelConfig(robots=robots, **TINY_MODEL), data=TINY_DATA,
                                 steps=steps, batch_size=4, log_every=2, checkpoint_every=3, val_fraction=0.5,
                                 warmup_steps=1)


@pytest.fixture(scope="module")
def expert(tmp_path_factory):
    d = tmp_path_factory.mktemp("expert")
    generate(TINY_DATA, d, horizon=16, log=lambda *a, **k: None)
    return d


@pytest.fixture(scope="module")
def models(expert, tmp_path_factory):
    """A checkpoint folder as the planners read it: single and joint-2, a few steps each."""
    root = tmp_path_factory.mktemp("models")
    for robots, name in ((1, "single"), (2, "joint-2")):
        train(tiny_cfg(robots), expert, root / name, log=lambda *a, **k: None)
    return root


# -- schedule ----------------------------------------------------------------------------------
def test_exponential_schedule_grows_geometrically_to_a_nearly_pure_noise_level():
    b = exponential_betas(25, 1e-4, 1.0)
    assert b[0] == pytest.approx(1e-4) and b[-1] == pytest.approx(0.999)
    ratios = (b[1:-1] / b[:-2]).numpy()
    assert np.allclose(ratios, ratios[0])                        # geometric
    s = DDPMSchedule(TrajectoryModelConfig())
    assert torch.all(s.alpha_bar[1:] < s.alpha_bar[:-1]) and float(s.alpha_bar[-1]) < 1e-3


def test_predict_x0_inverts_add_noise_and_the_last_step_returns_the_posterior_mean():
    s = DDPMSchedule(TrajectoryModelConfig())
    x0 = torch.rand(5, 16, 2, 2) * 1.6 - 0.8
    eps = torch.randn_like(x0)
    k = torch.tensor([0, 3, 10, 20, 24])
    xk = s.add_noise(x0, eps, k)
    assert torch.allclose(s.predict_x0(xk, eps, k), x0, atol=1e-4)
    # with the true epsilon the posterior mean at k = 0 is x0 itself
    assert torch.allclose(s.step(eps[:1], 0, xk[:1]), x0[:1], atol=1e-4)


# -- data and augmentation -----------------------------------------------------------------------
def test_resampling_keeps_the_ends_and_spaces_points_evenly():
    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]])
    r = resample_by_length(path, 9)
    assert np.allclose(r[0], path[0]) and np.allclose(r[-1], path[-1])
    assert np.allclose(np.linalg.norm(np.diff(r, axis=0), axis=1), 0.25)
    t = resample_by_time(np.array([0.0, 1.0, 3.0]), path[:, None], 4)
    assert np.allclose(t[:, 0], [[0, 0], [1, 0], [1, 0.5], [1, 1]])


def test_expert_data_holds_validated_trajectories_from_start_to_goal(expert):
    d = load(expert, TINY_DATA, 16, 3)
    assert d["trajectories"].shape[1:] == (16, 3, 2) and len(d["images"]) == len(d["trajectories"]) >= 2
    single = load(expert, TINY_DATA, 16, 1)
    assert single["trajectories"].shape[2] == 1
    assert len(single["trajectories"]) >= 2 * 2 + 2 * 3 - 5          # every robot of (nearly) every team
    # the single paths are evenly spaced in arc length (a chord across a corner is shorter)
    steps = np.linalg.norm(np.diff(single["trajectories"][0, :, 0], axis=0), axis=1)
    assert np.mean(np.isclose(steps, np.median(steps), rtol=1e-3)) > 0.75 and steps.max() <= np.median(steps) * 1.001


def test_expert_data_refuses_other_settings(expert):
    with pytest.raises(ValueError, match="other settings"):
        load(expert, replace(TINY_DATA, seed=1), 16, 1)
    with pytest.raises(ValueError, match="other settings"):
        generate(replace(TINY_DATA, layouts=5), expert, horizon=16)


@pytest.mark.parametrize("s", range(8))
def test_each_symmetry_moves_image_and_waypoints_alike(s):
    scene = make_scene([Box(0.3, 0.4, 0.6, 0.3)], (32, 32))     # off-centre, not square: every symmetry moves it
    image = np.zeros((32, 32, 3), np.uint8)
    image[scene.mask] = 255
    rng = np.random.default_rng(s)
    pts = rng.uniform(-0.95, 0.95, size=(400, 2))
    im2, pts2 = symmetry(image, pts, s)
    rc, rc2 = np.floor(world_to_grid(pts, (32, 32)) + 0.5).astype(int), np.floor(world_to_grid(pts2, (32, 32)) + 0.5).astype(int)
    rc, rc2 = np.clip(rc, 0, 31), np.clip(rc2, 0, 31)
    assert np.array_equal(image[rc[:, 0], rc[:, 1], 0], im2[rc2[:, 0], rc2[:, 1], 0])
    assert image[rc[:, 0], rc[:, 1], 0].any()                     # some points fall inside the box


# -- training and checkpoints ---------------------------------------------------------------------
def test_training_lowers_the_loss_and_resumes_from_its_checkpoint(expert, tmp_path):
    cfg = replace(tiny_cfg(1, steps=40), lr=3e-3, log_every=10, checkpoint_every=20)
    out = train(cfg, expert, tmp_path / "m", log=lambda *a, **k: None)
    hist = [json.loads(l) for l in (out / "history.jsonl").read_text().splitlines()]
    assert hist[-1]["val_loss"] < 0.9 * hist[0]["val_loss"]          # held-out layouts, fixed noise
    model, loaded, meta = load_trajectory_model(out)
    assert meta["step"] == 40 and loaded == cfg and isinstance(model, TrajectoryUNet)
    assert not any(n.endswith(".pt") or n.endswith(".pkl") for n in map(str, out.iterdir()))
    first = (out / "model.safetensors").read_bytes()
    train(cfg, expert, out, resume=True, log=lambda *a, **k: None)         # already at its last step
    assert (out / "model.safetensors").read_bytes() == first
    longer = train(replace(cfg, steps=50), expert, tmp_path / "m2", log=lambda *a, **k: None)
    with pytest.raises(ValueError, match="another config"):
        train(replace(cfg, steps=60, lr=1e-4), expert, longer, resume=True, log=lambda *a, **k: None)


def test_the_model_maps_noisy_waypoints_to_epsilon_of_the_same_shape():
    m = TrajectoryUNet(TrajectoryModelConfig(robots=3, **TINY_MODEL))
    x = torch.randn(5, 16, 3, 2)
    out = m(x, torch.arange(5) % 6, torch.zeros(1, 64, 64, 3, dtype=torch.uint8), torch.randn(5, 3, 4))
    assert out.shape == x.shape
    assert not torch.allclose(out, m(x, torch.arange(5) % 6, torch.zeros(1, 64, 64, 3, dtype=torch.uint8),
                                     torch.randn(5, 3, 4)))       # the ends condition the output


def test_local_features_are_read_under_each_robots_waypoints():
    scene = make_scene([Box(0.3, 0.4, 0.6, 0.3)], (64, 64))
    features = torch.from_numpy(np.stack([scene.mask, ~scene.mask]).astype(np.float32))[None]     # (1, 2, H, W)
    inside, outside, off_map = [0.3, 0.4], [-0.5, -0.5], [1.5, 0.0]
    x = torch.tensor([[[inside, outside], [outside, inside], [off_map, off_map]]], dtype=torch.float32)  # (1, K=3, N=2, 2)
    f = read_features(features, x)                                     # (1, N * 2, K): robot 0's two, then robot 1's
    assert f.shape == (1, 4, 3)
    assert torch.allclose(f[0, :, 0], torch.tensor([1.0, 0.0, 0.0, 1.0]))     # robot 0 in the box, robot 1 out
    assert torch.allclose(f[0, :, 1], torch.tensor([0.0, 1.0, 1.0, 0.0]))
    assert torch.all(f[0, :, 2] == 0)                                   # beyond the map: nothing


def test_with_local_features_the_map_under_the_waypoints_reaches_epsilon_and_far_pixels_do_not():
    torch.manual_seed(0)
    m = TrajectoryUNet(TrajectoryModelConfig(robots=1, local_features=4, **TINY_MODEL)).eval()
    with torch.no_grad():                                 # silence the global code: only the local read-out is left
        m.map.out.weight.zero_(), m.map.out.bias.zero_()
    x = torch.stack([torch.linspace(-0.9, -0.6, 16), torch.linspace(-0.5, 0.5, 16)], -1)[None, :, None]   # left side
    k, ends = torch.zeros(1, dtype=torch.long), torch.zeros(1, 1, 4)
    base = torch.zeros(1, 64, 64, 3, dtype=torch.uint8)
    near, far = base.clone(), base.clone()
    near[0, 20:40, 2:12] = 255                             # under the waypoints (columns 3-13)
    far[0, 20:40, 44:60] = 255                             # 30 columns away: beyond the features' reach
    with torch.no_grad():
        out = [m(x, k, im, ends) for im in (base, near, far)]
    assert not torch.allclose(out[0], out[1], atol=1e-4)
    assert torch.allclose(out[0], out[2], atol=1e-6)


# -- costs, guidance, projection ---------------------------------------------------------------------
@pytest.fixture(scope="module")
def wall_scene():
    return make_scene([Box(0.0, 0.0, 0.2, 1.2)], (64, 64))      # a wall in the middle, x in [-0.1, 0.1]


def test_clearance_lattice_reads_the_scenes_distance(wall_scene):
    lat = costs.clearance_lattice(wall_scene)
    q = torch.tensor([[0.5, 0.0], [-0.4, 0.9], [0.3, -0.7]])
    assert torch.allclose(costs.clearance_at(lat, q), torch.from_numpy(wall_scene.clearance(q.numpy())).float(),
                          atol=0.01)
    inside = costs.clearance_at(lat, torch.tensor([[0.0, 0.0], [0.05, 0.0], [0.0, 0.55]]))
    assert torch.allclose(inside, torch.tensor([-0.1, -0.05, -0.05]), atol=0.015)    # minus the depth


def test_guidance_pushes_a_path_out_of_the_wall_and_keeps_its_ends(wall_scene):
    lat = costs.clearance_lattice(wall_scene)
    x = torch.zeros(1, 16, 1, 2)
    x[0, :, 0, 0] = torch.linspace(-0.5, 0.5, 16)
    x[0, :, 0, 1] = 0.45                                         # through the wall, near its top end (y up to 0.6)
    before = costs.obstacle_cost(x, lat, 0.06)
    y = costs.guide(x, lambda z: costs.obstacle_cost(z, lat, 0.06), 30, 0.5, 0.03)
    assert costs.obstacle_cost(y, lat, 0.06) < 0.05 * before
    assert torch.equal(y[:, 0], x[:, 0]) and torch.equal(y[:, -1], x[:, -1])


def test_projection_removes_a_robot_overlap_and_respects_the_speed_limit(wall_scene):
    lat = costs.clearance_lattice(make_scene([], (64, 64)))
    x = torch.zeros(1, 16, 2, 2)
    x[0, :, 0, 0] = torch.linspace(-0.6, 0.6, 16)
    x[0, :, 1, 0] = torch.linspace(0.6, -0.6, 16)                # head-on swap on one line
    x[0, :, 1, 1] = 0.02
    assert float(constraint_values(x, lat, 0.06, 0.11, 0.2).max()) > 0.05
    p = project(x, lat, 0.06, 0.11, 0.2, iterations=100, inner=5, rho=5.0, growth=1.05, tol=1e-3)
    g = constraint_values(p, lat, 0.06, 0.11, 0.2)
    assert float(g.max()) < 5e-3
    assert torch.equal(p[:, 0], x[:, 0]) and torch.equal(p[:, -1], x[:, -1])


# -- the high level of MMD ---------------------------------------------------------------------------
def test_cbs_resolves_a_crossing_by_constraining_one_robot():
    k = 9
    a = np.stack([np.linspace(-0.5, 0.5, k), np.zeros(k)], -1)
    b = np.stack([np.zeros(k), np.linspace(-0.5, 0.5, k)], -1)
    root = np.stack([a, b], 1)
    count, (i, j, kc, p_i, p_j) = conflicts(root, 0.1)
    assert count == 1 and (i, j) == (0, 1) and kc == 4                 # closest approach: both at the centre
    assert np.allclose(p_i, 0.0) and np.allclose(p_j, 0.0)
    calls = []

    def replan(requests, paths):                                 # a low level that detours away from a constraint
        out = []
        for robot, cons in requests:
            calls.append((robot, cons))
            path = root[:, robot].copy()
            for c in cons:
                assert isinstance(c, Constraint) and c.robot == robot
                path[c.first:c.last + 1, 1 - robot] += 0.3
            out.append(path)
        return out
    node, expanded = cbs(root, replan, 0.1, 2, deadline=float("inf"))
    assert node is not None and conflicts(node.paths, 0.1)[0] == 0 and expanded >= 1
    node_e, _ = cbs(root, replan, 0.1, 2, deadline=float("inf"), focal_weight=1.5)
    assert node_e is not None and conflicts(node_e.paths, 0.1)[0] == 0


def test_cbs_gives_up_at_its_deadline():
    k = 9
    root = np.stack([np.stack([np.linspace(-0.5, 0.5, k), np.zeros(k)], -1)] * 2, 1)
    node, _ = cbs(root, lambda reqs, paths: [root[:, r] for r, _ in reqs], 0.1, 2, deadline=0.0)
    assert node is None


# -- the planners, judged by validate_plan -----------------------------------------------------------
@pytest.mark.parametrize("cls", [DMPlanner, MPDPlanner, SMDPlanner, MMDPlanner])
def test_each_planner_returns_a_validated_plan_with_exact_ends(cls, models):
    scene = make_scene([], (64, 64))
    problem = Problem.from_goals(scene, [[-0.6, -0.6], [0.6, 0.6]], [[0.6, -0.6], [-0.6, 0.6]])
    from lhd.config import DiffusionPlannerConfig
    settings = DiffusionPlannerConfig(samples=4, mmd_samples=4, al_iterations=5, project_steps=1)
    planner = cls(checkpoints=models, settings=settings, time_budget=30)
    plan = planner.plan(problem)
    assert plan.planner == f"{cls.method}-true" and len(plan.robots) == 2
    for r, goal in zip(plan.robots, [[0.6, -0.6], [-0.6, 0.6]]):
        assert r.status is not None                              # judged by validate_plan
        if plan.info["solved"]:
            assert np.allclose(r.waypoints[-1, 1:], goal, atol=1e-5) and r.status != RobotStatus.GOAL_NOT_REACHED


def test_a_team_size_without_a_joint_model_is_a_recorded_failure(models):
    scene = make_scene([], (64, 64))
    problem = Problem.from_goals(scene, [[-0.6, -0.6], [0.6, 0.6], [0.0, 0.6]], [[0.6, -0.6], [-0.6, 0.6], [0, -0.6]])
    plan = DMPlanner(checkpoints=models, time_budget=10).plan(problem)
    assert not plan.success and not plan.info["solved"] and "no 3-robot trajectory model" in plan.info["failure"]


def test_best_per_robot_avoids_the_robots_chosen_before_and_the_walls(wall_scene):
    lat = costs.clearance_lattice(make_scene([], (64, 64)))
    k = torch.linspace(-0.6, 0.6, 16)
    x = torch.zeros(3, 16, 2, 2)
    x[:, :, 0, 0], x[:, :, 0, 1] = k, 0.0                     # robot 0: the same line in every sample
    x[:, :, 1, 0] = -k                                        # robot 1: head-on, at three offsets
    for b, y in enumerate((0.0, 0.3, 0.08)):
        x[b, :, 1, 1] = y
    team = costs.best_per_robot(x, lat, 0.05, 0.1)
    assert torch.allclose(team[:, 1, 1], torch.full((16,), 0.3))    # the only offset that keeps d_safe
    x[1, :, 1, 1] = 0.98                                     # that one now grazes the border all along:
    team = costs.best_per_robot(x, lat, 0.05, 0.1)           # the fewest collisions: the 0.08 offset
    assert torch.allclose(team[:, 1, 1], torch.full((16,), 0.08))
