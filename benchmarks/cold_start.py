"""Cold start: wall time from the shell prompt to the written plan of the learned demo.

Each run is a fresh process (`lhd demo --out DIR`, as a user types it), timed from launch to exit
(plan.json, plan.png, plan.gif written) and to plan.json's modification time, with the CPU time
(user + system) the process used: on a machine that other jobs keep busy the wall time follows the
load, the CPU time much less. Rows: the demo with the instruction embeddings in the disk cache (the
usual case after a first call), and with an empty cache (the text encoder imported and run), and
`python -c "import torch"` for reference (the floor of a learned plan). With --baseline SRC (the
src/ directory of another checkout, e.g. a `git worktree` of an older commit) each cached run of
this tree alternates with one of SRC's, so that both see the same load. With --phases, a second
table: where the cached demo's time goes, phase by phase (wall and CPU seconds), in fresh processes
that run the steps of `lhd demo` (lhd.cli.main.cmd_demo) one by one under the settings of `lhd demo`
(lhd.cli.main.command_settings). Prints markdown tables and writes them to docs/benchmarks/cold_start.md.

    python benchmarks/cold_start.py [--runs 5] [--baseline OLD/src] [--phases]
"""
from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import emit_table  # noqa: E402

LHD = [sys.executable, "-m", "lhd.cli.main"]


def wall(cmd: list[str], env: dict, plan: Path | None = None) -> tuple[float, float, float]:
    """(seconds from launch to exit, seconds from launch to `plan`'s modification (nan without it),
    CPU seconds of the process and its children) of one fresh process (fails loudly on a non-zero exit)."""
    if plan is not None and plan.exists():
        plan.unlink()
    t0, start = time.perf_counter(), time.time()
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    err = p.stderr.read()
    _, status, usage = os.wait4(p.pid, 0)
    dt = time.perf_counter() - t0
    p.returncode = code = os.waitstatus_to_exitcode(status)      # reaped here (wait4), for its CPU time
    if code:
        raise SystemExit(f"{' '.join(cmd)} failed ({code}): {err.strip()[-400:]}")
    return dt, (plan.stat().st_mtime - start if plan is not None else float("nan")), usage.ru_utime + usage.ru_stime


def commit_of(src: str) -> str:
    """The short commit of the checkout holding `src` ('' outside git)."""
    p = subprocess.run(["git", "-C", src, "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    return p.stdout.strip() if p.returncode == 0 else ""


def measure(runs: int, tmp: Path, baseline: str | None) -> dict[str, list[tuple[float, float, float]]]:
    """The rows' runs: {name: [(exit s, plan.json s, CPU s), ...]}."""
    cached = {**os.environ, "LHD_CACHE_DIR": str(tmp / "cache")}
    demo, plan = LHD + ["demo", "--out", str(tmp / "demo")], tmp / "demo" / "plan.json"
    trees = {"lhd demo, embeddings cached": cached}
    if baseline:
        trees[f"baseline (commit {commit_of(baseline) or baseline}): lhd demo, embeddings cached"] = {
            **cached, "PYTHONPATH": baseline}
    for env in trees.values():
        wall(demo, env)                                     # fills the embedding cache (and the OS file cache)
    rows: dict[str, list] = {name: [] for name in trees}
    for _ in range(runs):                                   # alternating: both trees under the same load
        for name, env in trees.items():
            rows[name].append(wall(demo, env, plan))
    rows["lhd demo, empty embedding cache"] = [
        wall(demo, {**os.environ, "LHD_CACHE_DIR": str(tmp / f"empty{k}")}, plan) for k in range(runs)]
    rows["python -c 'import torch' (floor)"] = [wall([sys.executable, "-c", "import torch"], dict(os.environ))
                                                for _ in range(runs)]
    return rows


def table(rows: dict, runs: int, loads: tuple[float, float]) -> list[str]:
    lines = [f"Cold start, {runs} fresh processes each ({os.cpu_count()} CPU cores, 1-minute load average "
             f"{loads[0]:.1f} at the start, {loads[1]:.1f} at the end; target: <= 3 s for the cached demo). "
             f"Command: `python benchmarks/cold_start.py{''.join(' ' + a for a in sys.argv[1:])}`.", "",
             "| run | median s to exit (plan.json, .png, .gif written) | min | max | median s to plan.json | "
             "median CPU s | runs to exit (s) |", "|---|---|---|---|---|---|---|"]
    for name, rs in rows.items():
        ts, js, cs = [r[0] for r in rs], [r[1] for r in rs], [r[2] for r in rs]
        lines.append(f"| {name} | {statistics.median(ts):.2f} | {min(ts):.2f} | {max(ts):.2f} | "
                     f"{statistics.median(js):.2f} | {statistics.median(cs):.2f} | "
                     + ", ".join(f"{t:.2f}" for t in ts) + " |")
    return lines


PHASES = ("lhd.cli.main imported", "numpy, scipy, PIL; the demo scene", "import torch",
          "checkpoint loaded (make_provider)", "planner imported (lhd.planning.heat_planner)",
          "plan (network, coordination, validation)",
          "plan.json written", "matplotlib imported (lhd.visualisation.plots)", "plan.gif drawn",
          "plan.png drawn")


def phase_child(out: str) -> None:
    """In a fresh process: cmd_demo's steps with the cached embeddings, each timed; prints one JSON
    line {phase: [wall s, CPU s]}."""
    import json
    marks = [(time.perf_counter(), time.process_time())]

    def mark():
        marks.append((time.perf_counter(), time.process_time()))

    import lhd.cli.main as cli
    cli.command_settings("demo")                      # as main() sets up `lhd demo`
    mark()
    from lhd.config import PlannerConfig
    from lhd.planning.interface import Problem
    from lhd.scenes.scene import Scene
    d = json.loads(cli.DEMO_FILE.read_text())
    problem = Problem.from_instructions(Scene.from_dict(d["scene"]), d["starts"], d["instructions"])
    mark()
    import torch  # noqa: F401
    mark()
    cfg = PlannerConfig()
    provider = cli.make_provider("learned", cfg)
    mark()
    from lhd.planning.heat_planner import HeatDiffusionPlanner
    mark()
    plan = HeatDiffusionPlanner(provider, config=cfg).plan(problem, seed=0)
    mark()
    from lhd.export import write_plan_files
    write_plan_files(problem, plan, out, cfg.robot.radius, ("json",))
    mark()
    from lhd.visualisation.plots import animate_plan, plot_plan
    mark()
    animate_plan(problem.scene, plan, Path(out) / "plan.gif", cfg.robot.radius)
    mark()
    plot_plan(problem.scene, plan, Path(out) / "plan.png", cfg.robot.radius)
    mark()
    print(json.dumps({name: [b[0] - a[0], b[1] - a[1]] for name, a, b in zip(PHASES, marks, marks[1:])}))
    cli._exit_without_teardown(0)                    # as the console script exits


def phases(runs: int, tmp: Path) -> list[str]:
    """The phase table: medians over `runs` fresh processes; the rest of each run's wall time (the
    interpreter's start, this script's imports, the exit) in the last row."""
    import json
    env = {**os.environ, "LHD_CACHE_DIR": str(tmp / "cache")}
    rows, rest = [], []
    for _ in range(runs):
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, __file__, "--phase-child", str(tmp / "phases")], env=env,
                           capture_output=True, text=True, check=True)
        rows.append(json.loads(p.stdout.strip().splitlines()[-1]))
        rest.append(time.perf_counter() - t0 - sum(w for w, _ in rows[-1].values()))
    lines = ["", f"Where the cached demo's time goes (`--phases`: {runs} fresh processes running the steps of "
             "`lhd demo` one by one; medians).", "", "| phase | wall s | CPU s |", "|---|---|---|"]
    for name in PHASES:
        lines.append(f"| {name} | {statistics.median(r[name][0] for r in rows):.3f} | "
                     f"{statistics.median(r[name][1] for r in rows):.3f} |")
    lines.append(f"| the rest: interpreter start, this script's imports, exit | {statistics.median(rest):.3f} | |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--baseline", help="src/ directory of another checkout, timed alternately with this one")
    ap.add_argument("--phases", action="store_true", help="also the cached demo's time phase by phase")
    ap.add_argument("--phase-child", metavar="DIR", help=argparse.SUPPRESS)     # one process of --phases
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "docs" / "benchmarks" / "cold_start.md"))
    args = ap.parse_args()
    if args.phase_child:
        return phase_child(args.phase_child)
    tmp = Path(tempfile.mkdtemp(prefix="lhd-cold-"))
    start_load = os.getloadavg()[0]
    try:
        rows = measure(args.runs, tmp, args.baseline)
        extra = phases(args.runs, tmp) if args.phases else []
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    emit_table(table(rows, args.runs, (start_load, os.getloadavg()[0])) + extra, Path(args.out))


if __name__ == "__main__":
    main()
