"""The planning grid, the disc conflict, the focal CBS stand-in and the eecbs planner on it."""
from __future__ import annotations

import numpy as np
import pytest

from lhd.baselines.eecbs import EECBSPlanner
from lhd.baselines.grid import PlanningGrid, pair_conflict, paths_to_states, planning_grid
from lhd.baselines.mapf import (Constraints, FocalCBS, MAPFFailure, conflict_table, disc_offsets, first_conflict,
                               focal_astar, grid_moves)
from lhd.planning.interface import Problem, RobotStatus
from lhd.scenes.geometry import Box
from lhd.scenes.scene import make_scene

R, D_SAFE = 0.05, 0.1


def wall_scene(door: float = 0.3):
    """A vertical wall at x = 0 with one door of the given width centred at y = 0."""
    half = (2.0 - door) / 2
    boxes = (Box(0.0, 1.0 - half / 2, 0.1, half), Box(0.0, -1.0 + half / 2, 0.1, half))
    return make_scene(boxes, (64, 64), (), "wall")


def test_grid_cells_are_free_exactly_where_a_robot_centre_keeps_r():
    scene = wall_scene()
    grid = planning_grid(scene, R)
    rc = np.argwhere(~grid.blocked)
    assert (scene.clearance(grid.centre(rc)) >= R).all()
    blocked = np.argwhere(grid.blocked)
    assert (scene.clearance(grid.centre(blocked)) < R).mean() > 0.95
    for r, c in rc:                                    # every move between free cells is clear
        for nb in grid.neighbours((int(r), int(c))):
            a, b = grid.centre(np.array([[r, c]])), grid.centre(np.array([nb]))
            assert scene.exact_clearance.segment(a, b)[0] >= R
    assert not grid.blocked[15:17, 15:17].all()      # the door is open on the grid


def test_disc_conflicts_see_neighbouring_cells_that_point_conflicts_miss():
    grid = planning_grid(make_scene((), (64, 64), (), "empty"), R)
    c = lambda r, col: grid.centre(np.array([r, col]))
    assert pair_conflict(c(5, 5), c(5, 5), c(5, 6), c(5, 6), D_SAFE)           # side by side: 0.0625 apart
    assert pair_conflict(c(5, 5), c(5, 5), c(6, 6), c(6, 6), D_SAFE)           # diagonal: 0.088
    assert not pair_conflict(c(5, 5), c(5, 5), c(5, 7), c(5, 7), D_SAFE)       # two cells: 0.125
    assert pair_conflict(c(5, 5), c(5, 6), c(5, 6), c(6, 6), D_SAFE)           # following round a corner
    parallel = [[(5, k) for k in range(5, 10)], [(6, k) for k in range(5, 10)]]   # no vertex or swap conflict
    (t, i, j), n = first_conflict(grid, parallel, D_SAFE)
    assert (i, j) == (0, 1) and n == 1


def test_focal_cbs_swaps_two_robots_through_a_door_without_a_disc_conflict():
    scene = wall_scene(door=0.35)
    grid = planning_grid(scene, R)
    a, b = grid.cell_of(np.array([-0.5, 0.0])), grid.cell_of(np.array([0.5, 0.0]))
    paths = FocalCBS(grid, D_SAFE).solve([a, b], [b, a], deadline=float("inf"))
    assert paths[0][0] == a and paths[0][-1] == b and paths[1][-1] == a
    assert first_conflict(grid, paths, D_SAFE) == (None, 0)
    states = paths_to_states(grid, paths, np.array([[-0.5, 0.0], [0.5, 0.0]]), np.array([[0.5, 0.0], [-0.5, 0.0]]))
    assert states.shape[1:] == (2, 2) and np.allclose(states[0], [[-0.5, 0.0], [0.5, 0.0]])


def _low_level(grid, start, goal, others, cons=Constraints(), weight=1.2):
    table = conflict_table(others, disc_offsets(grid, D_SAFE))
    return focal_astar(grid_moves(grid), start, goal, cons, grid.distances_to(goal), table, weight, float("inf"))


def test_disc_offsets_are_the_cells_closer_than_d_safe():
    grid = planning_grid(make_scene((), (64, 64), (), "empty"), R)      # 0.0625 a cell: the 8 neighbours
    assert sorted(disc_offsets(grid, D_SAFE)) == [(dr, dc) for dr in (-1, 0, 1) for dc in (-1, 0, 1)]


def test_the_low_level_detours_round_a_parked_robot_within_its_bound():
    grid = planning_grid(make_scene((), (64, 64), (), "empty"), R)
    parked = [(5, 15)]
    path, bound = _low_level(grid, (5, 2), (5, 28), [parked])
    assert bound == 26 and path[0] == (5, 2) and path[-1] == (5, 28)
    assert 26 < len(path) - 1 <= 1.2 * bound                        # a detour, within w of the bound
    assert first_conflict(grid, [path, parked], D_SAFE) == (None, 0)
    straight, _ = _low_level(grid, (5, 2), (5, 28), [parked], weight=1.0)   # w = 1: shortest, through it
    assert len(straight) - 1 == 26 and first_conflict(grid, [straight, parked], D_SAFE)[1] == 1


def test_the_low_level_keeps_its_constraints():
    grid = planning_grid(make_scene((), (64, 64), (), "empty"), R)
    free, _ = _low_level(grid, (5, 2), (5, 8), [])
    assert free == [(5, k) for k in range(2, 9)]
    cons = Constraints().forbid_vertex((5, 5), 3).forbid_edge((5, 6), (5, 7), 5)
    path, _ = _low_level(grid, (5, 2), (5, 8), [], cons)
    assert path[3] != (5, 5) and (path[4], path[5]) != ((5, 6), (5, 7))
    late, _ = _low_level(grid, (5, 2), (5, 8), [], Constraints().forbid_vertex((5, 8), 10))
    assert len(late) - 1 > 10 and late[-1] == (5, 8)                 # not on its goal at step 10: parks after


def test_focal_cbs_gives_up_at_once_on_goal_cells_closer_than_d_safe():
    grid = planning_grid(make_scene((), (64, 64), (), "empty"), R)
    with pytest.raises(MAPFFailure, match="robots 0 and 1 are closer than d_safe"):
        FocalCBS(grid, D_SAFE).solve([(5, 2), (5, 9)], [(5, 5), (5, 6)], deadline=float("inf"))
    assert FocalCBS(grid, D_SAFE).solve([(5, 5), (5, 6)], [(5, 5), (5, 6)], deadline=float("inf")) == [[(5, 5)], [(5, 6)]]
    with pytest.raises(ValueError, match="at least 1"):
        FocalCBS(grid, D_SAFE, weight=0.9)


def test_where_the_search_is_cut_short_prioritised_planning_keeps_discs_apart():
    grid = planning_grid(make_scene((), (64, 64), (), "empty"), R)
    starts, goals = [(10, 2), (2, 10), (10, 18)], [(10, 18), (18, 10), (10, 2)]    # a cross and a head-on pair
    search = FocalCBS(grid, D_SAFE, search_seconds=0.0)                           # ECBS gets no time
    paths = search.solve(starts, goals, deadline=float("inf"))
    assert search.solved_by == "prioritised"
    assert [p[0] for p in paths] == starts and [p[-1] for p in paths] == goals
    assert first_conflict(grid, paths, D_SAFE) == (None, 0)
    ecbs = FocalCBS(grid, D_SAFE)
    assert first_conflict(grid, ecbs.solve(starts, goals, deadline=float("inf")), D_SAFE) == (None, 0)
    assert ecbs.solved_by == "ecbs"


def test_a_swap_in_a_one_cell_corridor_fails_after_every_order_instead_of_looping():
    blocked = np.ones((32, 32), bool)
    blocked[10, 1:12] = False                                                     # one cell wide
    grid = PlanningGrid(blocked)
    with pytest.raises(MAPFFailure, match="node limit 50 reached; then prioritised planning found no plan in 2 orders"):
        FocalCBS(grid, D_SAFE, max_nodes=50).solve([(10, 2), (10, 8)], [(10, 8), (10, 2)], deadline=float("inf"))
    with pytest.raises(MAPFFailure, match="no grid path"):                        # no fallback for a closed map
        FocalCBS(grid, D_SAFE, search_seconds=0.0).solve([(10, 2)], [(12, 2)], deadline=float("inf"))


def test_focal_cbs_reports_a_closed_map_and_a_spent_budget():
    scene = wall_scene(door=0.0)
    grid = planning_grid(scene, R)
    a, b = grid.cell_of(np.array([-0.5, 0.0])), grid.cell_of(np.array([0.5, 0.0]))
    with pytest.raises(MAPFFailure, match="no grid path"):
        FocalCBS(grid, D_SAFE).solve([a], [b], deadline=float("inf"))
    with pytest.raises(MAPFFailure, match="time budget"):
        FocalCBS(planning_grid(wall_scene(0.35), R), D_SAFE).solve(
            [a, b], [b, a], deadline=0.0)


def test_eecbs_stand_in_plan_is_judged_by_the_validator():
    scene = wall_scene(door=0.35)
    starts, goals = [[-0.5, 0.3], [0.5, -0.3], [-0.5, -0.4]], [[0.6, -0.2], [-0.6, 0.3], [0.5, 0.5]]
    plan = EECBSPlanner("true", time_budget=30).plan(Problem.from_goals(scene, starts, goals), seed=0)
    assert plan.success and all(r.status == RobotStatus.REACHED for r in plan.robots)
    wp = plan.robots[0].waypoints
    speed = np.linalg.norm(np.diff(wp[:, 1:], axis=0), axis=1) / np.diff(wp[:, 0])
    assert speed.max() <= 0.5 + 1e-9 and np.allclose(wp[-1, 1:], goals[0])
    assert plan.info["solved"] and plan.timings["goal_extraction"] >= 0


def test_robots_sharing_a_coarse_cell_get_distinct_cells_the_nearest_keeping_it():
    grid = planning_grid(make_scene((), (64, 64), (), "empty"), 0.05, 14)
    a, b, c = np.array([0.02, 0.02]), np.array([0.12, 0.11]), np.array([0.6, 0.6])   # a, b: 0.13 apart, one cell
    assert grid.cell_of(a) == grid.cell_of(b)
    cells = grid.distinct_cells(np.stack([b, a, c]))
    assert len(set(cells)) == 3 and cells[2] == grid.cell_of(c)
    near = min((a, b), key=lambda p: np.linalg.norm(grid.centre(grid.cell_of(p)) - p))
    keeper = 0 if near is b else 1
    assert cells[keeper] == grid.cell_of(a)                                        # the nearer keeps the cell
    moved = cells[1 - keeper]
    assert abs(moved[0] - grid.cell_of(a)[0]) + abs(moved[1] - grid.cell_of(a)[1]) == 1   # the other: a neighbour
    fine = planning_grid(make_scene((), (64, 64), (), "empty"), 0.05, 32)
    pts = np.stack([a, b, c])
    assert fine.distinct_cells(pts) == [fine.cell_of(p) for p in pts]              # distinct already: unchanged


def test_a_swap_in_the_first_step_is_a_conflict():
    """Two agents whose start cells are neighbours trade places at once: they meet halfway."""
    grid = planning_grid(make_scene((), (64, 64), (), "empty"), 0.05, 14)
    swap = [[(11, 1), (12, 1), (12, 2)], [(12, 1), (11, 1), (10, 1)]]
    assert first_conflict(grid, swap, 0.1)[0] == (0, 0, 1)
    apart = [[(11, 1), (10, 1), (9, 1)], [(12, 1), (12, 2), (12, 3)]]         # moving away: no conflict
    assert first_conflict(grid, apart, 0.1) == (None, 0)


def test_on_the_safe_grid_the_stand_in_plans_point_conflicts_and_keeps_discs_apart():
    """eecbs-safe without a binary: pymapf's weighted CBS over vertex and swap conflicts (point_cbs). On
    cells of >= sqrt(2) d_safe its paths have no disc conflict either, and a 9-robot Room case plans and
    passes the validator (the disc-conflict search took up to 90 s on such cases)."""
    from lhd.baselines.eecbs import safe_grid_size
    from lhd.baselines.mapf import point_cbs
    from lhd.planning.problems import sample_case
    n = safe_grid_size(D_SAFE)
    grid = planning_grid(wall_scene(door=0.45), R, n)
    a, b = grid.cell_of(np.array([-0.5, 0.0])), grid.cell_of(np.array([0.5, 0.0]))
    c, d = grid.cell_of(np.array([-0.5, 0.3])), grid.cell_of(np.array([0.5, -0.3]))
    paths = point_cbs(grid, [a, b, c], [b, a, d], deadline=float("inf"))
    assert [p[0] for p in paths] == [a, b, c] and [p[-1] for p in paths] == [b, a, d]
    assert first_conflict(grid, paths, D_SAFE) == (None, 0)          # the disc check agrees
    with pytest.raises(MAPFFailure, match="no grid path"):
        point_cbs(planning_grid(wall_scene(door=0.0), R, n), [a], [b], deadline=float("inf"))
    planner = EECBSPlanner("true", time_budget=30, safe_grid=True, binary=None)
    assert planner.solver == "weighted-cbs+lacam(pymapf) 14x14"
    from lhd.evaluation.bench.runner import plan_row
    problem = sample_case("room", 0, 9, 0)
    plan = planner.plan(problem, seed=0)
    assert plan.success, [r.reasons for r in plan.robots if not r.success]
    assert plan.timings["total"] < 30 and plan_row(plan, problem, 0.1)["solved_by"] == "weighted-cbs"


def test_where_the_weighted_cbs_stalls_lacam_plans_the_safe_grid():
    """Room, variant 0, case 1, 9 robots: the weighted CBS spent 180 s on it (2026-12-23); point_mapf gives
    it cbs_seconds, then LaCAM, whose paths keep discs apart on the safe grid and pass the validator."""
    from lhd.baselines.eecbs import safe_grid_size
    from lhd.baselines.goals import true_goals
    from lhd.baselines.mapf import lacam, point_cbs, point_mapf
    from lhd.planning.problems import sample_case
    import time
    problem = sample_case("room", 0, 9, 1)
    grid = planning_grid(problem.scene, R, safe_grid_size(D_SAFE))
    starts, goals = grid.distinct_cells(problem.starts), grid.distinct_cells(true_goals(problem))
    with pytest.raises(MAPFFailure, match="time budget"):
        point_cbs(grid, starts, goals, deadline=time.perf_counter() + 0.5)
    paths, solver = point_mapf(grid, starts, goals, deadline=time.perf_counter() + 10, cbs_seconds=0.5)
    assert solver == "lacam"
    assert [p[0] for p in paths] == starts and [p[-1] for p in paths] == goals
    assert first_conflict(grid, paths, D_SAFE) == (None, 0)
    closed = planning_grid(wall_scene(door=0.0), R, safe_grid_size(D_SAFE))
    a, b = closed.cell_of(np.array([-0.5, 0.0])), closed.cell_of(np.array([0.5, 0.0]))
    with pytest.raises(MAPFFailure, match="LaCAM"):
        lacam(closed.blocked, [a], [b], time_limit=2.0)
    with pytest.raises(MAPFFailure, match="no grid path"):          # said as before, LaCAM not tried
        point_mapf(closed, [a], [b], deadline=time.perf_counter() + 10, cbs_seconds=0.5)
