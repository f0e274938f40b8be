"""The official-EECBS path of the eecbs baseline, with a stand-in executable that speaks its interface
(MovingAI .map/.scen in, --outputPaths out): files, parsing, failures."""
from __future__ import annotations

import stat
import sys

import numpy as np
import pytest

from lhd.baselines.base import BaselineFailure
from lhd.baselines.eecbs import EECBSPlanner, movingai_map, movingai_scen, parse_paths
from lhd.planning.interface import Problem, RobotStatus
from lhd.scenes.scene import make_scene

FAKE = r'''#!{python}
"""Reads -a SCEN and --outputPaths=F; writes an L-shaped path per agent (columns, then rows)."""
import sys
args = sys.argv[1:]
scen = args[args.index("-a") + 1]
out = next(a.split("=", 1)[1] for a in args if a.startswith("--outputPaths="))
{fail}
lines = open(scen).read().splitlines()[1:]
with open(out, "w") as f:
    for i, line in enumerate(lines):
        sx, sy, gx, gy = (int(v) for v in line.split("\t")[4:8])
        cells = [(sy, c) for c in range(sx, gx, 1 if gx > sx else -1)]
        cells += [(r, gx) for r in range(sy, gy, 1 if gy > sy else -1)] + [(gy, gx)]
        f.write(f"Agent {{i}}: " + "".join(f"({{r}},{{c}})->" for r, c in cells) + "\n")
'''


def fake_binary(tmp_path, fail: bool = False):
    path = tmp_path / ("eecbs-fail" if fail else "eecbs")
    path.write_text(FAKE.format(python=sys.executable, fail="sys.exit(1)" if fail else ""))
    path.chmod(path.stat().st_mode | stat.S_IEXEC)
    return str(path)


def test_movingai_files_and_the_paths_format():
    blocked = np.zeros((3, 4), bool)
    blocked[1, 2] = True
    assert movingai_map(blocked).splitlines() == ["type octile", "height 3", "width 4", "map", "....", "..@.", "...."]
    scen = movingai_scen("m.map", (3, 4), [(0, 1)], [(2, 3)]).splitlines()
    assert scen[0] == "version 1" and scen[1].split("\t") == ["0", "m.map", "4", "3", "1", "0", "3", "2", "4"]
    paths = parse_paths("Agent 1: (0,0)->(0,1)->\nAgent 0: (2,2)->\n", 2)
    assert paths == [[(2, 2)], [(0, 0), (0, 1)]]
    with pytest.raises(BaselineFailure):
        parse_paths("Agent 0: (1,1)->\n", 2)


def test_official_binary_paths_become_validated_trajectories(tmp_path):
    scene = make_scene((), (64, 64), (), "empty")
    problem = Problem.from_goals(scene, [[-0.5, 0.5], [0.5, -0.5]], [[0.5, 0.5], [-0.5, -0.5]])
    planner = EECBSPlanner("true", time_budget=20, binary=fake_binary(tmp_path))
    assert planner.solver == "eecbs-binary 32x32"
    plan = planner.plan(problem, seed=0)
    assert plan.success and all(r.status == RobotStatus.REACHED for r in plan.robots)
    assert np.allclose(plan.robots[1].waypoints[-1, 1:], [-0.5, -0.5])


def test_official_binary_collisions_are_the_validators_verdict(tmp_path):
    scene = make_scene((), (64, 64), (), "empty")      # two robots on neighbouring rows: point conflicts only
    problem = Problem.from_goals(scene, [[-0.5, 0.0], [-0.5, -0.2]], [[0.5, -0.06], [0.5, -0.12]])
    plan = EECBSPlanner("true", time_budget=20, binary=fake_binary(tmp_path)).plan(problem, seed=0)
    assert not plan.success and RobotStatus.ROBOT_COLLISION in {r.status for r in plan.robots}


def test_a_failing_binary_is_a_failed_plan_and_a_missing_one_an_error(tmp_path, monkeypatch):
    scene = make_scene((), (64, 64), (), "empty")
    problem = Problem.from_goals(scene, [[-0.5, 0.5]], [[0.5, 0.5]])
    plan = EECBSPlanner("true", time_budget=20, binary=fake_binary(tmp_path, fail=True)).plan(problem)
    assert not plan.info["solved"] and "EECBS found no solution" in plan.info["failure"]
    assert plan.robots[0].status == RobotStatus.GOAL_NOT_REACHED
    with pytest.raises(ValueError, match="not an executable"):
        EECBSPlanner(binary=str(tmp_path / "missing"))
    monkeypatch.setenv("LHD_EECBS", fake_binary(tmp_path))
    assert EECBSPlanner().solver == "eecbs-binary 32x32"


def test_the_safe_grid_keeps_point_agent_plans_d_safe_apart(tmp_path):
    """eecbs-safe: cells of at least sqrt(2) d_safe (14 x 14 for d_safe 0.1). Two robots 0.115 apart,
    side by side: on 32 x 32 their cells are neighbours (0.0625 apart, a collision), on 14 x 14 a
    cell (0.143) apart, and the same point-agent paths pass the validator."""
    from lhd.baselines.eecbs import safe_grid_size
    from lhd.config import PlannerConfig, RobotConfig
    assert safe_grid_size(0.1) == 14 and safe_grid_size(0.2) == 7 and safe_grid_size(0.1, extent=4.0) == 28
    assert 2.0 / 14 / np.sqrt(2) >= 0.1 > 2.0 / 15 / np.sqrt(2)          # the finest such grid
    scene = make_scene((), (64, 64), (), "empty")
    problem = Problem.from_goals(scene, [[-0.5, 0.06], [-0.5, -0.055]], [[0.5, 0.06], [0.5, -0.055]])
    paper = EECBSPlanner("true", time_budget=20, binary=fake_binary(tmp_path)).plan(problem, seed=0)
    assert {r.status for r in paper.robots} == {RobotStatus.ROBOT_COLLISION}
    safe = EECBSPlanner("true", time_budget=20, binary=fake_binary(tmp_path), safe_grid=True)
    assert safe.name == "eecbs-safe-true" and safe.solver == "eecbs-binary 14x14"
    plan = safe.plan(problem, seed=0)
    assert plan.success and all(r.status == RobotStatus.REACHED for r in plan.robots)
    big = PlannerConfig(robot=RobotConfig(radius=0.1))
    assert EECBSPlanner(binary=fake_binary(tmp_path), safe_grid=True, config=big).grid_size == 7


def test_the_eecbs_groups_name_both_grids():
    from lhd.evaluation.bench.methods import MethodOptions, MethodSet, expand_methods
    assert expand_methods(["eecbs-safe"]) == ["eecbs-safe-true", "eecbs-safe-grounding"]
    assert set(expand_methods(["eecbs"])) == {"eecbs-true", "eecbs-grounding", "eecbs-safe-true", "eecbs-safe-grounding"}
    assert expand_methods(["eecbs,eecbs-safe"]) == expand_methods(["eecbs"])
    methods = MethodSet(MethodOptions())
    assert methods.get("eecbs-safe-true").grid_size == 14 and methods.get("eecbs-true").grid_size == 32
