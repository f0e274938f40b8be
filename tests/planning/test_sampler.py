"""Each stage of the Langevin step on a hand-made situation, and the step with every heuristic off."""
from dataclasses import replace

import numpy as np
import pytest

from lhd.config import RobotConfig, SamplerConfig
from lhd.geometry.clearance import BoxClearance
from lhd.geometry.distance import linear_min_distance, pair_candidates, pair_min_distance
from lhd.geometry.grid import cell_centres
from lhd.planning.sampler import (LangevinSampler, interaction_cost, interaction_displacement, langevin_drift,
                                  langevin_noise, level_schedule, obstacle_shield, pair_shield, priority_rank)
from lhd.planning.validation import closest_approach
from lhd.scenes.geometry import Box, boxes_array

OPEN = BoxClearance(np.zeros((0, 4)))


def test_drift_is_half_alpha_squared_score_within_the_trust_region_and_the_pursuit_floor():
    s = np.array([[2.0, 0.0], [0.0, 1e4], [0.0, 0.01]])
    d = langevin_drift(s, alpha=0.1, max_step=0.02, min_step=np.array([0.0, 0.0, 0.01]))
    np.testing.assert_allclose(d[0], 0.5 * 0.1 ** 2 * s[0])           # 0.01: inside [floor, max_step]
    assert np.linalg.norm(d[1]) == pytest.approx(0.02)                 # trust region
    assert np.linalg.norm(d[2]) == pytest.approx(0.01) and d[2, 1] > 0  # pursuit floor, along s
    free = langevin_drift(s, 0.1, np.inf, np.zeros(3))
    np.testing.assert_allclose(free, 0.5 * 0.1 ** 2 * s)               # no region: Eq. 3's drift exactly


def test_interaction_cost_is_the_papers_sum_over_close_pairs():
    x = np.array([[0.0, 0.0], [0.05, 0.0], [1.0, 1.0]])
    assert interaction_cost(x, 0.1) == pytest.approx(-np.log(0.5))     # only the pair 0.05 apart counts
    assert interaction_cost(x, 0.04) == 0.0


def test_interaction_displacement_is_minus_gain_times_the_gradient_of_c_int():
    """With equal shares (yield_weight 0.5) and no swirl the push is exactly -gain grad c_int."""
    rng = np.random.default_rng(1)
    x = rng.uniform(-0.1, 0.1, (4, 2))
    push, turn = interaction_displacement(x, priority_rank(np.zeros(4, bool)), 0.15, 0.003, 0.5, 0.0)
    assert np.all(turn == 0)
    h, grad = 1e-7, np.zeros_like(x)
    for i in range(4):
        for a in range(2):
            e = np.zeros_like(x)
            e[i, a] = h
            grad[i, a] = (interaction_cost(x + e, 0.15) - interaction_cost(x - e, 0.15)) / (2 * h)
    np.testing.assert_allclose(push, -0.003 * grad, rtol=1e-5, atol=1e-9)


def test_noise_scales_with_alpha_is_capped_and_spares_arrived_robots():
    cfg = SamplerConfig(noise_scale=0.05, noise_cap=0.002)
    arrived = np.array([False] * 4000 + [True])
    small = langevin_noise(0.01, cfg, arrived, np.random.default_rng(0))
    assert small[:-1].std() == pytest.approx(0.05 * 0.01, rel=0.05) and np.all(small[-1] == 0)
    big = langevin_noise(1.0, cfg, arrived, np.random.default_rng(0))
    assert big[:-1].std() == pytest.approx(0.002, rel=0.05)


def test_obstacle_shield_never_lets_a_step_touch_a_wall_and_slides_along_it():
    wall = BoxClearance(boxes_array([Box(0.5, 0.0, 0.2, 1.0)]))        # x in [0.4, 0.6]
    x = np.array([[0.3, 0.0], [0.3, 0.3], [-0.5, 0.0]])
    into = np.array([[0.08, 0.0], [0.08, 0.02], [0.08, 0.0]])             # robots 0, 1 head into the wall
    new, held = obstacle_shield(x, x + into, into, wall, 0.05, 1 / 64)
    assert np.all(wall.segment(x, new) >= 0.05 - 1e-12)
    np.testing.assert_allclose(new[2], x[2] + into[2])                  # far from it: untouched
    assert new[1, 1] > x[1, 1] + 0.015 and abs(new[1, 0] - x[1, 0]) < 1e-3   # slid along the wall
    np.testing.assert_allclose(new[0], x[0], atol=1e-12)                # straight into it: no way on
    assert held == 0                                                     # (a zero slide is not a hold)
    unsafe, _ = obstacle_shield(x, x + into, into, OPEN, 0.05, 1 / 64)
    np.testing.assert_allclose(unsafe, x + into)                         # no obstacle: the step stands


def test_pair_shield_holds_the_lower_priority_robot_of_a_crossing_pair():
    x = np.array([[-0.1, 0.0], [0.0, -0.1]])
    new = np.array([[0.1, 0.0], [0.0, 0.1]])                            # they would meet at the origin
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    out, held = pair_shield(x, new, np.array([0, 1]), d, 0.1)
    assert held == 1 and np.all(out[1] == x[1]) and np.all(out[0] == new[0])
    out, _ = pair_shield(x, new, np.array([1, 0]), d, 0.1)
    assert np.all(out[0] == x[0])                                        # the other priority: the other waits


def test_validator_closed_form_agrees_with_the_shield_on_random_segments():
    rng = np.random.default_rng(0)
    a0, a1 = rng.uniform(-1, 1, (2, 500, 2, 2))
    a1 = a0 + 0.2 * (a1 - a0)
    shield = linear_min_distance(a0[:, 0] - a0[:, 1], a1[:, 0] - a1[:, 1])
    judge = closest_approach(a0[:, 0] - a0[:, 1], a1[:, 0] - a1[:, 1])
    np.testing.assert_allclose(judge, shield, atol=1e-12)
    d0 = np.linalg.norm(a0[:, :, None] - a0[:, None], axis=-1)
    idx = pair_candidates(d0, a0, a1, 0.3)
    np.testing.assert_allclose(pair_min_distance(a0, a1, idx), closest_approach(
        a0[idx[0], idx[1]] - a0[idx[0], idx[2]], a1[idx[0], idx[1]] - a1[idx[0], idx[2]]), atol=1e-12)
    # a crossing between waypoints, and a pair that only moves apart (minimum at the start)
    assert closest_approach(np.array([-0.2, 0.1]), np.array([0.2, -0.1])) == pytest.approx(0.0, abs=1e-12)
    assert closest_approach(np.array([0.3, 0.0]), np.array([0.5, 0.0])) == pytest.approx(0.3)


def _gaussian_sampler(cfg, starts_sink=np.array([0.3, 0.0]), shape=(32, 32)):
    sigma = np.array([0.05, 0.2])
    score = (-(cell_centres(shape)[None] - starts_sink) / sigma[:, None, None, None] ** 2)[:, None]
    return LangevinSampler(score, sigma, np.zeros(2, int), cfg, RobotConfig(), OPEN)


def test_step_with_every_heuristic_off_is_equation_3():
    """trust region, pursuit, swirl, shields and retreat off, yield 1/2: x + 0.5 alpha^2 s - gain grad
    c_int + noise, with the same draws as langevin_noise."""
    cfg = SamplerConfig(trust_region=False, pursuit=0.0, swirl=0.0, yield_weight=0.5, obstacle_shield=False,
                        pair_shield=False, retreat_steps=0, barrier_gain=0.003)
    sampler = _gaussian_sampler(cfg)
    x = np.array([[-0.3, 0.1], [-0.25, 0.12]])
    state = sampler.state_at(x)
    out = sampler.step(state, 1, np.random.default_rng(5))
    alpha = cfg.step_scale * 0.2
    s = -(x - [0.3, 0.0]) / 0.2 ** 2             # the field is linear: its bilinear read-out is exact
    push, _ = interaction_displacement(x, priority_rank(state.arrived), sampler.d_margin, 0.003, 0.5, 0.0)
    noise = langevin_noise(alpha, cfg, state.arrived, np.random.default_rng(5))
    np.testing.assert_allclose(out.state.x, x + 0.5 * alpha ** 2 * s + push + noise, atol=1e-12)
    assert out.held == 0


def test_switching_a_shield_off_lets_the_validator_see_the_collision():
    """Two robots swapping places head-on: with the pair shield they never come within d_safe; without
    it (and without guidance) they pass through each other."""
    from lhd.planning.sampler import annealed_langevin
    sigma = np.array([0.05, 0.2])
    goals = np.array([[0.4, 0.0], [-0.4, 0.0]])
    c = cell_centres((32, 32))
    score = -(c[None, None] - goals[None, :, None, None]) / sigma[:, None, None, None, None] ** 2
    base = SamplerConfig(steps_per_level=40, settle_steps=0, barrier_gain=0.0, swirl=0.0, noise_scale=0.0)

    def closest(cfg):
        sampler = LangevinSampler(score, sigma, np.array([0, 1]), cfg, RobotConfig(), OPEN)
        s = annealed_langevin(sampler, goals[::-1], np.random.default_rng(0)).states
        return np.linalg.norm(s[:, 0] - s[:, 1], axis=-1).min()

    assert closest(base) >= RobotConfig().safe_distance
    assert closest(replace(base, pair_shield=False)) < 0.02


def test_schedule_walks_the_levels_down_then_settles_at_the_smallest():
    cfg = SamplerConfig(steps_per_level=2, settle_steps=3)
    assert level_schedule(3, cfg) == [2, 2, 1, 1, 0, 0, 0, 0, 0]


def test_without_annealing_each_robot_reads_the_smallest_level_its_heat_has_reached():
    """anneal_field=False: the drift reads level 0 unless its heat has not reached the robot
    (sigma^2 |s| below REACHED, where the solver's tail floors u), then the next level up."""
    from lhd.planning.sampler import REACHED
    sigma = np.array([0.05, 0.2, 0.5])
    score = np.zeros((3, 1, 16, 16, 2))
    score[1, ..., 0] = 1.0                     # level 1: a field along +x everywhere
    score[2, ..., 1] = 1.0                     # level 2: along +y
    score[0, :, :8, :, 0] = -30.0              # level 0 reaches only the top half (rows 0..7), along -x
    sampler = LangevinSampler(score, sigma, np.zeros(2, int), SamplerConfig(anneal_field=False), RobotConfig(), OPEN)
    x = np.array([[0.1, 0.5], [0.1, -0.5]])                 # top half, bottom half
    level, s = sampler.reached_field(sampler.state_at(x).readout)
    assert list(level) == [0, 1] and s[0, 0] < 0 < s[1, 0]
    assert 30.0 * 0.05 ** 2 > REACHED > 0.0
    out = sampler.step(sampler.state_at(x), 2, np.random.default_rng(0))   # at level 2 yet no robot goes +y
    assert out.state.x[0, 0] < x[0, 0] and out.state.x[1, 0] > x[1, 0]
    assert np.all(np.abs(out.state.x[:, 1] - x[:, 1]) < 0.01)
