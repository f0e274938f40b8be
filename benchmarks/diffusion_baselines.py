"""Sanity of the trajectory-diffusion baselines (issue 16): single robots on the empty map and on
Drop-Region (50 cases each, every baseline), and MMD with 3 robots on Drop-Region (its paper's
regime), judged by validate_plan. Goals: the object's true position (the baselines' best case).

Case i of a setting: variant i % 12, case i // 12 of lhd.planning.problems.sample_case (the empty
map has one variant). Results go to a resumable JSONL file; the script prints a table (success,
median and mean planning time, path length, failures by status) and draws each setting's first
failed plans to --figures for inspection.

    python benchmarks/diffusion_baselines.py                         # 50 cases per setting
    python benchmarks/diffusion_baselines.py --cases 10 --methods mpd,mmd
    python benchmarks/diffusion_baselines.py --methods smd --robots 1      # single robots only
"""
from __future__ import annotations

import argparse
import sys
import time
import traceback
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import Progress, Results, emit_table, failure_counts  # noqa: E402

from lhd.evaluation.bench.methods import MethodOptions, MethodSet  # noqa: E402
from lhd.evaluation.metrics import plan_metrics  # noqa: E402
from lhd.planning.problems import sample_case  # noqa: E402
from lhd.scenes.families import NUM_VARIANTS  # noqa: E402

SETTINGS = (("empty", 1), ("drop_region", 1), ("drop_region", 3))      # (family, robots)


def problem_of(family: str, robots: int, i: int):
    variants = 1 if family == "empty" else NUM_VARIANTS
    return sample_case(family, i % variants, robots, i // variants)


def run(methods, settings, cases: int, cutoff: float, results: Results, figures: Path | None, checkpoints) -> None:
    from lhd.visualisation.plots import plot_plan
    ms = MethodSet(MethodOptions(time_budget=cutoff, diffusion=checkpoints))
    todo = [(m, f, n, i) for m in methods for f, n in settings for i in range(cases)
            if not results.has(f"{m}|{f}|{n}|{i}")]
    prog = Progress(len(todo), "diffusion baselines")
    drawn: dict = {}
    for m, f, n, i in todo:
        key = f"{m}|{f}|{n}|{i}"
        try:
            problem = problem_of(f, n, i)
            ms.warm(m, problem)
            t0 = time.perf_counter()
            plan = ms.get(m).plan(problem, seed=i)
            row = plan_metrics(problem.scene, plan)
            row.update(wall_s=time.perf_counter() - t0, robot_status=[r.status.value for r in plan.robots],
                       planning_time_s=plan.timings["planning"], failure=plan.info.get("failure"))
            if not plan.success and figures is not None and drawn.get((m, f, n), 0) < 3:
                figures.mkdir(parents=True, exist_ok=True)
                plot_plan(problem.scene, plan, figures / f"{m}-{f}-{n}-{i}.png")
                drawn[(m, f, n)] = drawn.get((m, f, n), 0) + 1
        except Exception as e:                                  # one case's crash is a recorded failure
            row = {"success": 0.0, "error": f"{type(e).__name__}: {e}", "trace": traceback.format_exc(limit=3)}
        results.add(key, {"method": m, "family": f, "robots": n, "case": i, **row})
        prog.step(key)


def table(results: Results, methods, settings) -> list[str]:
    lines = ["| method | map | robots | cases | S | T median s | T mean s | L m (successes) | failures |",
             "|---|---|---|---|---|---|---|---|---|"]
    for m in methods:
        for f, n in settings:
            rows = [r for r in results.rows.values() if r["method"] == m and r["family"] == f and r["robots"] == n]
            if not rows:
                continue
            t = [r["planning_time_s"] for r in rows if "planning_time_s" in r]
            ok = [r for r in rows if r["success"]]
            length = np.mean([r["path_length_m"] for r in ok]) if ok and "path_length_m" in ok[0] else float("nan")
            lines.append(f"| {m} | {f} | {n} | {len(rows)} | {np.mean([r['success'] for r in rows]):.2f} | "
                         f"{np.median(t):.2f} | {np.mean(t):.2f} | {length:.2f} | {failure_counts(rows) or '-'} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--methods", default="dm,mpd,mmd,smd", help="baselines (default all four), true goals")
    ap.add_argument("--cases", type=int, default=50)
    ap.add_argument("--cutoff", type=float, default=60.0, help="seconds per case (MMD's protocol: 60)")
    ap.add_argument("--checkpoints", default=None, help="model folder (default: the shipped models)")
    ap.add_argument("--robots", type=int, nargs="+", default=None, help="only the settings of these team sizes")
    ap.add_argument("--out", default="benchmarks/results/diffusion_baselines.jsonl")
    ap.add_argument("--figures", default="benchmarks/results/diffusion_baselines")
    args = ap.parse_args()
    methods = [f"{m.strip()}-true" for m in args.methods.split(",") if m.strip()]
    settings = [st for st in SETTINGS if args.robots is None or st[1] in args.robots]
    results = Results(Path(args.out))
    run(methods, settings, args.cases, args.cutoff, results, Path(args.figures) if args.figures else None,
        args.checkpoints)
    emit_table(table(results, methods, settings), Path(args.out).with_suffix(".md"))


if __name__ == "__main__":
    main()
