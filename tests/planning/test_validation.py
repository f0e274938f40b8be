"""validate_plan: one status per robot, from the problem and the trajectory alone."""
import numpy as np

from lhd.config import RobotConfig
from lhd.planning.interface import Plan, Problem, RobotStatus
from lhd.planning.trajectory import Trajectory
from lhd.planning.validation import validate_plan
from lhd.scenes.geometry import Box
from lhd.scenes.scene import image_scene, make_scene


def _line(a, b, steps=20):
    """(T, 2) straight line from a to b."""
    return np.linspace(a, b, steps)


def _judge(scene, paths, goals, arrived=None):
    states = np.stack(paths, axis=1)
    problem = Problem.from_goals(scene, states[0], goals)
    traj = Trajectory.from_states(states, 0.5, arrived)
    return validate_plan(problem, traj, RobotConfig(), 0.05)


def test_each_outcome_has_its_status():
    scene = make_scene([Box(0.0, 0.5, 0.2, 0.2)])
    paths = [_line([-0.6, -0.6], [0.6, -0.6]),          # reaches its goal
             _line([-0.6, 0.5], [0.6, 0.5]),            # through the box
             _line([-0.6, 0.0], [0.6, 0.0]),            # stops short of its goal
             ]
    goals = [[0.6, -0.6], [0.6, 0.5], [0.8, 0.0]]
    v = _judge(scene, paths, goals)
    assert [r.status for r in v.robots] == [RobotStatus.REACHED, RobotStatus.OBSTACLE_COLLISION,
                                            RobotStatus.GOAL_NOT_REACHED]
    assert [r.success for r in v.robots] == [True, False, False]
    assert "collides with an obstacle" in v.robots[1].reasons[0]
    assert v.checked == ("robot pairs", "obstacles", "goals")


def test_a_swap_is_a_robot_collision_and_a_walled_off_goal_is_unreachable():
    empty = make_scene([])
    swap = _judge(empty, [_line([-0.3, 0.0], [0.3, 0.0]), _line([0.3, 0.0], [-0.3, 0.0])],
                  [[0.3, 0.0], [-0.3, 0.0]])
    assert all(r.status == RobotStatus.ROBOT_COLLISION for r in swap.robots)
    wall = make_scene([Box(0.0, 0.0, 2.0, 0.1)])                     # across the whole map
    cut = _judge(wall, [_line([0.0, -0.5], [0.0, -0.4])], [[0.0, 0.5]])
    assert cut.robots[0].status == RobotStatus.UNREACHABLE_GOAL and cut.robots[0].goal is None


def test_an_image_only_plan_is_not_validated_and_the_planners_claim_stands():
    scene = image_scene(np.full((32, 32, 3), 255, dtype=np.uint8))
    states = np.stack([_line([-0.5, 0.0], [0.2, 0.0]), _line([0.5, 0.5], [0.5, 0.0])], axis=1)
    problem = Problem.from_instructions(scene, states[0], ["go to the apple", "go to the pear"])
    v = validate_plan(problem, Trajectory.from_states(states, 0.5, np.array([True, False])))
    assert [r.status for r in v.robots] == [RobotStatus.NOT_VALIDATED, RobotStatus.GOAL_NOT_REACHED]
    assert [r.success for r in v.robots] == [True, False] and v.checked == ("robot pairs",)
    row = Plan("x", v.robots).to_dict()["robots"][0]
    assert row["status"] == "not_validated"
