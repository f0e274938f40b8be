"""Path quality of the two coordinations at one team size: lengths against geodesics, smoothness, and
what a robot adds to its path after it has arrived.

On every family, variant and case (Table II's cases, oracle field) with --robots robots (default 9):
  * length / geodesic: the team's sum of path lengths over the sum of its robots' geodesic
    distances from start to goal (Dijkstra on an 8-connected 256 x 256 grid of the free space of
    the disc, clearance >= r: within 1-2% of the true geodesic, from above);
  * smoothness: lhd.evaluation.metrics.smoothness (the paper's);
  * after arrival: the path a robot walks after it first comes within eps of its goal, as a
    share of its whole path (median over robots; the issue's target is < 1%).

    python benchmarks/coordination.py [--robots 9] [--cases 2] [--variants 12] [--out DIR]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import Progress, Results, emit_table  # noqa: E402

from lhd.config import PlannerConfig  # noqa: E402
from lhd.coordination.grid import coordination_grid  # noqa: E402
from lhd.coordination.potential import move_prices, navigation_potential  # noqa: E402
from lhd.evaluation.metrics import path_lengths, smoothness  # noqa: E402
from lhd.planning.heat_planner import HeatDiffusionPlanner  # noqa: E402
from lhd.planning.problems import sample_case  # noqa: E402

FAMILIES = ("drop_region", "conveyor", "room", "shelf")
METHODS = ("langevin", "prioritised")


def after_arrival(pos: np.ndarray, goal: np.ndarray, eps: float) -> float:
    """Share of a robot's path (T, 2) walked after it first came within eps of its goal (2,)."""
    steps = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    near = np.flatnonzero(np.linalg.norm(pos - goal, axis=1) <= eps)
    if not len(near) or steps.sum() == 0:
        return float("nan")
    return float(steps[near[0]:].sum() / steps.sum())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", type=int, default=9)
    p.add_argument("--variants", type=int, default=12)
    p.add_argument("--cases", type=int, default=2)
    p.add_argument("--out", default="benchmarks/results")
    args = p.parse_args()
    res = Results(Path(args.out) / "coordination.jsonl")
    planners = {m: HeatDiffusionPlanner(config=PlannerConfig().with_coordination(m)) for m in METHODS}
    prog = Progress(len(FAMILIES) * args.variants * args.cases * len(METHODS), "coordination")
    for f in FAMILIES:
        for v in range(args.variants):
            for c in range(args.cases):
                problem = sample_case(f, v, args.robots, c)
                geo = None
                for m, planner in planners.items():
                    key = f"{m}|{f}|{v}|{c}|{args.robots}"
                    prog.step(key)
                    if res.has(key):
                        continue
                    plan = planner.plan(problem, seed=c)
                    pos = plan.positions()
                    goals = np.array([r.goal for r in plan.robots], dtype=float)
                    if geo is None:
                        geo = geodesic_of(problem, goals, planner.config.robot.radius)
                    res.add(key, {"method": m, "family": f, "success": plan.success,
                                  "length_ratio": float(path_lengths(pos, 1.0).sum() / geo.sum()),
                                  "smoothness": smoothness(plan.times(), pos),
                                  "after": float(np.nanmedian([after_arrival(pos[:, i], goals[i], 0.05)
                                                               for i in range(pos.shape[1])])),
                                  "time": plan.timings["total"]})
    rows = list(res.rows.values())
    lines = [f"{args.robots} robots, oracle field, {args.variants} variants x {args.cases} cases per family; "
             "length / geodesic: sum of path lengths over sum of geodesics (8-connected 256 x 256 grid); "
             "after arrival: median share of a robot's path walked after it first reached eps", "",
             "| family | coordination | team success | length / geodesic (mean) | smoothness (mean) | "
             "after arrival (median) | time s (median) |", "|---|---|---|---|---|---|---|"]
    for f in FAMILIES + ("all",):
        for m in METHODS:
            sel = [r for r in rows if r["method"] == m and (f == "all" or r["family"] == f)]
            if sel:
                lines.append(f"| {f} | {m} | {np.mean([r['success'] for r in sel]):.3f} | "
                             f"{np.mean([r['length_ratio'] for r in sel]):.3f} | "
                             f"{np.mean([r['smoothness'] for r in sel]):.3f} | "
                             f"{np.nanmedian([r['after'] for r in sel]) * 100:.2f}% | "
                             f"{np.median([r['time'] for r in sel]):.2f} |")
    emit_table(lines, Path(args.out) / "coordination.md")


def geodesic_of(problem, goals: np.ndarray, radius: float) -> np.ndarray:
    """(N,) geodesic distance (units) from each start to its goal (goals (N, 2)) on a fine 8-connected
    grid of the disc's free space."""
    grid = coordination_grid((256, 256), problem.scene.exact_clearance, radius)
    prices = move_prices(grid, np.zeros((len(grid.centres), 2)), 0.0)
    h = navigation_potential(prices, grid.cell_of(goals), each=True)                  # (N, n)
    return h[np.arange(len(goals)), grid.cell_of(problem.starts)]


if __name__ == "__main__":
    main()
