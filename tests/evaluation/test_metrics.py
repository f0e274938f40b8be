import numpy as np
import pytest

from lhd.evaluation.metrics import (energy, min_obstacle_distance, min_robot_distance, path_length, smoothness,
                                    team_success)
from lhd.planning.interface import Plan, RobotResult
from lhd.scenes.geometry import Box
from lhd.scenes.scene import make_scene


def test_path_length_in_metres():
    pos = np.array([[[0, 0], [0, 0]], [[0.3, 0.4], [0, 0.1]]], float)   # robot 0 moves 0.5, robot 1 0.1
    assert path_length(pos) == pytest.approx(0.3 * 9.0)


def test_smoothness_zero_for_constant_velocity_and_hand_value_for_a_turn():
    t = np.array([0.0, 1.0, 2.0])
    straight = np.array([[[0, 0]], [[0.1, 0]], [[0.2, 0]]], float)
    assert smoothness(t, straight) == pytest.approx(0.0)
    turn = np.array([[[0, 0]], [[0.1, 0]], [[0.1, 0.1]]], float)
    # v1 = (0.9, 0) m/s, v2 = (0, 0.9) m/s -> |dv| = 0.9 * sqrt(2)
    assert smoothness(t, turn) == pytest.approx(0.9 * np.sqrt(2))


def test_energy_is_the_integral_of_squared_speed():
    t = np.array([0.0, 2.0])
    pos = np.array([[[0, 0]], [[0.2, 0]]], float)       # 1.8 m in 2 s: v = 0.9 m/s
    assert energy(t, pos) == pytest.approx(0.9 ** 2 * 2.0)


def test_minimum_distances():
    scene = make_scene([Box(0, 0, 0.2, 0.2)])
    pos = np.array([[[-0.5, 0.3], [0.5, 0.5]], [[0.5, 0.3], [-0.5, 0.5]]], float)
    assert min_obstacle_distance(scene, pos) == pytest.approx(0.2 * 9.0)        # passes 0.2 above the box
    assert min_robot_distance(pos) == pytest.approx(0.2 * 9.0)                 # they cross at x = 0, 0.2 apart


def test_team_success():
    ok = RobotResult(0, "t", (0, 0), (0, 0), np.zeros((1, 3)), True)
    bad = RobotResult(1, "t", (0, 0), (0, 0), np.zeros((1, 3)), False, ("x",))
    assert team_success([Plan("p", (ok,)), Plan("p", (ok, bad))]) == 0.5
