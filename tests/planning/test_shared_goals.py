"""Several robots on one object: groups, the packing radius, contact arrival and too many robots."""
import numpy as np
import pytest

from lhd.config import RobotConfig
from lhd.planning.heat_planner import HeatDiffusionPlanner
from lhd.planning.interface import Problem, ProblemError, RobotStatus
from lhd.planning.sampler import contact_arrival
from lhd.planning.validation import packing_radius, packing_rings, task_groups
from lhd.scenes.geometry import Box
from lhd.scenes.objects import ObjectInstance
from lhd.scenes.scene import make_scene


def test_groups_come_from_the_words_and_the_packing_radius_from_hexagonal_rings():
    scene = make_scene([], (64, 64), (ObjectInstance("apple", 0.5, 0.5), ObjectInstance("pear", -0.5, 0.5)))
    p = Problem.from_instructions(scene, [[0, 0], [0.3, 0], [-0.3, 0]],
                                  ["go to the apple", "go to the pear", "head over to the apples"])
    assert list(task_groups(p)) == [0, 1, 0]                 # a paraphrase and a plural share the apple
    assert [packing_rings(k) for k in (1, 2, 7, 8, 19, 20)] == [0, 1, 1, 2, 2, 3]
    assert packing_radius(1, 0.1, 0.05) == 0.05 and packing_radius(7, 0.1, 0.05) == pytest.approx(0.15)


def test_contact_arrival_chains_along_robots_of_one_goal_only():
    x = np.array([[0.0, 0.0], [0.12, 0.0], [0.24, 0.0], [0.0, 0.12]])
    arrived = np.array([True, False, False, False])
    group = np.array([0, 0, 0, 1])
    reach = np.array([0.25, 0.25, 0.25, 0.25])
    d_est = np.array([0.0, 0.1, 0.2, 0.1])
    out = contact_arrival(x, arrived, d_est, group, reach, 0.135)
    assert list(out) == [True, True, True, False]            # robot 3 touches robot 0 but has another goal
    far = contact_arrival(x, arrived, np.array([0.0, 0.1, 0.3, 0.1]), group, reach, 0.135)
    assert list(far) == [True, True, False, False]          # robot 2 beyond its reach


def test_two_robots_sent_to_one_apple_both_succeed_beside_it():
    scene = make_scene([Box(0.0, 0.0, 0.1, 1.0)], (64, 64), (ObjectInstance("apple", 0.5, 0.0),))
    p = Problem.from_instructions(scene, [[-0.6, 0.3], [-0.6, -0.3]], ["go to the apple", "go to the apple"])
    plan = HeatDiffusionPlanner().plan(p, seed=0)
    assert plan.success, [r.reasons for r in plan.robots]
    ends = np.stack([r.waypoints[-1, 1:] for r in plan.robots])
    assert np.linalg.norm(ends - [0.5, 0.0], axis=1).max() <= packing_radius(2, 0.1, 0.05)
    assert np.linalg.norm(ends[0] - ends[1]) >= 0.1 - 1e-9
    assert all(r.status == RobotStatus.REACHED for r in plan.robots)


def test_more_robots_than_spots_around_an_object_is_refused():
    walls = [Box(0.5, 0.14, 0.4, 0.1), Box(0.5, -0.14, 0.4, 0.1), Box(0.74, 0.0, 0.1, 0.38)]   # a pocket
    scene = make_scene(walls, (64, 64), (ObjectInstance("apple", 0.55, 0.0),))
    starts = [[-0.8, -0.6 + 0.2 * i] for i in range(7)]
    p = Problem.from_instructions(scene, starts, ["go to the apple"] * 7)
    with pytest.raises(ProblemError, match=r"7 robots share the goal of robot 0 .*, but only 2 spots"):
        HeatDiffusionPlanner(config=None).plan(p)
