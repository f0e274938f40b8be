"""plan.json against the shipped JSON Schema, and the CSV export (lhd.export, lhd plan --csv)."""
import csv
import json

import jsonschema
import numpy as np

from lhd.cli.main import main
from lhd.schemas import plan_schema


def plan_json(tmp_path, argv, capsys):
    code = main(["plan", *argv, "--out", str(tmp_path), "--no-gif"])
    err = capsys.readouterr().err
    assert code == 0, err
    return json.loads((tmp_path / "plan.json").read_text())


def image_only_plan() -> dict:
    """An image-only plan as the validator judges it (goal null, not_validated; no geometry to check)."""
    from lhd.planning.interface import Plan, Problem
    from lhd.planning.trajectory import Trajectory
    from lhd.planning.validation import validate_plan
    from lhd.scenes.scene import image_scene
    scene = image_scene(np.full((32, 32, 3), 255, dtype=np.uint8))
    states = np.linspace([[-0.5, 0.0], [0.5, 0.5]], [[0.2, 0.0], [0.5, 0.0]], 20)
    problem = Problem.from_instructions(scene, states[0], ["go to the apple", "go to the pear"])
    v = validate_plan(problem, Trajectory.from_states(states, 0.5, np.array([True, False])))
    return Plan("lhd-learned", v.robots, {"total": 0.1}, {"validated": list(v.checked)}, scene.workspace).to_dict()


def test_real_plans_validate_against_the_schema(tmp_path, capsys):
    """An oracle family plan, goal points on a saved scene and an image alone (goal null, not_validated)."""
    from lhd.scenes.scene import benchmark_scene
    validator = jsonschema.Draft202012Validator(plan_schema())
    validator.check_schema(plan_schema())
    benchmark_scene("drop_region", 2).save(tmp_path / "s.json")
    plans = [plan_json(tmp_path / "a", ["--family", "room", "--variant", "3", "--robots", "4", "--field", "oracle"],
                       capsys),
             plan_json(tmp_path / "b", ["--scene", str(tmp_path / "s.json"), "--starts", "-0.8,0.0",
                                        "--goals-xy", "0.8,0.0"], capsys),
             json.loads(json.dumps(image_only_plan()))]
    assert plans[2]["robots"][0]["goal"] is None
    for d in plans:
        validator.validate(d)
    bad = json.loads(json.dumps(plans[0]))
    bad["robots"][0]["status"] = "arrived"                      # not a status
    del bad["robots"][1]["waypoints_m"]
    bad["info"]["config"]["robot"]["d_safe"] = None              # a value not recorded
    errors = {e.json_path for e in validator.iter_errors(bad)}
    assert errors == {"$.robots[0].status", "$.robots[1]", "$.info.config.robot.d_safe"}


def test_csv_has_one_row_per_robot_and_waypoint_in_metres(tmp_path, capsys):
    code = main(["plan", "--family", "room", "--variant", "3", "--robots", "3", "--field", "oracle",
                 "--out", str(tmp_path / "o"), "--no-gif", "--csv", str(tmp_path / "traj.csv")])
    assert code == 0, capsys.readouterr().err
    assert "traj.csv" in capsys.readouterr().out
    d = json.loads((tmp_path / "o" / "plan.json").read_text())
    with open(tmp_path / "traj.csv", newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["robot", "t", "x", "y"]
    table = np.array(rows[1:], dtype=float)
    for r in d["robots"]:
        mine = table[table[:, 0] == r["robot"], 1:]
        np.testing.assert_allclose(mine, np.array(r["waypoints_m"]), atol=2e-6)
    assert len(table) == sum(len(r["waypoints"]) for r in d["robots"])
    assert not list(tmp_path.glob(".*.tmp"))                    # written atomically, nothing left over


def test_a_csv_in_a_missing_directory_is_one_line(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    code = main(["plan", "--family", "room", "--robots", "2", "--field", "oracle", "--out", str(tmp_path / "o"),
                 "--no-gif", "--csv", str(tmp_path / "file" / "traj.csv")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
