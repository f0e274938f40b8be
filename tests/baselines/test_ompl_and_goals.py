"""The OMPL baselines (joint RRT-Connect, prioritised space-time RRT*) and goal extraction."""
from __future__ import annotations

import numpy as np
import pytest

from lhd.baselines.base import sealed_goals
from lhd.baselines.goals import extract_goals, region_point, true_goals
from lhd.baselines.ompl_joint import JointRRTConnectPlanner
from lhd.baselines.ompl_prioritised import PrioritisedRRTStarPlanner, SpaceTimeObstacles, synchronise
from lhd.planning.interface import Problem, RobotStatus
from lhd.planning.problems import sample_case
from lhd.scenes.geometry import Box
from lhd.scenes.objects import ObjectInstance
from lhd.scenes.scene import make_scene

pytest.importorskip("ompl")


def swap_problem():
    """Two robots swap sides through a 0.4-wide door in a wall at x = 0."""
    boxes = (Box(0.0, 0.6, 0.1, 0.8), Box(0.0, -0.6, 0.1, 0.8))
    scene = make_scene(boxes, (64, 64), (), "door")
    return Problem.from_goals(scene, [[-0.5, 0.05], [0.5, -0.05]], [[0.5, 0.05], [-0.5, -0.05]])


@pytest.mark.parametrize("cls", [JointRRTConnectPlanner, PrioritisedRRTStarPlanner])
def test_ompl_planners_swap_two_robots_through_a_door(cls):
    kw = {"chunk": 0.3} if cls is PrioritisedRRTStarPlanner else {}
    plan = cls("true", time_budget=20, **kw).plan(swap_problem(), seed=1)
    assert plan.success, [r.reasons for r in plan.robots]
    assert all(r.status == RobotStatus.REACHED for r in plan.robots)
    wp = plan.robots[0].waypoints
    assert (np.linalg.norm(np.diff(wp[:, 1:], axis=0), axis=1) <= 0.5 * np.diff(wp[:, 0]) + 1e-9).all()


def test_an_invalid_joint_goal_fails_the_plan_without_a_crash():
    problem = swap_problem()
    bad = Problem.from_goals(problem.scene, problem.starts, [[0.0, 0.6], [-0.5, 0.0]])   # inside the wall
    plan = JointRRTConnectPlanner("true", time_budget=5).plan(bad)
    assert not plan.info["solved"] and "collision" in plan.info["failure"] and not plan.success


def sealed_room_problem(gap: float):
    """Robot 0 outside a walled room (inner side 0.4 around the origin, walls 0.1 thick, a door `gap` wide
    in its top wall; 0 seals it), its goal inside; robot 1 crosses the open floor."""
    piece = (0.6 - gap) / 2
    top = (Box(-0.3 + piece / 2, 0.25, piece, 0.1), Box(0.3 - piece / 2, 0.25, piece, 0.1))
    boxes = top + (Box(0.0, -0.25, 0.6, 0.1), Box(-0.25, 0.0, 0.1, 0.6), Box(0.25, 0.0, 0.1, 0.6))
    scene = make_scene(boxes, (64, 64), (), "room")
    return Problem.from_goals(scene, [[-0.7, 0.7], [-0.7, -0.7]], [[0.0, 0.0], [0.7, -0.7]])


def test_a_goal_sealed_off_by_walls_fails_at_once_and_an_open_door_does_not():
    sealed, open_ = sealed_room_problem(0.0), sealed_room_problem(0.12)
    assert sealed_goals(sealed, true_goals(sealed)).tolist() == [True, False]
    assert sealed_goals(open_, true_goals(open_)).tolist() == [False, False]     # a door a robot fits through
    assert not sealed_goals(swap_problem(), true_goals(swap_problem())).any()
    plan = JointRRTConnectPlanner("true", time_budget=5).plan(sealed)
    assert not plan.info["solved"] and "robot 0 is sealed off" in plan.info["failure"]   # before RRT-Connect runs
    assert not plan.success and plan.robots[1].status != RobotStatus.REACHED


def test_a_planner_that_does_not_search_the_map_still_runs_to_a_sealed_goal():
    from lhd.baselines.base import BaselinePlanner
    from lhd.baselines.diffusion.planners import DiffusionBaseline

    class Straight(BaselinePlanner):          # a sampler's kind: a path without a search of the map
        method, searches_map = "straight", False

        def solve(self, problem, goals, deadline, rng):
            return np.stack([problem.starts, goals])

    plan = Straight("true", time_budget=5).plan(sealed_room_problem(0.0))
    assert plan.info["solved"] and "failure" not in plan.info and not plan.success   # through the wall
    assert DiffusionBaseline.searches_map is False


def test_space_time_obstacles_see_a_crossing_and_a_parked_robot():
    obs = SpaceTimeObstacles(0.1)
    obs.add(np.array([0.0, 1.0]), np.array([[-0.5, 0.0], [0.5, 0.0]]))      # crosses x = 0 at tau 0.5
    assert not obs.clear(np.array([0.0, -0.5]), 0.0, np.array([0.0, 0.5]), 1.0)     # meets it at the origin
    assert obs.clear(np.array([0.0, -0.5]), 0.0, np.array([0.0, -0.2]), 1.0)
    assert not obs.can_park(np.array([0.5, 0.05]), 0.2)                     # it ends there later
    assert obs.can_park(np.array([0.5, 0.5]), 0.2)
    states = synchronise([(np.array([0.0, 1.0]), np.array([[0, 0], [1, 0]])), (np.array([0.0, 0.5]),
                          np.array([[0, 1], [0, 2]]))])
    assert states.shape == (3, 2, 2) and np.allclose(states[-1], [[1, 0], [0, 2]])


def test_region_point_is_the_centroid_of_the_largest_region():
    m = np.zeros((8, 8), bool)
    m[0, 0] = True
    m[4:6, 4:7] = True
    from lhd.geometry.grid import grid_to_world
    assert np.allclose(region_point(m), grid_to_world(np.array([4.5, 5.0]), (8, 8)))
    assert region_point(np.zeros((8, 8), bool)) is None


def test_true_goals_take_the_nearest_instance():
    scene = make_scene((), (64, 64), (ObjectInstance("apple", 0.5, 0.5), ObjectInstance("apple", -0.5, -0.5)), "two")
    problem = Problem.from_instructions(scene, [[-0.6, -0.3], [0.6, 0.2]], ["go to the apple", "go to the apple"])
    assert np.allclose(true_goals(problem), [[-0.5, -0.5], [0.5, 0.5]])


def test_grounding_goals_from_the_shipped_network_land_on_the_objects():
    problem = sample_case("room", 2, 3, 0)
    goals, seconds = extract_goals(problem, "grounding")
    assert seconds > 0 and np.linalg.norm(goals - true_goals(problem), axis=1).max() < 0.05
    with pytest.raises(ValueError, match="unknown goal source"):
        extract_goals(problem, "lang-sam")


def test_team_clear_is_the_validators_geometry_robot_by_robot():
    """The joint planner's one-by-one check answers as the exact segment clearance over all robots at once
    and the closest approach of every pair, on motions that clear, graze and cross the walls."""
    from lhd.baselines.ompl_common import team_clear
    from lhd.planning.validation import closest_approach
    scene = swap_problem().scene
    rng = np.random.default_rng(3)
    i, j = np.triu_indices(4, 1)
    answers = []
    for _ in range(400):
        a = rng.uniform(-0.95, 0.95, (4, 2))
        b = np.clip(a + rng.normal(0, 0.15, a.shape), -1, 1)
        expected = bool(np.all(scene.exact_clearance.segment(a, b) >= 0.05)
                        and np.all(closest_approach(a[i] - a[j], b[i] - b[j]) >= 0.1))
        assert team_clear(scene, a, b, 0.05, 0.1) == expected
        answers.append(expected)
    assert 0 < sum(answers) < len(answers)
    door = np.array([[-0.2, 0.0], [0.6, 0.6]]), np.array([[0.2, 0.0], [0.6, 0.7]])
    assert team_clear(scene, *door, 0.05, 0.1)                       # through the door, far apart
    assert not team_clear(scene, door[0] + [0, 0.2], door[1] + [0, 0.2], 0.05, 0.1)   # into the wall
