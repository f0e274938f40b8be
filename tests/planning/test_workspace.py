"""Non-square scenes end to end: a generated 3:1 map through fields, planning, plots, plan.json and metrics."""
import json

import numpy as np
import pytest

from lhd.evaluation.metrics import plan_metrics
from lhd.heat.oracle import OracleFieldProvider
from lhd.planning.heat_planner import HeatDiffusionPlanner
from lhd.planning.interface import Problem, ProblemError, Task
from lhd.scenes.geometry import Box
from lhd.scenes.objects import ObjectInstance
from lhd.scenes.scene import Scene, make_scene
from lhd.visualisation.plots import animate_plan, plot_fields, plot_plan


@pytest.fixture(scope="module")
def wide():
    """A 3:1 corridor map, [-1, 1] x [-1/3, 1/3] units, 54 m x 18 m (metres_per_unit 27): a wall
    across the middle with a door at its top end, an apple on the right and a pear on the left."""
    walls = [Box(0.0, -0.12, 0.08, 0.44)]                    # y in [-0.34, 0.1]: the door is y > 0.1
    objects = (ObjectInstance("apple", 0.7, 0.0), ObjectInstance("pear", -0.7, 0.1))
    scene = make_scene(walls, (32, 96), objects, "wide")
    return Scene(scene.name, scene.shape, scene.boxes, scene.objects, scene.image, metres_per_unit=27.0,
                 origin_m=(27.0, 9.0))


def test_the_workspace_of_a_3_to_1_grid(wide):
    ws = wide.workspace
    assert ws.extent == pytest.approx((-1.0, 1.0, -1 / 3, 1 / 3)) and ws.size_m == pytest.approx((54.0, 18.0))
    assert wide.clearance(np.array([[0.0, 1 / 3 - 0.01]]))[0] == pytest.approx(0.01)   # the top border is at 1/3
    f = OracleFieldProvider().fields(wide, [Task(instruction="go to the apple")])
    assert f.score.shape[2:4] == (32, 96) and f.reachable[0].sum() > 0.5 * (~f.insulated).sum()


def test_plan_through_the_door_with_metres_in_plan_json(wide, tmp_path):
    problem = Problem.from_instructions(wide, [[-0.7, -0.15], [0.7, -0.2]], ["go to the apple", "go to the pear"])
    plan = HeatDiffusionPlanner().plan(problem, seed=0)
    assert plan.success, [r.reasons for r in plan.robots]
    for r in plan.robots:                                   # each went through the door, y > 0.1, at x = 0
        crossing = r.waypoints[np.argmin(np.abs(r.waypoints[:, 1])), 2]
        assert crossing > 0.1
    d = json.loads(json.dumps(plan.to_dict()))
    assert d["workspace"]["size_m"] == [54.0, 18.0] and d["workspace"]["metres_per_unit"] == 27.0
    wp, wp_m = np.array(d["robots"][0]["waypoints"]), np.array(d["robots"][0]["waypoints_m"])
    np.testing.assert_allclose(wp_m[:, 1:], 27.0 * wp[:, 1:] + [27.0, 9.0], atol=3e-5)   # both rounded to 1e-6
    np.testing.assert_allclose(d["robots"][0]["start_m"], [27.0 * -0.7 + 27.0, 27.0 * -0.15 + 9.0])
    m = plan_metrics(wide, plan)
    assert m["path_length_m"] == pytest.approx(27.0 * np.mean(
        [np.linalg.norm(np.diff(r.waypoints[:, 1:], axis=0), axis=1).sum() for r in plan.robots]))
    assert 0 < m["min_obstacle_distance_m"] < 27 / 3
    plot_plan(wide, plan, tmp_path / "plan.png")
    animate_plan(wide, plan, tmp_path / "plan.gif", frames=4)
    f = OracleFieldProvider().fields(wide, [Task(instruction="go to the apple")])
    plot_fields(wide, f.sigma, f.score[:, 0], [0, 10], tmp_path / "fields.png", f.insulated)
    from PIL import Image
    w, h = Image.open(tmp_path / "plan.png").size
    assert w > 2 * h                                        # drawn in the map's aspect
    assert (tmp_path / "plan.gif").stat().st_size > 0 and (tmp_path / "fields.png").stat().st_size > 0


def test_a_start_outside_the_rectangle_is_refused(wide):
    problem = Problem.from_instructions(wide, [[0.5, 0.5]], ["go to the apple"])   # y = 0.5 > 1/3
    with pytest.raises(ProblemError, match=r"outside the workspace \[-1, 1\] x \[-0.333333, 0.333333\]"):
        HeatDiffusionPlanner().plan(problem)


def test_the_learned_field_plans_on_a_3_to_1_image(wide):
    """The network on a 22 x 64 image, the rectangle at its working grid (64 cells on the longer side; its
    coordinate channels span the rectangle): both robots through the door to their objects, judged
    against the true walls. (Larger pictures are resampled to it: tests/cli/test_picture.py.)"""
    from lhd.planning.learned import LearnedFieldProvider
    from lhd.scenes.scene import make_scene as make
    scene = make(wide.boxes, (22, 64), wide.objects, "wide-64")
    problem = Problem.from_instructions(scene, [[-0.7, -0.15], [0.7, -0.2]], ["go to the apple", "go to the pear"])
    plan = HeatDiffusionPlanner(LearnedFieldProvider()).plan(problem, seed=0)
    assert plan.success, [r.reasons for r in plan.robots]
    assert plan.info["field"] == "learned" and "obstacles" in plan.info["validated"]


def test_a_mask_larger_than_the_grid_limit_is_refused():
    big = make_scene([], (520, 130), ())
    problem = Problem.from_goals(big, [[0.0, -0.5]], [[0.0, 0.5]])      # the workspace is [-0.25, 0.25] x [-1, 1]
    with pytest.raises(ProblemError, match="larger than the limit of 512 cells a side"):
        HeatDiffusionPlanner().plan(problem)


def test_random_starts_and_objects_follow_the_rectangle(tmp_path, capsys):
    """A 3:1 mask: random starts are drawn inside its rectangle; an object off it is refused."""
    from lhd.cli.main import main
    from PIL import Image
    mask = np.full((32, 96), 255, dtype=np.uint8)
    Image.fromarray(mask).save(tmp_path / "mask.png")
    (tmp_path / "goals.json").write_text(json.dumps([{"kind": "apple", "x": 0.6, "y": 0.1}]))
    args = ["plan", "--mask", str(tmp_path / "mask.png"), "--goals", str(tmp_path / "goals.json"), "--field", "oracle",
            "--robots", "2", "--out", str(tmp_path / "o"), "--no-gif"]
    assert main(args) == 0, capsys.readouterr().err
    d = json.loads((tmp_path / "o" / "plan.json").read_text())
    assert all(abs(r["start"][1]) < 1 / 3 for r in d["robots"]) and d["team_success"]
    (tmp_path / "goals.json").write_text(json.dumps([{"kind": "apple", "x": 0.6, "y": 0.6}]))
    assert main(args) == 2
    assert "outside the workspace" in capsys.readouterr().err
