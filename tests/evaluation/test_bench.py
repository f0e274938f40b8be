"""lhd bench: files, resume, shards + merge, crash and timeout rows, the validator as the only judge,
the table's marks, bad input."""
from __future__ import annotations

import json
import os
import signal
import time

import numpy as np
import pytest

from lhd.cli.main import main
from lhd.evaluation.bench import methods as bench_methods
from lhd.evaluation.bench import report, runner
from lhd.planning.interface import Plan, RobotResult, RobotStatus
from lhd.planning.trajectory import Trajectory
from lhd.planning.validation import validate_plan


class Straight:
    """Every robot straight to its goal at once (no coordination): judged like any planner."""
    name = "straight"

    def plan(self, problem, seed=0):
        from lhd.baselines.goals import true_goals
        states = np.linspace(problem.starts, true_goals(problem), 20)
        traj = Trajectory.from_states(states, 0.5)
        return Plan(self.name, validate_plan(problem, traj).robots, {"total": 0.001})


class Cheat:
    """Claims success for a trajectory that drives every robot to one point (collisions)."""
    name = "cheat"

    def plan(self, problem, seed=0):
        states = np.linspace(problem.starts, np.zeros_like(problem.starts), 10)
        t = np.arange(10.0)
        robots = tuple(RobotResult(i, "x", (0.0, 0.0), (0.0, 0.0), np.column_stack([t, states[:, i]]), True, (),
                                   RobotStatus.REACHED) for i in range(problem.num_robots))
        return Plan(self.name, robots, {"total": 0.001})


class Crash:
    name = "crash"

    def plan(self, problem, seed=0):
        raise RuntimeError("boom")


class Sleepy:
    name = "sleepy"

    def plan(self, problem, seed=0):
        time.sleep(30)


class Stuck:
    """Hangs where SIGALRM cannot reach it (as native code holding the interpreter would)."""
    name = "stuck"

    def plan(self, problem, seed=0):
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGALRM})
        time.sleep(600)


class Dies:
    """Takes its process down with it (as a segfault in a native planner would)."""
    name = "dies"

    def plan(self, problem, seed=0):
        os._exit(3)


@pytest.fixture(autouse=True)
def extra_methods(monkeypatch):
    monkeypatch.setitem(bench_methods.EXTRA, "straight", lambda opt: Straight())
    monkeypatch.setitem(bench_methods.EXTRA, "cheat", lambda opt: Cheat())
    monkeypatch.setitem(bench_methods.EXTRA, "crash", lambda opt: Crash())
    monkeypatch.setitem(bench_methods.EXTRA, "sleepy", lambda opt: Sleepy())
    monkeypatch.setitem(bench_methods.EXTRA, "stuck", lambda opt: Stuck())
    monkeypatch.setitem(bench_methods.EXTRA, "dies", lambda opt: Dies())


def bench(out, *extra, methods="lhd-oracle,eecbs-true,straight"):
    return main(["bench", "table2", "--methods", methods, "--families", "drop_region", "--robots", "3",
                 "--variants", "1", "--cases", "2", "--cutoff", "30", "--out", str(out), *extra])


def rows_of(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_table2_writes_rows_table_and_plot_and_resumes(tmp_path, capsys):
    assert bench(tmp_path) == 0
    rows = rows_of(tmp_path / "table2.jsonl")
    assert len(rows) == 6 and len({r["key"] for r in rows}) == 6
    for r in rows:
        for field in ("method", "family", "variant", "case", "robots", "robot_status", "machine", "outcome",
                      "success", "planning_time_s", "path_length_m", "smoothness", "energy"):
            assert field in r, field
        assert len(r["robot_status"]) == 3 and r["outcome"] == "ok"
    oracle = [r for r in rows if r["method"] == "lhd-oracle"]
    assert all(r["success"] == 1.0 for r in oracle)
    assert {r["solver"] for r in rows if r["method"] == "eecbs-true"} == {"ecbs+prioritised 32x32"}
    md = (tmp_path / "table2.md").read_text()
    assert "## drop_region" in md and "| lhd-oracle | eecbs-true | straight |" in md and "`~x~`" in md
    assert (tmp_path / "table2.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "ETA" in capsys.readouterr().err
    # resume: nothing new; a torn last line is re-planned, once
    assert bench(tmp_path) == 0
    assert len(rows_of(tmp_path / "table2.jsonl")) == 6
    text = (tmp_path / "table2.jsonl").read_text().splitlines(keepends=True)
    (tmp_path / "table2.jsonl").write_text("".join(text[:-1]) + text[-1][:20])
    assert bench(tmp_path) == 0
    store = runner.Store(tmp_path / "table2.jsonl")
    assert len(store.rows) == 6 and set(store.rows) == {r["key"] for r in rows}


def test_a_resume_with_other_settings_is_refused_not_taken_as_done(tmp_path, capsys):
    assert bench(tmp_path, methods="straight") == 0
    before = (tmp_path / "table2.jsonl").read_text()
    assert all(r["settings"] == {"cutoff_s": 30.0} for r in rows_of(tmp_path / "table2.jsonl"))
    capsys.readouterr()
    # the same cases with another cutoff have the same keys: refused, the rows untouched
    assert main(["bench", "table2", "--methods", "straight", "--families", "drop_region", "--robots", "3",
                 "--variants", "1", "--cases", "2", "--cutoff", "8", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "2 of these cases made with other settings" in err[0] and "cutoff_s 30.0 there" in err[0]
    assert (tmp_path / "table2.jsonl").read_text() == before
    # a row from before rows kept their settings is judged by its cutoff
    rows = rows_of(tmp_path / "table2.jsonl")
    for r in rows:
        del r["settings"]
    (tmp_path / "table2.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert bench(tmp_path, methods="straight") == 0
    assert bench(tmp_path, "--cutoff", "9", methods="straight") == 2


def test_result_settings_name_the_weights_not_the_path(tmp_path):
    import shutil
    from lhd.planning.learned import SHIPPED_CHECKPOINT
    opts = bench_methods.MethodOptions
    shipped = bench_methods.result_settings("lhd-learned", opts())
    copy = tmp_path / "copy"
    shutil.copytree(SHIPPED_CHECKPOINT, copy)
    assert bench_methods.result_settings("lhd-learned#4", opts(checkpoint=str(copy))) == shipped
    assert bench_methods.result_settings(f"lhd-learned@{copy}", opts()) == shipped
    assert bench_methods.result_settings("ompl-rrtc-grounding", opts())["checkpoint"] == shipped["checkpoint"]
    retrained = tmp_path / "retrained"
    shutil.copytree(SHIPPED_CHECKPOINT, retrained)
    w = retrained / "model.safetensors"
    w.write_bytes(w.read_bytes()[:-4] + b"\0\0\0\1")
    assert bench_methods.result_settings("lhd-learned", opts(checkpoint=str(retrained)))["checkpoint"] != shipped["checkpoint"]
    assert "checkpoint" not in bench_methods.result_settings("lhd-oracle", opts())
    assert "checkpoint" not in bench_methods.result_settings("ompl-rrtc-true", opts())
    assert bench_methods.result_settings("eecbs-true", opts())["eecbs"] == "stand-in ecbs+prioritised"
    assert bench_methods.result_settings("eecbs-safe-true", opts())["eecbs"] == "stand-in"
    assert bench_methods.result_settings("ompl-prrt-true", opts(prrt_chunk=0.25))["prrt_chunk_s"] == 0.25
    assert bench_methods.result_settings("mpd-true", opts())["diffusion"] != "missing"


def test_two_shards_merged_equal_one_run(tmp_path, capsys):
    assert bench(tmp_path / "one", methods="lhd-oracle,straight") == 0
    assert bench(tmp_path / "s1", "--shard", "1/2", methods="lhd-oracle,straight") == 0
    assert bench(tmp_path / "s2", "--shard", "2/2", methods="lhd-oracle,straight") == 0
    s1, s2 = rows_of(tmp_path / "s1" / "table2.jsonl"), rows_of(tmp_path / "s2" / "table2.jsonl")
    assert len(s1) == len(s2) == 2 and not {r["key"] for r in s1} & {r["key"] for r in s2}
    assert main(["bench", "merge", str(tmp_path / "s1"), str(tmp_path / "s2"), "--out", str(tmp_path / "m")]) == 0
    one = {r["key"]: r for r in rows_of(tmp_path / "one" / "table2.jsonl")}
    merged = {r["key"]: r for r in rows_of(tmp_path / "m" / "table2.jsonl")}
    assert set(one) == set(merged)
    for k in one:
        assert one[k]["robot_status"] == merged[k]["robot_status"]
        assert one[k]["path_length_m"] == pytest.approx(merged[k]["path_length_m"])
    assert (tmp_path / "m" / "table2.md").exists() and (tmp_path / "m" / "table2.png").exists()
    # a shard run with another cutoff does not join the others' tables
    assert bench(tmp_path / "s3", "--shard", "2/2", "--cutoff", "9", methods="lhd-oracle,straight") == 0
    capsys.readouterr()
    assert main(["bench", "merge", str(tmp_path / "s1"), str(tmp_path / "s3"), "--out", str(tmp_path / "m2")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "rows were made with other settings" in err[0] and not (tmp_path / "m2").exists()


def test_crash_and_cheat_are_recorded_and_the_run_goes_on(tmp_path):
    assert bench(tmp_path, methods="crash,cheat,straight") == 0
    rows = rows_of(tmp_path / "table2.jsonl")
    crash = [r for r in rows if r["method"] == "crash"]
    assert len(crash) == 2 and all(r["outcome"] == "crash" and "boom" in r["error"] and r["success"] == 0 for r in crash)
    cheat = [r for r in rows if r["method"] == "cheat"]
    assert all(r["success"] == 0 and r["self_reported_success"] for r in cheat)
    assert all("robot_collision" in r["robot_status"] or "obstacle_collision" in r["robot_status"] for r in cheat)
    assert len([r for r in rows if r["method"] == "straight"]) == 2
    assert "0/2 solved, crash x2" in (tmp_path / "table2.md").read_text()


def test_a_method_past_the_cutoff_is_stopped_as_a_timeout(tmp_path, monkeypatch):
    monkeypatch.setattr(runner, "GRACE_S", 0.5)
    t0 = time.perf_counter()
    assert main(["bench", "table2", "--methods", "sleepy,straight", "--families", "room", "--robots", "3",
                 "--variants", "1", "--cases", "1", "--cutoff", "0.5", "--out", str(tmp_path)]) == 0
    assert time.perf_counter() - t0 < 20
    rows = {r["method"]: r for r in rows_of(tmp_path / "table2.jsonl")}
    assert rows["sleepy"]["outcome"] == "timeout" and rows["sleepy"]["success"] == 0
    assert rows["straight"]["outcome"] == "ok"


def test_workers_plan_the_same_rows(tmp_path):
    assert bench(tmp_path / "w2", "--workers", "2", methods="straight,crash") == 0
    assert bench(tmp_path / "w1", methods="straight,crash") == 0
    a = {r["key"]: (r["outcome"], r.get("robot_status")) for r in rows_of(tmp_path / "w2" / "table2.jsonl")}
    b = {r["key"]: (r["outcome"], r.get("robot_status")) for r in rows_of(tmp_path / "w1" / "table2.jsonl")}
    assert a == b and len(a) == 4


def test_a_worker_that_hangs_or_dies_is_a_row_and_the_run_goes_on(tmp_path, monkeypatch):
    """--workers: the parent kills a worker past its deadline (SIGALRM blocked) and replaces one that died."""
    monkeypatch.setattr(runner, "GRACE_S", 0.5)
    monkeypatch.setattr(runner, "KILL_AFTER_S", 2.0)
    t0 = time.perf_counter()
    assert main(["bench", "table2", "--methods", "stuck,dies,straight", "--families", "room", "--robots", "3",
                 "--variants", "1", "--cases", "2", "--cutoff", "0.5", "--workers", "2", "--out", str(tmp_path)]) == 0
    assert time.perf_counter() - t0 < 60
    rows = rows_of(tmp_path / "table2.jsonl")
    by = {}
    for r in rows:
        by.setdefault(r["method"], []).append(r)
    assert len(rows) == 6 and {len(v) for v in by.values()} == {2}
    assert all(r["outcome"] == "timeout" and "was killed" in r["error"] for r in by["stuck"])
    assert all(r["outcome"] == "crash" and "exit code 3" in r["error"] for r in by["dies"])
    assert all(r["outcome"] == "ok" for r in by["straight"])
    assert all(r["family"] == "room" and r["robots"] == 3 and r["success"] == 0 for r in by["stuck"] + by["dies"])


def _row(method, success, t, n=3):
    return {"method": method, "family": "room", "robots": n, "success": success, "planning_time_s": t,
            "path_length_m": 10.0, "variant": 0, "case": 0, "outcome": "ok", "robot_status": []}


def test_marks_grey_below_half_and_bold_best_of_the_reliable():
    groups = {"a": [_row("a", 1.0, 0.5), _row("a", 1.0, 0.5)], "b": [_row("b", 1.0, 0.2), _row("b", 0.0, 9.0)],
              "c": [_row("c", 0.0, 0.1), _row("c", 0.0, 0.1)], "d": [_row("d", 1.0, 0.1), _row("d", 0.0, 0.1)]}
    cells = report._cells(groups, report.MAIN)
    assert cells[("a", "success")] == "**1.00**" and cells[("a", "planning_time_s")] == "**0.50**"
    assert cells[("b", "success")] == "0.50" and cells[("b", "planning_time_s")] == "0.20"   # S 0.5: neither
    assert cells[("c", "success")] == "~0.00~" and cells[("c", "planning_time_s")] == "~-~"
    assert cells[("d", "planning_time_s")] == "0.10"                    # faster, but S < 0.8: not bold


@pytest.mark.parametrize("args", [
    ["--methods", "nope"], ["--families", "kitchen"], ["--shard", "3/2"], ["--shard", "x"], ["--robots", "0"],
    ["--eecbs", "/nonexistent/eecbs"], ["--variants", "13"],
    ["--cutoff", "0"], ["--cases", "0"], ["--variants", "0"],             # a 0 is refused, not read as "not given"
    ["--cutoff", "nan"], ["--cutoff", "inf"],
    ["--checkpoint", "/nonexistent/ck"], ["--diffusion", "/nonexistent/models"]])   # not every case a crash row
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, args):
    assert main(["bench", "table2", "--out", str(tmp_path), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("lhd: error:")


@pytest.mark.parametrize("experiment,option", [("table4", "--cases"), ("reachability", "--variants")])
def test_an_option_the_experiment_does_not_use_is_refused_with_what_to_give(tmp_path, capsys, experiment, option):
    assert main(["bench", experiment, "--out", str(tmp_path), option, "3"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"does not use {option}" in err[0] and not (tmp_path / f"{experiment}.jsonl").exists()


def test_merge_of_a_folder_without_rows_is_bad_input(tmp_path, capsys):
    assert main(["bench", "merge", str(tmp_path)]) == 2
    assert "no table2.jsonl" in capsys.readouterr().err
    (tmp_path / "table2.jsonl").write_text('{"key": "a", "success": 1.0}\n[1, 2]\n')   # JSON, but no row
    assert main(["bench", "merge", str(tmp_path), "--out", str(tmp_path / "m")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "line 2 is not a bench row" in err[0]
    (tmp_path / "table2.jsonl").write_bytes(b"\xff\xfe binary")
    assert main(["bench", "merge", str(tmp_path)]) == 2
    assert "not UTF-8 text" in capsys.readouterr().err


def test_ablation_rows_switch_one_heuristic_off(tmp_path):
    methods = "lhd-oracle/full,lhd-oracle/no-heat-kernel,lhd-oracle/no-guidance"
    assert main(["bench", "ablation", "--methods", methods, "--variants", "1", "--cases", "1",
                 "--out", str(tmp_path)]) == 0
    rows = {r["method"]: r for r in rows_of(tmp_path / "ablation.jsonl")}
    assert set(rows) == set(methods.split(",")) and all(r["robots"] == 6 for r in rows.values())
    assert rows["lhd-oracle/full"]["success"] == 1.0
    md = (tmp_path / "ablation.md").read_text()
    assert "## drop_region, 6 robots" in md and "| lhd-oracle/no-heat-kernel |" in md
    planner = bench_methods.MethodSet(bench_methods.MethodOptions()).get("lhd-oracle/no-robot-coordination")
    sampler = planner.config.sampler
    assert sampler.retreat_steps == 0 and not sampler.pair_shield and sampler.barrier_gain == 0 and sampler.trust_region


def test_ablation_rows_use_the_langevin_sampler():
    """The switches are the Langevin sampler's; under the default (prioritised) coordination every row
    would plan as the full planner."""
    methods = bench_methods.MethodSet(bench_methods.MethodOptions())
    for name in ("lhd-oracle/full", "lhd-oracle/no-guidance", "lhd-oracle/no-heat-kernel-no-shield"):
        assert methods.get(name).config.coordination.method == "langevin"


def test_gaussian_kernel_points_through_walls_at_the_goal():
    from lhd.evaluation.bench.gaussian import gaussian_score
    pts = np.array([[[0.0, 0.0], [1.0, 0.0]]])
    s = gaussian_score(pts, np.array([[0.5, 0.0]]), np.array([0.5]))
    assert np.allclose(s[0, 0, :, 0], [2.0, -2.0]) and np.allclose(s[..., 1], 0.0)


def test_table3_problems_share_nine_instructions(tmp_path):
    from lhd.evaluation.bench.experiments import Case
    problem = Case("table3", "lhd-learned", "conveyor", 0, 0, 15).problem()
    assert problem.num_robots == 15 and len({t.instruction for t in problem.tasks}) == 9
    assert len(problem.scene.objects) == 15
    assert main(["bench", "table3", "--methods", "lhd-oracle", "--families", "conveyor", "--robots", "15",
                 "--variants", "1", "--cases", "1", "--out", str(tmp_path)]) == 0
    md = (tmp_path / "table3.md").read_text()
    assert "shared-goal rule" in md and "| 15 | S |" in md


def test_table4_renders_each_layout_in_every_style(tmp_path, capsys):
    from lhd.evaluation.bench.experiments import SHIFTS, Case
    a, b = Case("table4", "m", "room", 1, 0, 3, "default").problem(), Case("table4", "m", "room", 1, 0, 3, "dark").problem()
    assert np.allclose(a.starts, b.starts) and a.scene.boxes == b.scene.boxes
    assert not np.array_equal(a.scene.image, b.scene.image)
    assert main(["bench", "table4", "--methods", "lhd-oracle", "--robots", "3", "--variants", "1",
                 "--out", str(tmp_path)]) == 0
    rows = rows_of(tmp_path / "table4.jsonl")
    assert sorted(r["style"] for r in rows) == sorted(SHIFTS) and len({r["key"] for r in rows}) == 5
    assert "| 3 robots, lhd-oracle | 1.00 | 1.00 | 1.00 | 1.00 | 1.00 |" in (tmp_path / "table4.md").read_text()
    assert main(["bench", "table4", "--checkpoint", str(tmp_path / "nope"), "--out", str(tmp_path)]) == 2
    assert "is not a folder" in capsys.readouterr().err
    from lhd.cli.bench import _checkpoint_methods            # packaged checkpoints by name, others by path
    assert _checkpoint_methods("minilm-64,minilm-64-robust") == ["lhd-learned@minilm-64", "lhd-learned@minilm-64-robust"]
    assert _checkpoint_methods(str(tmp_path)) == [f"lhd-learned@{tmp_path.resolve()}"]


def test_views_name_their_own_rows_and_reach_the_learned_field(tmp_path, capsys):
    from lhd.evaluation.bench.methods import MethodError, MethodOptions, MethodSet, expand_methods, with_views
    assert main(["bench", "table4", "--checkpoint", "minilm-64", "--views", "2", "--robots", "3", "--variants", "1",
                 "--out", str(tmp_path)]) == 0
    rows = rows_of(tmp_path / "table4.jsonl")
    assert {r["method"] for r in rows} == {"lhd-learned@minilm-64#2"} and len(rows) == 5
    assert "lhd-learned@minilm-64#2" in (tmp_path / "table4.md").read_text()
    methods = MethodSet(MethodOptions())
    assert methods.get("lhd-learned#4").provider.views == 4 and methods.get("lhd-learned").provider.views == 1
    assert methods.get("lhd-learned@minilm-64-robust#8").provider.views == 8
    assert methods.get("lhd-learned:langevin#2").provider is methods.get("lhd-learned#2").provider
    assert [with_views(m, 4) for m in expand_methods(["lhd", "eecbs-true", "lhd-learned#2"])] \
        == ["lhd-learned#4", "lhd-oracle", "eecbs-true", "lhd-learned#4"]
    for bad in ("lhd-oracle#4", "eecbs-true#2", "lhd-learned#3"):
        with pytest.raises(MethodError, match="applies to the lhd-learned methods only"):
            expand_methods([bad])
    assert main(["bench", "table4", "--views", "3", "--out", str(tmp_path)]) == 2
    assert "--views must be 1, 2, 4 or 8" in capsys.readouterr().err


def test_reachability_sealed_apple_lhd_reaches_the_open_one_nearest_goal_baseline_does_not(tmp_path):
    from lhd.config import RobotConfig
    from lhd.planning.problems import reachability_case
    from lhd.planning.validation import connected_goals
    problem = reachability_case("drop_region", 3, 0)
    sealed, open_ = (np.array(o.position) for o in problem.scene.objects[:2])
    assert [o.kind for o in problem.scene.objects[:2]] == ["apple", "apple"]
    assert connected_goals(problem.scene, problem.starts[0], np.stack([sealed, open_]), RobotConfig()).tolist() \
        == [False, True]
    assert main(["bench", "reachability", "--methods", "lhd-oracle,eecbs-true", "--robots", "3", "--cases", "4",
                 "--cutoff", "8", "--out", str(tmp_path)]) == 0
    rows = rows_of(tmp_path / "reachability.jsonl")
    assert len(rows) == 8 and {r["family"] for r in rows} == {"drop_region", "conveyor", "room", "shelf"}
    nearest = {r["case"]: r["sealed_nearest"] for r in rows}
    assert nearest == {0: True, 1: True, 2: True, 3: False}          # trials 0-2: the baselines get the sealed apple
    by = {(r["method"], r["case"]): r["robot_status"][0] for r in rows}
    assert all(by[("lhd-oracle", t)] == "reached" for t in range(4))
    assert [by[("eecbs-true", t)] == "reached" for t in range(4)] == [False, False, False, True]
    md = (tmp_path / "reachability.md").read_text()
    assert "sealed one in 3 of 4 problems" in md and "| lhd-oracle | 1.00 |" in md and "| eecbs-true | 0.25 |" in md
    assert (tmp_path / "reachability.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_robot0_counts_only_validated_arrivals_within_the_cutoff():
    rows = [{"outcome": "ok", "robot_status": ["reached", "robot_collision"]},
            {"outcome": "timeout", "robot_status": ["reached"]}, {"outcome": "crash"},
            {"outcome": "ok", "robot_status": ["goal_not_reached"]}]
    assert report.robot0_reached(rows) == 0.25 and np.isnan(report.robot0_reached([]))


def test_sigterm_stops_the_run_keeps_its_rows_and_records_no_case_it_cut_short(tmp_path):
    """A scheduler's SIGTERM, to the workers and then the parent: exit 130, the finished rows and the
    report kept, and the cases in flight left out (not rows of crashes), so the same command resumes them."""
    import multiprocessing
    import threading

    def stop():
        time.sleep(3.0)
        for child in multiprocessing.active_children():
            os.kill(child.pid, signal.SIGTERM)
        time.sleep(1.0)
        os.kill(os.getpid(), signal.SIGTERM)

    old = signal.getsignal(signal.SIGTERM)
    threading.Thread(target=stop, daemon=True).start()
    t0 = time.perf_counter()
    rc = main(["bench", "table2", "--methods", "sleepy,straight", "--families", "room", "--robots", "3",
               "--variants", "1", "--cases", "2", "--cutoff", "60", "--workers", "2", "--out", str(tmp_path)])
    assert rc == 130 and time.perf_counter() - t0 < 30
    assert signal.getsignal(signal.SIGTERM) is old                  # the caller's handler is back
    rows = rows_of(tmp_path / "table2.jsonl")
    assert rows and all(r["outcome"] == "ok" and r["method"] == "straight" for r in rows)
    assert (tmp_path / "table2.md").exists()


def test_table2_report_counts_solved_per_variant_and_names_its_layout():
    rows = [dict(_row("a", s, 1.0), family="conveyor", variant=v, case=c)
            for v, c, s in ((0, 0, 1.0), (0, 1, 0.0), (1, 0, 0.0), (1, 1, 0.0), (2, 0, 1.0))]
    md = report.table2_markdown(rows)
    assert "| n | method | v0 | v1 | v2 |" in md
    assert "| 3 | a | 1/2 | 0/2 | 1/1 |" in md
    assert "v1: w0 0.7, y1 0.35, w1 1.2" in md          # the long belts of conveyor's variant 1
    assert "Variants" not in report.table2_markdown([dict(r, family="maze-32-32-2") for r in rows])
