import numpy as np
import pytest

from lhd.config import PlannerConfig, RobotConfig, SamplerConfig
from lhd.heat.oracle import OracleFieldProvider
from lhd.planning.heat_planner import HeatDiffusionPlanner
from lhd.planning.validation import connected_robots
from lhd.planning.interface import Problem, ProblemError, Task
from lhd.planning.problems import sample_case
from lhd.geometry.distance import linear_min_distance
from lhd.geometry.readout import bilinear
from lhd.planning.sampler import LangevinSampler, annealed_langevin, interaction_displacement, priority_rank
from lhd.planning.trajectory import resample_uniform, time_stamps
from lhd.planning.validation import obstacle_violations, pair_violations
from lhd.geometry.grid import cell_centres
from lhd.scenes.geometry import Box
from lhd.scenes.objects import ObjectInstance
from lhd.scenes.scene import benchmark_scene, make_scene


def test_bilinear_reads_x_and_y_the_right_way_round():
    c = cell_centres((16, 16))
    field = np.stack([2 * c[..., 0] + 0.5 * c[..., 1], -c[..., 1]], axis=-1)[None]   # linear in x, y
    p = np.array([[0.31, -0.42], [-0.7, 0.15]])
    out = bilinear(field, np.zeros(2, int), p)
    np.testing.assert_allclose(out, np.stack([2 * p[:, 0] + 0.5 * p[:, 1], -p[:, 1]], -1), atol=1e-12)


def test_barrier_pushes_apart_and_lower_priority_yields_more():
    x = np.array([[0.0, 0.0], [0.08, 0.0]])
    rank = priority_rank(np.array([False, False]))
    d, turn = interaction_displacement(x, rank, d_margin=0.13, gain=0.0025, yield_weight=0.3, swirl=0.0)
    assert np.all(turn == 0)
    assert d[0, 0] < 0 < d[1, 0]                       # apart along the line between them
    assert abs(d[1, 0]) > abs(d[0, 0])                  # robot 1 (lower priority) yields more
    np.testing.assert_allclose(abs(d[0, 0]) + abs(d[1, 0]), 2 * 0.0025 / 0.08)   # -grad log(d/d_margin)
    far = interaction_displacement(np.array([[0.0, 0.0], [0.2, 0.0]]), rank, 0.13, 0.0025, 0.3, 0.6)
    assert np.all(far[0] == 0) and np.all(far[1] == 0)
    push, turn = interaction_displacement(x, rank, 0.13, 0.0025, 0.5, 1.0)
    assert turn[0, 1] * turn[1, 1] < 0                 # tangential parts opposite: they circle
    np.testing.assert_allclose((push * turn).sum(axis=1), 0, atol=1e-15)


def test_arrived_robots_have_lowest_priority():
    assert list(priority_rank(np.array([True, False, False, True]))) == [2, 0, 1, 3]


def test_segment_pair_distance_sees_a_crossing_between_waypoints():
    a0 = np.array([[-0.1, 0.0], [0.0, -0.1]])
    a1 = np.array([[0.1, 0.0], [0.0, 0.1]])
    d = linear_min_distance(a0[0] - a0[1], a1[0] - a1[1])       # the shield's pair distance
    assert d == pytest.approx(0.0)                     # both pass the origin at mid-step
    assert np.linalg.norm(a0[0] - a0[1]) > 0.1 and np.linalg.norm(a1[0] - a1[1]) > 0.1


def test_validation_catches_collisions_along_segments():
    scene = make_scene([Box(0.0, 0.0, 0.2, 0.2)])
    t = np.array([0.0, 1.0])
    through = np.array([[[-0.5, 0.0]], [[0.5, 0.0]]])          # passes through the box
    assert obstacle_violations(scene, through, t, 0.05)[0]
    beside = np.array([[[-0.5, 0.3]], [[0.5, 0.3]]])
    assert not obstacle_violations(scene, beside, t, 0.05)[0]
    pair = np.array([[[-0.2, 0.5], [0.2, 0.5]], [[0.2, 0.5], [-0.2, 0.5]]])   # swap places
    reasons = pair_violations(pair, t, 0.1)
    assert reasons[0] and reasons[1]


def test_time_stamps_respect_max_speed_and_share_one_clock():
    states = np.array([[[0, 0], [1, 1]], [[0.1, 0], [1, 1.05]], [[0.1, 0], [1, 1.05]], [[0.2, 0], [1, 1.1]]], float)
    t, s = time_stamps(states, max_speed=0.5)
    assert len(t) == 3                                          # the standing-still step is dropped
    speeds = np.linalg.norm(np.diff(s, axis=0), axis=-1) / np.diff(t)[:, None]
    assert speeds.max() == pytest.approx(0.5)
    tu, su = resample_uniform(t, s, 0.05)
    np.testing.assert_allclose(su[-1], s[-1])


@pytest.mark.parametrize("family", ["drop_region", "conveyor", "room", "shelf"])
def test_oracle_planner_succeeds_on_every_family(family):
    planner = HeatDiffusionPlanner()
    for case in range(2):
        problem = sample_case(family, 3 * case + 1, 6, case)
        plan = planner.plan(problem, seed=case)
        assert plan.success, [r.reasons for r in plan.robots]
        for r, g in zip(plan.robots, problem.scene.objects):
            assert r.waypoints[0, 1:] == pytest.approx(problem.starts[r.robot])
            assert np.linalg.norm(r.waypoints[-1, 1:] - np.array(r.goal)) <= 0.05


def test_planner_is_deterministic_for_a_seed():
    problem = sample_case("room", 2, 4, 0)
    planner = HeatDiffusionPlanner(config=PlannerConfig().with_coordination("langevin"))   # the seed drives its noise
    a, b = planner.plan(problem, seed=3), planner.plan(problem, seed=3)
    c = planner.plan(problem, seed=4)
    np.testing.assert_array_equal(a.positions(), b.positions())
    assert a.positions().shape != c.positions().shape or not np.array_equal(a.positions(), c.positions())


def test_robot_goes_to_the_reachable_instance():
    walls = [Box(0.55, 0.35, 0.5, 0.06), Box(0.55, 0.85, 0.5, 0.06), Box(0.33, 0.6, 0.06, 0.56), Box(0.77, 0.6, 0.06, 0.56)]
    objects = (ObjectInstance("apple", 0.55, 0.6), ObjectInstance("apple", -0.6, -0.5),   # first one sealed
               ObjectInstance("pear", -0.5, 0.5))
    scene = make_scene(walls, objects=objects)
    # robot 0 starts next to the sealed apple: the nearer instance by straight line
    problem = Problem.from_instructions(scene, [[0.55, 0.1], [0.0, -0.6]], ["go to the apple", "reach the pear"])
    plan = HeatDiffusionPlanner().plan(problem)
    assert plan.success, [r.reasons for r in plan.robots]
    assert plan.robots[0].goal == pytest.approx((-0.6, -0.5))


def test_goal_coordinates_and_unknown_objects():
    scene = benchmark_scene("room", 0)
    planner = HeatDiffusionPlanner()
    plan = planner.plan(Problem.from_goals(scene, [[-0.6, 0.6]], [[0.6, 0.6]]))
    assert plan.success and plan.robots[0].goal == pytest.approx((0.6, 0.6))
    with pytest.raises(ProblemError, match="not in the scene"):
        planner.plan(Problem.from_instructions(make_scene([]), [[0, 0]], ["go to the apple"]))


@pytest.mark.parametrize("starts,match", [
    ([[0.0, 0.0]], "inside an obstacle"),                  # the room's wall crossing
    ([[1.5, 0.0]], "outside the workspace"),
    ([[-0.6, 0.6], [-0.55, 0.6]], "closer than d_safe"),
])
def test_bad_starts_are_rejected(starts, match):
    scene = benchmark_scene("room", 0)
    problem = Problem.from_goals(scene, starts, [[0.6, 0.6]] * len(starts))
    with pytest.raises(ProblemError, match=match):
        HeatDiffusionPlanner().plan(problem)


def test_task_needs_exactly_one_target():
    with pytest.raises(ProblemError):
        Task()
    with pytest.raises(ProblemError):
        Task(instruction="go to the apple", goal=(0.0, 0.0))


def test_fields_are_cached_per_scene_and_instruction():
    provider = OracleFieldProvider()
    scene = benchmark_scene("shelf", 1)
    tasks = [Task(instruction="go to the apple"), Task(instruction="head over to the apple"), Task(instruction="go to the pear")]
    f = provider.fields(scene, tasks)
    assert f.score.shape[1] == 2 and list(f.target_of_robot) == [0, 0, 1]
    assert len(provider._cache) == 2
    g = provider.fields(scene, tasks[:1])
    np.testing.assert_array_equal(g.score[:, 0], f.score[:, 0])
    assert len(provider._cache) == 2


def test_larger_radius_closes_doors():
    scene = benchmark_scene("room", 0)                      # doors 0.28 wide
    cfg = PlannerConfig(robot=RobotConfig(radius=0.16, heat_margin=0.0))
    problem = Problem.from_goals(scene, [[-0.6, 0.6]], [[0.6, -0.6]])
    import re
    with pytest.raises(ProblemError, match="cannot reach its goal") as e:
        HeatDiffusionPlanner(config=cfg).plan(problem)
    width, r_max = map(float, re.search(r"narrows to ([\d.]+) m .* below ([\d.]+) m would pass", str(e.value)).groups())
    assert 0.28 * 9 - 2 * 2 / 64 * 9 <= width <= 0.28 * 9 and r_max == pytest.approx(width / 2, abs=0.01)
    # the radius it names passes: the same robot a little smaller reaches the goal
    smaller = PlannerConfig(robot=RobotConfig(radius=0.95 * r_max / 9, heat_margin=0.0))
    assert HeatDiffusionPlanner(config=smaller).plan(problem).success


def test_impossible_settings_are_rejected():
    from lhd.config import ConfigError
    with pytest.raises(ConfigError):
        PlannerConfig(sampler=SamplerConfig(max_step=-1)).validate()
    with pytest.raises(ConfigError):
        PlannerConfig(robot=RobotConfig(radius=0)).validate()


def test_plans_on_a_128_grid():
    problem = sample_case("shelf", 5, 3, 0, resolution=128)
    assert problem.scene.shape == (128, 128)
    plan = HeatDiffusionPlanner().plan(problem, seed=0)
    assert plan.success, [r.reasons for r in plan.robots]


def test_benchmark_cases_are_the_same_in_every_process():
    import os
    import subprocess
    import sys
    code = ("from lhd.planning.problems import sample_case; "
            "p = sample_case('room', 4, 3, 2); print(p.starts.round(6).tolist(), [t.label for t in p.tasks])")
    outs = {subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=300,
                           env={**os.environ, "PYTHONHASHSEED": seed}).stdout for seed in ("1", "2")}
    assert len(outs) == 1


def test_source_sets_with_the_same_coordinates_in_other_pairs_are_different_fields():
    from lhd.fields import source_key
    a, b = np.array([[0.5, -0.5], [-0.5, 0.5]]), np.array([[0.5, 0.5], [-0.5, -0.5]])
    assert source_key(a) != source_key(b)
    assert source_key(a) == source_key(a[::-1])
    provider = OracleFieldProvider()
    sa, _ = provider.solve_sources(make_scene([]), [a])
    sb, _ = provider.solve_sources(make_scene([]), [b])
    assert not np.allclose(sa, sb)


def test_deadlock_retreat_backs_the_lower_priority_robot_away():
    from lhd.planning.sampler import deadlock_retreat
    x = np.array([[0.0, 0.0], [0.1, 0.0], [0.5, 0.5]])
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    arrived = np.array([False, False, False])
    rank = np.array([0, 1, 2])
    stall, retreat = np.array([9, 9, 30]), np.zeros(3, dtype=int)
    # all stand still: robots 0 and 1 reach 10 steps face to face; robot 1 (lower priority) backs away
    stall, retreat = deadlock_retreat(x, x.copy(), arrived, rank, d, 0.135, stall, retreat, 10, 15)
    assert retreat.tolist() == [0, 15, 0] and stall[:2].tolist() == [0, 0]
    assert stall[2] == 31                                  # alone: no partner to yield to, it just waits
    # a robot that moves, or has arrived, is not stalled; retreat counts down
    new = x.copy()
    new[0] += 0.01
    stall, retreat = deadlock_retreat(x, new, np.array([False, False, True]), rank, d, 0.135, stall, retreat, 10, 15)
    assert stall.tolist() == [0, 1, 0] and retreat.tolist() == [0, 14, 0]


def test_two_robots_pass_each_other_through_a_one_robot_door():
    """Head-on in a door one robot wide, each field straight through it: without the retreat
    they stand face to face in the door for good; with it robot 1 (lower priority) backs out
    and robot 0 gets through to its goal."""
    from dataclasses import replace
    from lhd.geometry.clearance import BoxClearance
    from lhd.scenes.geometry import boxes_array
    walls = BoxClearance(boxes_array([Box(0.0, 0.54, 0.2, 0.92), Box(0.0, -0.54, 0.2, 0.92)]))   # a door |y| < 0.08

    sigma = np.array([0.02, 0.05])
    goals = np.array([[0.6, 0.0], [-0.6, 0.0]])                     # robot 0 to +x, robot 1 to -x
    c = cell_centres((32, 32))
    score = -(c[None, None] - goals[None, :, None, None]) / sigma[:, None, None, None, None] ** 2
    starts = np.array([[-0.4, 0.0], [0.4, 0.0]])
    cfg = SamplerConfig(steps_per_level=100, settle_steps=0)

    def run(cfg):
        sampler = LangevinSampler(score, sigma, np.array([0, 1]), cfg, RobotConfig(), walls)
        return annealed_langevin(sampler, starts, np.random.default_rng(0)).states[-1]

    end = run(cfg)
    assert np.linalg.norm(end[0] - goals[0]) < 0.05, end
    stuck = run(replace(cfg, retreat_steps=0))
    assert np.abs(stuck[:, 0]).max() < 0.2, stuck


def _one_robot_to_a_sink(shape, sink):
    """run(start, cfg, region=None) -> SampleResult of one robot on Gaussian fields (sigma 0.02, 0.05)
    toward `sink` in open space (H, W = shape)."""
    from lhd.geometry.clearance import BoxClearance
    sigma = np.array([0.02, 0.05])
    score = (-(cell_centres(shape)[None] - sink) / sigma[:, None, None, None] ** 2)[:, None]

    def run(start, cfg, region=None):
        sampler = LangevinSampler(score, sigma, np.array([0]), cfg, RobotConfig(), BoxClearance(np.zeros((0, 4))),
                                  region)
        return annealed_langevin(sampler, np.array([start]), np.random.default_rng(0))
    return run


def test_arrival_needs_the_goal_region_when_the_provider_gives_one():
    """A robot standing at its field's minimum counts as arrived without goal regions, and with
    them only if the minimum lies in its target's region (a learned field's sink in a door is
    not a goal): outside it, it stays a travelling robot, with a travelling robot's priority."""
    sink = np.array([0.3, 0.0])
    run = _one_robot_to_a_sink((32, 32), sink)
    cfg = SamplerConfig(steps_per_level=2, settle_steps=0)
    here = np.linalg.norm(cell_centres((32, 32)) - sink, axis=-1) < 0.1
    assert run(sink, cfg).arrived[0] and run(sink, cfg, here[None]).arrived[0]
    assert not run(sink, cfg, ~here[None]).arrived[0]


def test_settling_closes_in_on_the_goal_after_arrival():
    """A robot 0.02 from its field's minimum has arrived (arrive_tol 0.025); settling stops at
    once when settle_tol is as loose, and goes on until it is within settle_tol (0.01 by
    default) otherwise."""
    from dataclasses import replace
    sink = np.array([0.3, 0.0])
    run = _one_robot_to_a_sink((64, 64), sink)
    cfg = SamplerConfig(steps_per_level=1, noise_scale=0.0)
    loose, tight = run([0.28, 0.0], replace(cfg, settle_tol=0.025)).states, run([0.28, 0.0], cfg).states
    assert len(loose) == 3 and np.linalg.norm(loose[-1, 0] - sink) > 0.015
    assert np.linalg.norm(tight[-1, 0] - sink) < 0.0105 and len(tight) > len(loose)
    with pytest.raises(Exception, match="settle_tol"):
        SamplerConfig(settle_tol=-1.0).validate()


def test_connected_robots_tells_a_start_cut_off_from_its_goal():
    """A wall across the map: a robot whose apple lies on the other side is not connected; with a
    second apple on its own side it is (any reachable instance will do)."""
    wall = Box(0.0, 0.0, 2.0, 0.1)
    one = make_scene([wall], (64, 64), [ObjectInstance("apple", 0.5, 0.5), ObjectInstance("pear", -0.5, 0.5)])
    prob = Problem.from_instructions(one, [[0.0, -0.5], [0.0, 0.5]], ["go to the apple", "go to the pear"])
    assert list(connected_robots(prob)) == [False, True]
    two = make_scene([wall], (64, 64), [ObjectInstance("apple", 0.5, 0.5), ObjectInstance("apple", 0.5, -0.5),
                                        ObjectInstance("pear", -0.5, 0.5)])
    prob2 = Problem.from_instructions(two, prob.starts, ["go to the apple", "go to the pear"])
    assert connected_robots(prob2).all()


def test_a_pass_with_a_robot_not_arrived_is_run_again_and_the_better_pass_kept(monkeypatch):
    """restarts = 1: a second sampling pass (new noise from the same seeded stream) when the first
    leaves a robot not arrived; the pass with more robots arrived is the plan. Never a second pass
    after a full arrival, none with restarts = 0."""
    import lhd.planning.heat_planner as hp
    from lhd.planning.sampler import SampleResult
    prob = sample_case("room", 0, 2, 0)
    passes = []

    def fake(sampler, starts, rng):
        arrived = [np.array([False, False]), np.array([True, False])][min(len(passes), 1)]
        passes.append(rng)
        states = np.stack([starts, starts + 0.01 * (len(passes))])
        return SampleResult(states, np.array([0]), arrived, 0)

    monkeypatch.setattr(hp, "annealed_langevin", fake)
    langevin = PlannerConfig().with_coordination("langevin")
    plan = HeatDiffusionPlanner(config=langevin).plan(prob, seed=3)
    assert len(passes) == 2 and plan.info["sampling_passes"] == 2
    np.testing.assert_allclose(plan.robots[0].waypoints[-1, 1:], prob.starts[0] + 0.02)   # the second pass
    passes.clear()
    HeatDiffusionPlanner(config=PlannerConfig(sampler=SamplerConfig(restarts=0)).with_coordination("langevin")).plan(prob, seed=3)
    assert len(passes) == 1
    passes.clear()                              # teams above restart_max_robots: one pass
    HeatDiffusionPlanner(config=PlannerConfig(sampler=SamplerConfig(restart_max_robots=1)).with_coordination("langevin")).plan(prob, seed=3)
    assert len(passes) == 1
    passes.clear()
    monkeypatch.setattr(hp, "annealed_langevin", lambda sampler, starts, rng: passes.append(rng) or SampleResult(
        np.stack([starts, starts]), np.array([0]), np.array([True, True]), 0))
    HeatDiffusionPlanner(config=langevin).plan(prob, seed=3)
    assert len(passes) == 1                     # every robot arrived: no second pass


def test_an_image_read_as_wall_everywhere_is_a_failed_plan_not_a_crash():
    """A provider whose obstacle map covers every cell (a network that never saw a dark picture reads one
    so: Table IV's w/o Aug. checkpoint) leaves the coordination grid no free cell: each robot is reported
    short of its goal, where the nearest-free-cell look-up once raised on an empty grid."""
    from dataclasses import replace as _replace
    from lhd.fields import ProviderCapabilities
    from lhd.planning.interface import RobotStatus

    class WallEverywhere(OracleFieldProvider):
        name = "wall-everywhere"
        capabilities = ProviderCapabilities(exact_obstacles=False, estimated_obstacles=True, goal_regions=False,
                                            reachability=False, timings=False, warm_up=False)

        def fields(self, scene, tasks, levels=None):
            f = super().fields(scene, tasks, levels)
            return _replace(f, obstacles=np.ones(f.shape, bool), reachable=None, insulated=None)

    from lhd.config import CoordinationConfig
    problem = sample_case("drop_region", 0, 3, 0)
    alone = PlannerConfig(coordination=CoordinationConfig(fallback=False))
    plan = HeatDiffusionPlanner(WallEverywhere(), alone).plan(problem, seed=0)
    assert not plan.success and plan.info["free_cells"] == 0
    assert [r.status for r in plan.robots] == [RobotStatus.GOAL_NOT_REACHED] * 3
    with_fallback = HeatDiffusionPlanner(WallEverywhere()).plan(problem, seed=0)     # the sampler still runs
    assert with_fallback.info["fallback"]["prioritised_planned"] == 0 and "langevin_arrived" in with_fallback.info["fallback"]
