"""Prioritised coordination on the robots' fields: the grid, the potential, the conflict rule, the
shortcuts, and whole plans judged by the validator."""
from dataclasses import replace

import numpy as np
import pytest

from lhd.config import CoordinationConfig, PlannerConfig, RobotConfig
from lhd.coordination.grid import MOVES, coordination_grid
from lhd.coordination.potential import move_prices, navigation_potential
from lhd.coordination.slots import arrival_slots, off_region
from lhd.coordination.smoothing import shortcut
from lhd.coordination.spacetime import UNBOUNDED, Reservations, safe_interval_astar, safe_intervals, space_time_astar
from lhd.evaluation.metrics import path_lengths
from lhd.planning.heat_planner import HeatDiffusionPlanner
from lhd.planning.interface import Problem
from lhd.planning.problems import sample_case
from lhd.planning.trajectory import Trajectory
from lhd.planning.validation import closest_approach, validate_plan
from lhd.scenes.geometry import Box
from lhd.scenes.objects import ObjectInstance
from lhd.scenes.scene import make_scene

# a generous time budget: the orderings tried then depend on the restarts only, not on the machine's load
PRIORITISED = replace(PlannerConfig(), coordination=CoordinationConfig(method="prioritised", budget_s=120.0))
WALL = make_scene([Box(0.0, 0.0, 0.1, 0.8)], (64, 64), (ObjectInstance("apple", 0.6, 0.0),))


def test_no_move_of_the_grid_comes_closer_than_r_to_an_obstacle():
    grid = coordination_grid((32, 32), WALL.exact_clearance, 0.05)
    a = np.repeat(np.arange(len(grid.centres)), len(MOVES))
    b = grid.neighbours.ravel()
    a, b = a[b >= 0], b[b >= 0]
    assert len(a) > 1000
    assert WALL.exact_clearance.segment(grid.centres[a], grid.centres[b]).min() >= 0.05
    in_band = (np.abs(grid.centres[:, 0]) < 0.099) & (np.abs(grid.centres[:, 1]) < 0.4)   # within r of the wall
    assert in_band.sum() > 10 and not grid.free[in_band].any()


def test_potential_without_field_weight_is_the_grid_distance_and_the_field_prices_moves():
    empty = make_scene([], (64, 64), ())
    grid = coordination_grid((16, 16), empty.exact_clearance, 0.05)
    flat = np.zeros((len(grid.centres), 2))
    h = navigation_potential(move_prices(grid, flat, 0.0), grid.cell_of(np.array([[0.0625, 0.0625]])))
    c = grid.cell
    d = np.abs(grid.centres - grid.centres[grid.cell_of(np.array([[0.0625, 0.0625]]))[0]]) / c
    octile = (np.maximum(d[:, 0], d[:, 1]) + (np.sqrt(2) - 1) * np.minimum(d[:, 0], d[:, 1])) * c
    assert np.allclose(h, octile)
    east = np.tile([1.0, 0.0], (len(grid.centres), 1))
    prices = move_prices(grid, east, 0.5)
    i = grid.cell_of(np.array([[0.0, 0.0]]))[0]
    right, left = grid.neighbours[i, 4], grid.neighbours[i, 3]
    assert prices[i, right] == pytest.approx(c) and prices[i, left] == pytest.approx(2 * c)


def test_a_move_outside_every_soft_disc_never_comes_closer_than_d_safe():
    rng = np.random.default_rng(0)
    empty = make_scene([], (64, 64), ())
    grid = coordination_grid((32, 32), empty.exact_clearance, 0.05)
    step = float(grid.lengths.max())
    res = Reservations(grid, 0.1, step)
    other = np.cumsum(np.vstack([[[0.0, 0.0]], rng.uniform(-1, 1, (40, 2)) * step / np.sqrt(2)]), axis=0)
    res.add(other)
    checked = 0
    for t in range(39):
        for _ in range(50):
            a = other[t] + rng.uniform(-0.2, 0.2, 2)
            b = a + rng.uniform(-1, 1, 2) * step / np.sqrt(2)
            ca, cb = grid.cell_of(np.stack([a, b]))
            a, b = grid.centres[ca], grid.centres[cb]
            if np.abs(np.array(np.divmod(ca, 32)) - np.array(np.divmod(cb, 32))).max() > 1:
                continue
            if not res.soft_at(t)[ca] and not res.soft_at(t + 1)[cb]:
                checked += 1
                assert closest_approach(a - other[t], b - other[t + 1]) >= 0.1
            assert res.moves_ok(a, b[None], t)[0] == (closest_approach(a - other[t], b - other[t + 1]) >= 0.1)
    assert checked > 100


SEARCHES = pytest.mark.parametrize("search", [space_time_astar, safe_interval_astar], ids=["astar", "sipp"])


def test_safe_intervals_are_the_runs_a_robot_can_wait_through():
    hard = np.array([0, 0, 1, 0, 0, 0, 0, 0], bool)
    still = np.array([0, 0, 0, 0, 1, 0, 0, 0], bool)       # standing over step 4 -> 5 meets a passing robot
    assert safe_intervals(hard, still) == [(0, 1), (3, 4), (5, UNBOUNDED)]
    assert safe_intervals(np.array([0, 1], bool), np.zeros(2, bool)) == [(0, 0)]   # taken for good at the end


def test_the_plain_python_move_check_is_the_exact_one_among_many_robots():
    rng = np.random.default_rng(1)
    empty = make_scene([], (64, 64), ())
    grid = coordination_grid((32, 32), empty.exact_clearance, 0.05)
    step = float(grid.lengths.max())
    res = Reservations(grid, 0.102, step)
    for _ in range(6):
        walk = rng.integers(-1, 2, (30, 2)) * grid.cell
        walk[rng.random(30) < 0.3] = 0.0                    # some waits
        res.add(grid.centres[grid.cell_of(rng.uniform(-0.5, 0.5, (1, 2)))[0]] + np.cumsum(walk, axis=0))
    conflicts = 0
    for _ in range(3000):
        t = int(rng.integers(0, 35))
        a_cell = int(grid.cell_of(res.at(t)[rng.integers(6)] + rng.uniform(-0.15, 0.15, 2))[0])
        b_cell = int(rng.choice([c for c in grid.neighbours[a_cell] if c >= 0]))
        a, b = grid.centres[a_cell], grid.centres[b_cell]
        exact = bool(res.moves_ok(a, b[None], t)[0])
        conflicts += not exact
        assert res.move_ok(a_cell, b_cell, tuple(a), tuple(b), t) == exact
    assert conflicts > 300


@SEARCHES
def test_a_robot_waits_or_steps_aside_for_a_planned_one_crossing_its_way(search):
    empty = make_scene([], (64, 64), ())
    grid = coordination_grid((32, 32), empty.exact_clearance, 0.05)
    res = Reservations(grid, 0.102, float(grid.lengths.max()))
    crossing = np.column_stack([np.linspace(-0.3, 0.3, 15), np.zeros(15)])   # at x = 0 when the robot would be
    res.add(crossing)
    start, goal = np.array([0.0, -0.4]), np.array([0.0, 0.4])
    h = navigation_potential(move_prices(grid, np.zeros((len(grid.centres), 2)), 0.0), grid.cell_of(goal[None]))
    path, _ = search(grid, res, start, goal, h, 0.5 * grid.cell, 200, 20000)
    assert path is not None and np.allclose(path[0], start) and np.allclose(path[-1], goal)
    full = np.concatenate([crossing, np.repeat(crossing[-1:], max(0, len(path) - len(crossing)), 0)])[:len(path)]
    assert closest_approach(path[:-1] - full[:-1], path[1:] - full[1:]).min() >= 0.102 - 1e-9
    assert len(path) > 14                                  # longer than the straight 0.8 / 0.0625 cells: it gave way


@SEARCHES
def test_a_path_goes_round_the_start_of_a_robot_planned_later_when_that_is_cheap(search):
    empty = make_scene([], (64, 64), ())
    grid = coordination_grid((32, 32), empty.exact_clearance, 0.05)
    res = Reservations(grid, 0.102, float(grid.lengths.max()))
    start, goal, later = np.array([-0.5, 0.0]), np.array([0.5, 0.0]), np.array([0.0, 0.0])
    h = navigation_potential(move_prices(grid, np.zeros((len(grid.centres), 2)), 0.0), grid.cell_of(goal[None]))
    straight, _ = search(grid, res, start, goal, h, 0.5 * grid.cell, 200, 20000)
    assert np.linalg.norm(straight - later, axis=1).min() < 0.05             # without the penalty: straight over it
    penalty = np.where(np.linalg.norm(grid.centres - later, axis=1) < 0.102, 4 * grid.cell, 0.0)
    around, _ = search(grid, res, start, goal, h, 0.5 * grid.cell, 200, 20000, penalty=penalty)
    assert np.allclose(around[-1], goal) and np.linalg.norm(around - later, axis=1).min() >= 0.102 - 1e-9


def test_behind_a_robot_parked_in_a_corridor_sipp_waits_as_one_state():
    """A corridor one robot wide, a planned robot parked in it for 40 steps before it drives out east and
    up: the robot from the west must wait. Both searches find a conflict-free plan of about the same
    length; A* expands a state per cell and waited step, SIPP one per safe interval."""
    walls = [Box(0.0, 0.53, 1.0, 0.94), Box(0.0, -0.53, 1.0, 0.94)]     # the only way west to east: y in (-0.06, 0.06)
    scene = make_scene(walls, (64, 64), ())
    grid = coordination_grid((32, 32), scene.exact_clearance, 0.025)
    c, y = grid.cell, 0.03125
    east = np.column_stack([np.arange(0.03125, 0.8, c), np.full(13, y)])
    up = np.column_stack([np.full(9, east[-1, 0]), y + c * np.arange(1, 10)])
    blocker = np.concatenate([np.repeat(east[:1], 40, 0), east[1:], up])
    res = Reservations(grid, 0.07, float(grid.lengths.max()))
    res.add(blocker)
    start, goal = np.array([-0.78125, y]), np.array([0.78125, -0.53125])
    h = navigation_potential(move_prices(grid, np.zeros((len(grid.centres), 2)), 0.0), grid.cell_of(goal[None]))
    (a_path, a_used), (s_path, s_used) = (search(grid, res, start, goal, h, 0.5 * c, 300, 500000)
                                          for search in (space_time_astar, safe_interval_astar))
    for path in (a_path, s_path):
        assert path is not None and np.allclose(path[0], start) and np.allclose(path[-1], goal)
        other = np.concatenate([blocker, np.repeat(blocker[-1:], max(0, len(path) - len(blocker)), 0)])[:len(path)]
        assert closest_approach(path[:-1] - other[:-1], path[1:] - other[1:]).min() >= 0.07 - 1e-9
        assert len(path) > 50                              # it waited for the corridor to clear
    assert abs(len(s_path) - len(a_path)) <= 2
    assert s_used * 5 < a_used


def test_slots_are_d_safe_apart_within_the_packing_radius_and_off_obstacles():
    grid = coordination_grid((32, 32), WALL.exact_clearance, 0.051)
    centre = np.array([0.2, 0.0])                          # beside the wall: part of the lattice is blocked
    h = navigation_potential(move_prices(grid, np.zeros((len(grid.centres), 2)), 0.0), grid.cell_of(centre[None]))
    slots = arrival_slots(grid, WALL.exact_clearance, centre, 7, 0.1022, 0.125, 0.051, h)
    assert len(slots) >= 4
    d = np.linalg.norm(slots[:, None] - slots[None], axis=-1) + np.eye(len(slots))
    assert d.min() >= 0.1022 - 1e-9
    assert np.linalg.norm(slots - centre, axis=1).max() <= 0.125 + 1e-9
    assert WALL.exact_clearance.point(slots).min() >= 0.051
    assert np.allclose(slots[0], centre)


def test_slots_on_the_goal_map_come_before_those_off_it():
    """Three robots, one object: with a goal map that covers only the side of the object away from the
    ring slots picked without it, the two ring slots kept are on the map, the centre stays first."""
    from lhd.geometry.grid import cell_centres
    empty = make_scene([], (64, 64), ())
    grid = coordination_grid((32, 32), empty.exact_clearance, 0.051)
    centre = np.array([0.0, 0.0])
    h = navigation_potential(move_prices(grid, np.zeros((len(grid.centres), 2)), 0.0), grid.cell_of(centre[None]))
    plain = arrival_slots(grid, empty.exact_clearance, centre, 3, 0.1022, 0.125, 0.051, h)[:3]
    away = plain[1:].mean(axis=0) - centre
    region = (cell_centres((64, 64)) - centre) @ away < 0.0              # (64, 64): the far side only
    kept = arrival_slots(grid, empty.exact_clearance, centre, 3, 0.1022, 0.125, 0.051, h, region)[:3]
    assert len(plain) == len(kept) == 3 and np.allclose(plain[0], centre) and np.allclose(kept[0], centre)
    assert off_region(plain, centre, region).tolist() == [False, True, True]
    assert not off_region(kept, centre, region).any()
    assert (np.linalg.norm(kept[1:] - centre, axis=1) <= 0.125 + 1e-9).all()


def test_shortcuts_keep_every_clearance_and_never_lengthen_a_path():
    prob = sample_case("room", 2, 6, 0)
    plan = HeatDiffusionPlanner(config=PRIORITISED).plan(prob)
    raw = CoordinationConfig(method="prioritised", smooth=False, budget_s=120.0)
    plan_raw = HeatDiffusionPlanner(config=PlannerConfig(coordination=raw)).plan(prob)
    assert plan.success and plan_raw.success
    assert path_lengths(plan.positions()).sum() <= path_lengths(plan_raw.positions()).sum() + 1e-9
    smoothed = shortcut(plan_raw.positions(), prob.scene.exact_clearance, 0.051, 0.102)
    assert path_lengths(smoothed).sum() < path_lengths(plan_raw.positions()).sum()
    v = validate_plan(prob, Trajectory.from_states(smoothed, 0.5), RobotConfig())
    assert all(r.success for r in v.robots)


@pytest.mark.parametrize("family", ["drop_region", "conveyor", "room", "shelf"])
def test_prioritised_plans_nine_robots_on_every_family(family):
    prob = sample_case(family, 5, 9, 1)
    plan = HeatDiffusionPlanner(config=PRIORITISED).plan(prob)
    assert plan.success, [r.reasons for r in plan.robots if not r.success]
    assert plan.info["coordination"] == "prioritised" and plan.info["orderings"] >= 1


def test_six_robots_on_three_objects_each_end_at_its_own_slot():
    objs = (ObjectInstance("apple", 0.6, 0.5), ObjectInstance("pear", 0.6, -0.5), ObjectInstance("mug", -0.6, 0.0))
    scene = make_scene([Box(0.0, 0.0, 0.1, 0.6)], (64, 64), objs)
    starts = [[-0.7, 0.7], [-0.7, -0.7], [0.2, 0.8], [0.2, -0.8], [-0.3, 0.4], [-0.3, -0.4]]
    texts = ["go to the apple", "go to the apple", "go to the pear", "go to the pear", "go to the mug",
             "go to the mug"]
    plan = HeatDiffusionPlanner(config=PRIORITISED).plan(Problem.from_instructions(scene, starts, texts))
    assert plan.success, [r.reasons for r in plan.robots]
    ends = plan.positions()[-1]
    assert (np.linalg.norm(ends[:, None] - ends[None], axis=-1) + np.eye(6)).min() >= 0.1
    moved_after = [np.linalg.norm(np.diff(plan.positions()[:, i], axis=0), axis=1) for i in range(6)]
    assert all((m[np.flatnonzero(m > 0)[-1] + 1:] == 0).all() for m in moved_after)   # parked robots stay still


def test_two_robots_swap_through_one_door():
    boxes = [Box(0.0, 0.55, 0.05, 0.9), Box(0.0, -0.55, 0.05, 0.9)]      # a wall with a 0.2 door at y = 0
    scene = make_scene(boxes, (64, 64), ())
    prob = Problem.from_goals(scene, [[-0.5, 0.0], [0.5, 0.0]], [[0.5, 0.0], [-0.5, 0.0]])
    plan = HeatDiffusionPlanner(config=PRIORITISED).plan(prob)
    assert plan.success, [r.reasons for r in plan.robots]


def test_the_learned_field_plans_from_the_image_alone():
    from lhd.planning.learned import LearnedFieldProvider
    prob = sample_case("drop_region", 3, 6, 0)
    plan = HeatDiffusionPlanner(LearnedFieldProvider(), PRIORITISED).plan(prob)
    assert plan.success, [r.reasons for r in plan.robots if not r.success]
    assert plan.info["field"] == "learned"


def test_the_coordination_setting_is_checked():
    from lhd.config import ConfigError
    with pytest.raises(ConfigError, match="coordination must be one of"):
        CoordinationConfig(method="pibt").validate()


def test_a_path_that_drives_over_a_still_robot_is_found_and_one_that_keeps_clear_is_not():
    from lhd.coordination.prioritised import passes_near
    path = np.column_stack([np.linspace(-0.5, 0.5, 11), np.zeros(11)])     # steps of 0.1 along y = 0
    assert passes_near(path, np.array([[0.05, 0.05]]), 0.1)                 # between two steps, 0.05 off
    assert not passes_near(path, np.array([[0.05, 0.11], [0.7, 0.0]]), 0.1)
    assert passes_near(path[:1], np.array([[-0.45, 0.0]]), 0.1)             # a robot that never moves


def test_a_shared_objects_robots_take_slots_off_the_other_robots_starts():
    """Three robots to one apple from its east, four robots bound for the mug starting on four of the six
    ring slots round the apple (the three eastern ones among them): the apple's robots take its centre
    and the two ring slots left free, not the eastern ones nearest them (each would wall a start in);
    and more slots than robots are offered, so that one passed over has a next."""
    from lhd.coordination.prioritised import robot_goals
    from lhd.planning.validation import task_groups
    cfg, robot = PRIORITISED.coordination, PRIORITISED.robot
    spacing = robot.safe_distance * cfg.slack * 1.001                        # the slots' lattice spacing
    ring = [spacing * 1.02 * np.array([np.cos(a), np.sin(a)]) for a in np.radians([0, 60, 120, 300])]
    scene = make_scene([], (64, 64), (ObjectInstance("apple", 0.0, 0.0), ObjectInstance("mug", -0.7, 0.7)))
    starts = [[0.7, -0.3], [0.7, 0.0], [0.7, 0.3]] + [p.tolist() for p in ring]
    prob = Problem.from_instructions(scene, starts, ["go to the apple"] * 3 + ["go to the mug"] * 4)
    planner = HeatDiffusionPlanner(config=PRIORITISED)
    fields = planner.provider.fields(scene, prob.tasks, 1)
    grid = coordination_grid((32, 32), scene.exact_clearance, planner.keep(0.0))
    goals = robot_goals(grid, fields, prob.starts, task_groups(prob), scene.exact_clearance, robot, cfg, 0.05, True)
    apple = goals.points[:3]
    assert np.allclose(np.sort(np.linalg.norm(apple, axis=1))[0], 0.0, atol=1e-9)       # the centre is taken
    assert (np.linalg.norm(apple[:, None] - np.array(ring)[None], axis=-1) >= spacing).all()
    assert (apple[:, 0] < 0.01).all()                                      # the free slots lie west
    h = navigation_potential(move_prices(grid, np.zeros((len(grid.centres), 2)), 0.0), grid.cell_of(np.zeros((1, 2))))
    found = arrival_slots(grid, scene.exact_clearance, np.zeros(2), 3, spacing, 0.125, 0.051, h)
    assert len(found) == 7                                                 # the centre and its whole ring


def test_a_robot_left_standing_behind_one_parked_in_a_door_is_repaired_by_its_neighbourhood():
    """Robot 0, planned first, parks in the only door; robot 1 must pass through it and has no plan
    around robot 0, so it stands at its start. The neighbourhood repair plans the two again in a random
    order until robot 1 goes first: both then reach their goals, and the team stays collision-free."""
    from lhd.coordination.prioritised import RobotGoals, TeamSearch, conflicts
    scene = make_scene([Box(0.0, 0.55, 0.05, 0.9), Box(0.0, -0.55, 0.05, 0.9)], (64, 64), ())
    cfg, robot = PRIORITISED.coordination, PRIORITISED.robot
    grid = coordination_grid((32, 32), scene.exact_clearance, robot.radius * cfg.slack)
    starts, ends = np.array([[-0.5, 0.5], [-0.5, -0.5]]), np.array([[0.0, 0.0], [0.5, 0.0]])
    prices = move_prices(grid, np.zeros((len(grid.centres), 2)), 0.0)
    cost = np.stack([navigation_potential(prices, grid.cell_of(g[None])) for g in ends])
    search = TeamSearch(grid, RobotGoals(ends, cost, np.zeros(2)), starts, cfg, robot.safe_distance * cfg.slack)
    paths = {1: starts[1][None]}
    parked = search.standing_at_starts({}, [1])
    paths[0] = search.plan_one(parked, 0, lambda t_max: 10 ** 5)
    assert paths[0] is not None and np.allclose(paths[0][-1], ends[0])
    parked.add(paths[0])
    assert search.plan_one(parked, 1, lambda t_max: 10 ** 5) is None      # walled in behind robot 0
    repaired, standing = search.neighbourhoods(paths, [1], float("inf"), np.random.default_rng(0))
    assert standing == []
    assert np.allclose(repaired[0][-1], ends[0]) and np.allclose(repaired[1][-1], ends[1])
    assert not conflicts(repaired[0], repaired[1][None], search.d_hard).any()


@pytest.mark.parametrize("boxes", [150, 40])    # culled by numpy first, and not
def test_the_one_segment_clearance_check_decides_as_the_full_one_on_a_map_of_many_boxes(boxes):
    """segment_keeps (only the boxes near the segment, in plain Python) against segment >= radius (every
    box, numpy) on 400 random segments over a grid map of unit boxes, exact and estimated clearances alike."""
    from lhd.geometry.clearance import CULL_IN_NUMPY, BoxClearance, GridClearance
    assert (boxes > CULL_IN_NUMPY) == (boxes == 150)
    rng = np.random.default_rng(3)
    cells = rng.choice(32 * 32, boxes, replace=False)
    lo = np.stack([cells % 32, cells // 32], axis=1) / 16.0 - 1.0
    exact = BoxClearance(np.concatenate([lo, lo + 1 / 16.0], axis=1))
    grid = GridClearance(rng.random((32, 32)) < 0.15)
    agree, near = 0, 0
    for _ in range(400):
        p, q = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2) * rng.uniform(0.02, 1.0)
        radius = float(rng.uniform(0.0, 0.1))
        for clearance in (exact, grid):
            full = float(clearance.segment(p[None], q[None])[0])
            agree += clearance.segment_keeps(p, q, radius) == (full >= radius)
            near += abs(full - radius) < 0.02
    assert agree == 800 and near > 20                      # many decided within 0.02 of the radius


def test_a_goal_sealed_in_a_pocket_without_free_cells_is_joined_to_no_cell_and_gets_no_plan():
    """A goal inside a closed ring of walls too small for a free cell: its nearest free cell lies outside,
    and the straight leg from there would cross the wall. legs() offers no cell, joined() is False, both
    searches find no plan (before: a plan whose last leg went through the wall); a goal in the open
    joins its cells and gets a plan."""
    walls = [Box(0.4, 0.35, 0.12, 0.02), Box(0.4, 0.45, 0.12, 0.02), Box(0.35, 0.4, 0.02, 0.12), Box(0.45, 0.4, 0.02, 0.12)]
    scene = make_scene(walls, (64, 64), ())
    grid = coordination_grid((32, 32), scene.exact_clearance, 0.05)
    sealed, open_ = np.array([0.4, 0.4]), np.array([-0.5, -0.5])
    inside = (np.abs(grid.centres - sealed) < 0.04).all(axis=1)
    assert inside.any() and not grid.free[inside].any()         # no free cell in the pocket
    assert grid.legs(sealed) == [] and list(grid.joined(np.stack([sealed, open_]))) == [False, True]
    start = np.array([0.0, 0.0])
    flat = np.zeros((len(grid.centres), 2))
    for goal, planned in ((sealed, False), (open_, True)):
        cost = navigation_potential(move_prices(grid, flat, 0.0), grid.cell_of(goal[None]))
        for search in (safe_interval_astar, space_time_astar):
            path, _ = search(grid, Reservations(grid, 0.1, float(grid.lengths.max())), start, goal, cost, 0.03,
                             200, 10 ** 5)
            assert (path is not None) == planned
            if planned:
                assert np.allclose(path[-1], goal)
                assert scene.exact_clearance.segment(path[:-1], path[1:]).min() >= 0.05 - 1e-9
