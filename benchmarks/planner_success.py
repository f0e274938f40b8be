"""Team success of a planner on the benchmark families (the paper's protocol).

Each family's 12 variants x 10 random start/goal cases (lhd.planning.problems), at
3, 6, 9 and 30 robots. Planning time is the wall clock of the plan call, heat solve
included, in a warm process: each map's solver set-up (insulators, LU factorisations,
kernels) is built once before its first case, the goals and so the heat are new each case.
Results go to a resumable JSONL file; the script prints a table and draws a plot.

    python benchmarks/planner_success.py                       # full run
    python benchmarks/planner_success.py --robots 3 6 --cases 2 # quick look
"""
from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import Results, failure_counts, run_cases  # noqa: E402

from lhd.planning.heat_planner import HeatDiffusionPlanner  # noqa: E402
from lhd.planning.problems import sample_case  # noqa: E402
from lhd.scenes.families import NUM_VARIANTS  # noqa: E402

FAMILIES = ("drop_region", "conveyor", "room", "shelf")


def run(planner, families, robots, variants, cases, results: Results) -> None:
    run_cases(planner, [(f"{planner.name}|{f}|{n}|{v}|{c}", {"family": f, "robots": n, "variant": v, "case": c},
                         (lambda f=f, n=n, v=v, c=c: (sample_case(f, v, n, c), c)))
                        for f in families for n in robots for v in variants for c in range(cases)], results)


def table(results: Results, planner: str, families, robots) -> str:
    lines = [f"planner: {planner}",
             "| family | robots | cases | team success | median time s | path length m | smoothness | "
             "min obstacle dist m | min robot dist m | failures |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for f in families:
        for n in robots:
            rows = [r for r in results.rows.values() if r["planner"] == planner and r["family"] == f and r["robots"] == n]
            if not rows:
                continue
            ok = [r for r in rows if r["success"]]
            succ = np.mean([r["success"] for r in rows])
            t = np.median([r["planning_time_s"] for r in rows if "planning_time_s" in r])

            def avg(k):
                return np.mean([r[k] for r in ok]) if ok else float("nan")
            lines.append(f"| {f} | {n} | {len(rows)} | {succ:.3f} | {t:.3f} | {avg('path_length_m'):.2f} | "
                         f"{avg('smoothness'):.2f} | {avg('min_obstacle_distance_m'):.3f} | "
                         f"{avg('min_robot_distance_m'):.3f} | {failure_counts(rows)} |")
    return "\n".join(lines)


def plot(results: Results, planner: str, families, robots, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6, 4))
    for f in families:
        xs, ys = [], []
        for n in robots:
            rows = [r for r in results.rows.values() if r["planner"] == planner and r["family"] == f and r["robots"] == n]
            if rows:
                xs.append(n)
                ys.append(np.mean([r["success"] for r in rows]))
        ax.plot(xs, ys, "o-", label=f)
    ax.set_xlabel("robots")
    ax.set_ylabel("team success")
    ax.set_ylim(0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend()
    ax.set_title(planner)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    from lhd.io import atomic_write_bytes
    atomic_write_bytes(path, buf.getvalue())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--families", nargs="+", default=list(FAMILIES))
    p.add_argument("--robots", nargs="+", type=int, default=[3, 6, 9, 30])
    p.add_argument("--variants", type=int, default=NUM_VARIANTS)
    p.add_argument("--cases", type=int, default=10)
    p.add_argument("--out", default="benchmarks/results")
    args = p.parse_args()
    out = Path(args.out)
    planner = HeatDiffusionPlanner()
    results = Results(out / "planner_success.jsonl")
    try:
        run(planner, args.families, args.robots, range(args.variants), args.cases, results)
    except KeyboardInterrupt:
        print("\ninterrupted: results so far are kept; run the same command again to resume", file=sys.stderr)
    text = table(results, planner.name, args.families, args.robots)
    print(text)
    from lhd.io import atomic_write_text
    atomic_write_text(out / "planner_success.md", text + "\n")
    plot(results, planner.name, args.families, args.robots, out / "planner_success.png")
    print(f"wrote {out / 'planner_success.md'} and {out / 'planner_success.png'}")


if __name__ == "__main__":
    main()
