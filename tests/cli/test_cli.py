import json
import subprocess
import sys

import numpy as np
import pytest

from PIL import Image

from lhd.cli.main import main



def run(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_plan_family_writes_json_png_gif(tmp_path, capsys):
    code, out, err = run(["plan", "--family", "room", "--variant", "3", "--robots", "4", "--seed", "0",
                          "--field", "oracle", "--out", str(tmp_path)], capsys)
    assert code == 0, err
    assert "team success" in out
    d = json.loads((tmp_path / "plan.json").read_text())
    assert isinstance(d["team_success"], bool) and set(d["timings"]) >= {"total", "fields", "sampling", "validation"}
    assert len(d["robots"]) == 4
    r = d["robots"][0]
    assert {"robot", "instruction", "start", "goal", "waypoints", "success", "reasons"} <= set(r)
    wp = np.array(r["waypoints"])
    assert wp.shape[1] == 3 and wp[0, 0] == 0 and np.all(np.diff(wp[:, 0]) > 0)
    np.testing.assert_allclose(wp[0, 1:], r["start"], atol=1e-6)     # waypoints are rounded to 1e-6
    cfg = d["info"]["config"]                                         # the values used, no None defaults
    assert cfg["robot"]["d_safe"] == pytest.approx(2 * cfg["robot"]["radius"])
    assert cfg["robot"]["heat_margin"] == pytest.approx(0.03)
    assert cfg["sampler"]["settle_tol"] == pytest.approx(cfg["sampler"]["goal_eps"] / 5)
    assert cfg["sampler"]["arrive_tol"] == pytest.approx(cfg["sampler"]["goal_eps"] / 2)
    with Image.open(tmp_path / "plan.png"):
        pass
    with Image.open(tmp_path / "plan.gif") as im:
        assert im.n_frames > 5


def test_plan_from_image_mask_goals_and_starts(tmp_path, capsys):
    mask = np.full((64, 64), 255, np.uint8)
    mask[10:54, 30:34] = 0
    Image.fromarray(mask).save(tmp_path / "mask.png")
    Image.fromarray(np.full((64, 64, 3), 180, np.uint8)).save(tmp_path / "img.png")
    (tmp_path / "goals.json").write_text(json.dumps([{"kind": "apple", "x": 0.6, "y": 0.0},
                                                     {"kind": "pear", "x": -0.6, "y": 0.5}]))
    code, out, err = run(["plan", "--image", str(tmp_path / "img.png"), "--mask", str(tmp_path / "mask.png"),
                          "--goals", str(tmp_path / "goals.json"), "--starts", "-0.6,-0.3", "0.5,0.6",
                          "--instructions", "go to the apple", "head over to the pear", "--out", str(tmp_path / "o"),
                          "--no-gif", "--strict", "--field", "oracle"], capsys)
    assert code == 0, err + out
    d = json.loads((tmp_path / "o" / "plan.json").read_text())
    assert d["team_success"] and d["robots"][0]["goal"] == pytest.approx([0.6, 0.0])


def test_plan_scene_json_and_goals_xy(tmp_path, capsys):
    from lhd.scenes.scene import benchmark_scene
    benchmark_scene("drop_region", 2).save(tmp_path / "s.json")
    code, out, err = run(["plan", "--scene", str(tmp_path / "s.json"), "--starts", "-0.8,0.0",
                          "--goals-xy", "0.8,0.0", "--out", str(tmp_path / "o"), "--no-gif"], capsys)
    assert code == 0, err
    assert json.loads((tmp_path / "o" / "plan.json").read_text())["team_success"]


def test_plan_movingai_with_scenario(tmp_path, capsys):
    """A MovingAI map and scenario: the first --robots agents, each through a one-cell door."""
    from tests.scenes.movingai_files import ROOM_12_AGENTS, room_files
    path, scen = room_files(tmp_path)
    code, out, err = run(["plan", "--movingai", str(path), "--scen", str(scen), "--robots", "3",
                          "--robot-radius", "0.03", "--out", str(tmp_path / "o"), "--no-gif", "--strict"], capsys)
    assert code == 0, err + out
    d = json.loads((tmp_path / "o" / "plan.json").read_text())
    assert d["team_success"] and len(d["robots"]) == 3
    for r, (sx, sy, gx, gy) in zip(d["robots"], ROOM_12_AGENTS):
        assert r["start"] == pytest.approx([-1 + (sx + 0.5) / 6, 1 - (sy + 0.5) / 6])
        assert r["goal"] == pytest.approx([-1 + (gx + 0.5) / 6, 1 - (gy + 0.5) / 6])


def test_plan_a_wide_movingai_map_in_cells_and_metres(tmp_path, capsys):
    """18 x 6 cells of 2 m, radius 0.3 cells: planned as it is (no padding), plan.json in metres."""
    from tests.scenes.movingai_files import WIDE_AGENTS, wide_files
    path, scen = wide_files(tmp_path)
    code, out, err = run(["plan", "--movingai", str(path), "--scen", str(scen), "--robots", "2", "--cell-size", "2",
                          "--robot-radius-cells", "0.3", "--out", str(tmp_path / "o"), "--no-gif", "--strict"], capsys)
    assert code == 0, err + out
    d = json.loads((tmp_path / "o" / "plan.json").read_text())
    assert d["workspace"]["size_m"] == pytest.approx([36.0, 12.0])
    for r, (sx, sy, gx, gy) in zip(d["robots"], WIDE_AGENTS):      # cell centres in metres, y up from the bottom
        assert r["start_m"] == pytest.approx([2 * (sx + 0.5), 2 * (6 - sy - 0.5)], abs=1e-5)
        assert r["goal_m"] == pytest.approx([2 * (gx + 0.5), 2 * (6 - gy - 0.5)], abs=1e-5)
    assert d["info"]["config"]["robot"]["radius"] == pytest.approx(0.3 * 2 / 18)


def test_movingai_bad_inputs_exit_2_with_one_line_before_planning(tmp_path, capsys):
    from tests.scenes.movingai_files import map_text, wide_files
    path, _ = wide_files(tmp_path)
    out = str(tmp_path / "o")
    # the door of the wide map is one cell: a robot of 0.6 cells does not fit; the line names it
    code, _, err = run(["plan", "--movingai", str(path), "--starts", "-0.7,0.0", "--goals-xy", "0.7,0.0",
                        "--robot-radius-cells", "0.6", "--out", out, "--no-gif"], capsys)
    assert code == 2 and err.count("\n") == 1, err
    assert "cannot reach its goal" in err and "narrows to 1.00 m at (8.50, 2.50) m" in err
    assert "a radius below 0.500 m would pass" in err                # the door is one 1 m cell
    # a goal on the wall
    code, _, err = run(["plan", "--movingai", str(path), "--starts", "-0.7,0.0", "--goals-xy", "-0.05,0.2",
                        "--out", out, "--no-gif"], capsys)
    assert code == 2 and "goal of robot 0" in err and "inside an obstacle" in err and err.count("\n") == 1
    big = tmp_path / "big.map"
    big.write_text(map_text(["." * 513] * 3))
    code, _, err = run(["plan", "--movingai", str(big), "--starts", "0,0", "--goals-xy", "0.5,0", "--out", out], capsys)
    assert code == 2 and "larger than the heat grid's limit of 512" in err and err.count("\n") == 1
    assert not (tmp_path / "o" / "plan.json").exists()


def test_strict_exits_3_when_the_team_fails(tmp_path, capsys, monkeypatch):
    """A sampler that leaves every robot at its start: the team fails, plan.json is still written,
    and --strict turns that into exit status 3 (0 without it)."""
    import lhd.planning.heat_planner as hp
    from lhd.planning.sampler import SampleResult
    monkeypatch.setattr(hp, "annealed_langevin", lambda sampler, starts, rng: SampleResult(
        np.stack([starts, starts]), np.array([0]), np.zeros(len(starts), bool), 0))
    args = ["plan", "--family", "empty", "--field", "oracle", "--starts", "-0.5,0", "0.5,0", "--goals-xy", "0,0.5",
            "0.5,0.5", "--out", str(tmp_path), "--no-gif", "--coordination", "langevin"]
    code, out, err = run(args + ["--strict"], capsys)
    assert code == 3, err
    assert json.loads((tmp_path / "plan.json").read_text())["team_success"] is False
    assert run(args, capsys)[0] == 0


def test_two_point_goals_closer_than_d_safe_are_refused_before_planning(tmp_path, capsys):
    code, out, err = run(["plan", "--family", "empty", "--starts", "-0.5,0", "0.5,0",
                          "--goals-xy", "0,0.5", "0.05,0.5", "--out", str(tmp_path), "--no-gif"], capsys)
    assert code == 2 and err.count("\n") == 1
    assert "goals of robots 0 and 1 are 0.050 apart, closer than d_safe" in err
    assert not (tmp_path / "plan.json").exists()


def test_fields_png_and_npz(tmp_path, capsys):
    code, out, err = run(["fields", "--family", "room", "--variant", "3", "--instruction", "go to the apple",
                          "--out", str(tmp_path / "f.png"), "--npz", str(tmp_path / "f.npz")], capsys)
    assert code == 0, err
    z = np.load(tmp_path / "f.npz")
    # the planner's levels, sigma_min first; one score field per level
    from lhd.config import HeatConfig
    from lhd.heat.schedule import HeatSchedule
    np.testing.assert_allclose(z["sigma"], HeatSchedule.from_config(HeatConfig()).sigma)
    assert z["score"].shape == (len(z["sigma"]), 64, 64, 2)
    assert z["mask"].shape == (64, 64) and z["inflated"].shape == (64, 64) and z["sources"].shape[1] == 2
    assert np.all(z["inflated"] >= z["mask"]) and list(z["extent"]) == [-1, 1, -1, 1]
    # image orientation: at the smallest level, cells left of the apple point +x, above it point -y
    src = z["sources"][0]
    col = int((src[0] + 1) / 2 * 64)
    row = int((1 - src[1]) / 2 * 64)
    s = z["score"][0]
    assert s[row, col - 2, 0] > 0 and s[row - 2, col, 1] < 0


def test_learned_fields_figure_shows_the_grounding_head_first(tmp_path, capsys):
    widths = {}
    for field in ("oracle", "learned"):
        code, out, err = run(["fields", "--family", "room", "--variant", "3", "--instruction", "go to the apple",
                              "--field", field, "--levels", "0", "--out", str(tmp_path / f"{field}.png")], capsys)
        assert code == 0, err
        with Image.open(tmp_path / f"{field}.png") as im:
            widths[field] = im.size[0]
    assert widths["learned"] > 1.6 * widths["oracle"]        # the grounding panel beside the level's


@pytest.mark.slow
def test_demo(tmp_path, capsys):
    code, out, err = run(["demo", "--out", str(tmp_path)], capsys)
    assert code == 0, err
    assert "9 robots" in out and str(tmp_path) in out
    assert (tmp_path / "plan.png").exists() and (tmp_path / "plan.gif").exists()


@pytest.mark.parametrize("args,needle", [
    (["plan", "--family", "castle"], "unknown map family"),
    (["plan", "--family", "room", "--variant", "12"], "variant must be in 0..11"),
    (["plan", "--family", "room", "--starts", "0,0", "--goals-xy", "0.5,0.5"], "inside an obstacle"),
    (["plan", "--family", "room", "--starts", "1.4,0", "--goals-xy", "0.5,0.5"], "outside the workspace"),
    (["plan", "--family", "empty", "--starts", "0,0", "0.05,0", "--goals-xy", "0.5,0.5", "-0.5,0.5"], "closer than d_safe"),
    (["plan", "--family", "room", "--starts", "-0.5,0.5", "--instructions", "go to the spaceship"], "names no known object"),
    (["plan", "--family", "empty", "--starts", "-0.5,0.5", "--instructions", "go to the mug"], "not in the scene"),
    (["plan", "--family", "room", "--robots", "0"], "must be positive"),
    (["plan", "--family", "room", "--robots", "-3"], "must be positive"),
    (["plan", "--scene", "/nonexistent/scene.json"], "cannot read scene"),
    (["plan", "--movingai", "/nonexistent/x.map"], "cannot read map"),
    (["plan", "--family", "room", "--resolution", "0"], "--resolution must be between"),   # 0 is not "not given"
    (["plan", "--movingai", "/nonexistent/x.map", "--resolution", "0"], "--resolution must be between"),
    (["plan", "--family", "room", "--starts", "a,b", "--goals-xy", "0,0"], "not of the form X,Y"),
    (["plan", "--family", "room", "--robot-radius", "-1"], "radius must be positive"),
    (["fields", "--family", "room", "--instruction", "go to the moon"], "names no known object"),
    (["plan", "--family", "room", "--seed", "-1"], "--seed must be >= 0"),
    (["plan", "--family", "room", "--variant", "-1"], "variant must be in 0..11"),
    (["fields", "--family", "empty", "--variant", "-1"], "variant must be in 0..11"),       # empty too
    (["fields", "--family", "room", "--goal-xy", "nan,0"], "outside the workspace"),
    (["fields", "--family", "room", "--goal-xy", "5,5"], "outside the workspace"),       # was moved to the border
    (["fields", "--family", "room", "--goal-xy", "0,0"], "inside an obstacle"),
    (["plan", "--family", "room", "--goals", "/nonexistent/g.json"], "--goals applies to --image/--mask"),
    (["plan", "--family", "room", "--cell-size", "2"], "--cell-size applies to --movingai"),
    (["plan", "--scene", "/nonexistent/s.json", "--resolution", "128"], "--resolution applies to"),
    (["plan", "--movingai", "/nonexistent/x.map", "--scen", "x.scen", "--starts", "0,0"], "--scen gives"),
])
def test_bad_input_exits_2_with_one_line(args, needle, capsys, tmp_path):
    code, out, err = run(args + ["--out", str(tmp_path / "o")], capsys)
    assert code == 2
    assert needle in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_bad_files_and_numbers_are_one_line_not_a_traceback(tmp_path, capsys):
    """Files of the wrong shape or encoding and non-finite metres: each one line and exit 2."""
    (tmp_path / "list.json").write_text("[]")
    (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00binary")
    (tmp_path / "cfg.json").write_text('{"model": {"channels": ["a", "b"]}}')
    (tmp_path / "fam.json").write_text('{"data": {"families": ["moon"], "family_weights": [1.0]}}')
    Image.fromarray(np.full((64, 64), 255, np.uint8)).save(tmp_path / "mask.png")
    (tmp_path / "m.map").write_text("type octile\nheight 4\nwidth 4\nmap\n....\n....\n....\n....\n")
    (tmp_path / "s.scen").write_text("version 1\n0\tm.map\t4\t4\tinf\t0\t3\t3\t4\n")
    for args, needle in [
            (["plan", "--scene", str(tmp_path / "list.json")], "not an lhd scene"),
            (["train", "--config", str(tmp_path / "bin.json"), "--out", str(tmp_path / "r")], "cannot read training config"),
            (["train", "--config", str(tmp_path / "cfg.json"), "--out", str(tmp_path / "r")], "expected a list of int"),
            (["data", "--config", str(tmp_path / "fam.json"), "--data-dir", str(tmp_path / "d")], "unknown map family 'moon'"),
            (["data", "--seed", "-1", "--data-dir", str(tmp_path / "d")], "seed must be >= 0"),
            (["data", "--workers", "0", "--data-dir", str(tmp_path / "d")], "--workers must be >= 1"),
            (["plan", "--mask", str(tmp_path / "mask.png"), "--extent", "inf,inf", "--goals-xy", "0.5,0.5",
              "--starts", "-0.5,-0.5"], "--extent"),
            (["plan", "--movingai", str(tmp_path / "m.map"), "--cell-size", "inf"], "cell size must be positive"),
            (["plan", "--movingai", str(tmp_path / "m.map"), "--scen", str(tmp_path / "s.scen"), "--robots", "1"],
             "not a MovingAI scenario row"),
            (["plan", "--family", "room", "--robots", "2", "--csv", str(tmp_path)], "is a folder, not a file"),
            (["fields", "--family", "room", "--out", str(tmp_path)], "is a folder, not a file"),   # before any work
            (["fields", "--family", "room", "--out", str(tmp_path / "f.png"), "--npz", str(tmp_path)],
             "is a folder, not a file")]:
        code, out, err = run(args + (["--out", str(tmp_path / "o")] if args[0] == "plan" else []), capsys)
        assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, (args, err)
    assert not (tmp_path / "f.png").exists()                     # the bad --npz was refused before the PNG
    (tmp_path / "file").write_text("x")
    code, out, err = run(["plan", "--family", "room", "--robots", "2", "--out", str(tmp_path / "file")], capsys)
    assert code == 2 and "is a file, not a folder" in err and (tmp_path / "file").read_text() == "x"


def test_image_and_mask_of_different_sizes(tmp_path, capsys):
    Image.fromarray(np.full((64, 64), 255, np.uint8)).save(tmp_path / "mask.png")
    Image.fromarray(np.full((48, 64, 3), 180, np.uint8)).save(tmp_path / "img.png")
    (tmp_path / "bad.png").write_bytes(b"\x89PNG garbage")
    code, _, err = run(["plan", "--image", str(tmp_path / "img.png"), "--mask", str(tmp_path / "mask.png"),
                        "--goals-xy", "0.5,0.5", "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "same size" in err
    code, _, err = run(["plan", "--image", str(tmp_path / "bad.png"), "--mask", str(tmp_path / "mask.png"),
                        "--goals-xy", "0.5,0.5", "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "cannot read image" in err


def test_console_script_runs_without_traceback(tmp_path):
    p = subprocess.run([sys.executable, "-m", "lhd.cli.main", "plan", "--family", "nowhere"],
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 2 and "Traceback" not in p.stderr


@pytest.mark.slow
def test_plan_from_an_image_alone_with_the_shipped_network(tmp_path, capsys):
    """The image only (room variant 3, walls on x = 0 and y = 0): the network finds the walls and the
    objects; a start in a room plans through the doors, a start on a wall is refused in one line."""
    from lhd.planning.learned import SHIPPED_CHECKPOINT
    from lhd.scenes.scene import benchmark_scene
    Image.fromarray(benchmark_scene("room", 3).image).save(tmp_path / "room.png")
    base = ["plan", "--image", str(tmp_path / "room.png"), "--checkpoint", str(SHIPPED_CHECKPOINT),
            "--out", str(tmp_path / "o"), "--no-gif", "--instructions", "go to the apple", "head over to the pear"]
    code, out, err = run(base + ["--starts", "-0.6,-0.6", "0.6,0.6", "--strict"], capsys)
    assert code == 0, err + out
    d = json.loads((tmp_path / "o" / "plan.json").read_text())
    assert d["info"]["validated"] == ["robot pairs"] and d["info"]["field"] == "learned"
    assert "not validated" in out
    code, _, err = run(base + ["--starts", "-0.3,0.0", "0.6,0.6"], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "start of robot 0 (-0.300, 0.000) lies on an obstacle seen in the image" in err


def test_an_image_alone_needs_starts_and_the_learned_field(tmp_path, capsys, tiny_run):
    from lhd.scenes.scene import benchmark_scene
    cfg, ck = tiny_run
    Image.fromarray(benchmark_scene("room", 3, resolution=32).image).save(tmp_path / "room.png")
    base = ["plan", "--image", str(tmp_path / "room.png"), "--checkpoint", str(ck), "--out", str(tmp_path / "o"),
            "--no-gif"]
    code, _, err = run(base + ["--instructions", "go to the apple"], capsys)
    assert code == 2 and "needs the robots' positions" in err
    oracle = [a for a in base if a not in ("--checkpoint", str(ck))] + ["--field", "oracle"]
    code, _, err = run(oracle + ["--starts", "0,0", "--instructions", "go to the apple"], capsys)
    assert code == 2 and "oracle field needs the obstacle geometry" in err
    code, _, err = run(base + ["--starts", "0,0", "--instructions", "go to the apple", "--field", "oracle"], capsys)
    assert code == 2 and "--checkpoint applies to --field learned" in err
    for field in ([], ["--field", "oracle"], ["--field", "learned"]):   # goal points: one way out, no circle
        code, _, err = run(oracle[:-2] + field + ["--starts", "0,0", "--goals-xy", "0.5,0.5"], capsys)
        assert code == 2 and "goal positions need the obstacles: add --mask" in err, err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("argv,needle", [
    (["plan", "--family", "room", "--checkpoint", "/nonexistent/ck"], "no checkpoint directory"),
    (["plan", "--family", "room", "--field", "oracle", "--checkpoint", "/x"], "--checkpoint applies to --field learned"),
    (["plan", "--family", "room", "--field", "magic"], "unknown field 'magic'"),
    (["plan", "--family", "room", "--field", "oracle", "--views", "2"], "--views applies to --field learned"),
    (["plan", "--family", "room", "--field", "learned", "--views", "3"], "views must be 1, 2, 4 or 8"),
    (["train", "--resume", "/nonexistent/run"], "no checkpoint directory"),
    (["train"], "--out DIR is required"),
])
def test_learned_and_train_bad_input(argv, needle, capsys, tmp_path):
    code, _, err = run(argv, capsys)
    assert code == 2 and needle in err and "Traceback" not in err


def test_train_config_errors_name_the_setting(tmp_path, capsys):
    (tmp_path / "c.json").write_text(json.dumps({"model": {"chanels": [8, 16]}}))
    code, _, err = run(["train", "--config", str(tmp_path / "c.json"), "--out", str(tmp_path / "r")], capsys)
    assert code == 2 and "unknown setting(s) chanels" in err
    (tmp_path / "c.json").write_text(json.dumps({"steps": "many"}))
    code, _, err = run(["train", "--config", str(tmp_path / "c.json"), "--out", str(tmp_path / "r")], capsys)
    assert code == 2 and "steps: expected int" in err


def test_the_validation_note_names_only_what_was_not_checked():
    """The 'image only' note only without a mask; with a mask but no goals only the goals are named."""
    from lhd.cli.main import validation_note
    from lhd.planning.interface import Plan
    assert validation_note(Plan("x", (), info={"validated": ["robot pairs", "obstacles", "goals"]})) == ""
    assert "image only" in validation_note(Plan("x", (), info={"validated": ["robot pairs"]}))
    masked = validation_note(Plan("x", (), info={"validated": ["robot pairs", "obstacles"]}))
    assert "image only" not in masked and "goal positions are unknown" in masked


def test_plan_help_lists_every_known_object(capsys):
    from lhd.scenes.objects import CATALOGUE
    with pytest.raises(SystemExit):
        main(["plan", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert all(k.name in text for k in CATALOGUE)


def test_readme_lists_every_known_object():
    from pathlib import Path
    from lhd.scenes.objects import CATALOGUE
    import re
    text = " ".join((Path(__file__).resolve().parents[2] / "README.md").read_text().split())
    listed = re.search(r"The known objects[^:]*:([^.]*)\.", text).group(1)
    assert sorted(n.strip() for n in listed.split(",")) == sorted(k.name for k in CATALOGUE)


def test_app_bad_port_a_taken_address_or_a_bad_checkpoint_is_one_line(capsys):
    import socket
    from lhd.app.driver import free_port
    code, _, err = run(["app", "--port", "0"], capsys)
    assert code == 2 and "--port must be in 1..65535" in err
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        code, _, err = run(["app", "--port", str(taken.getsockname()[1])], capsys)
    assert code == 2 and err.startswith("lhd: error: cannot serve on 127.0.0.1:") and err.count("\n") == 1
    code, _, err = run(["app", "--port", str(free_port()), "--checkpoint", "/nonexistent/ck"], capsys)
    assert code == 2 and "no checkpoint directory" in err and err.count("\n") == 1
