"""MovingAI maps side by side: lhd against grid MAPF solvers, every plan judged by lhd's validator.

For every .map in --maps (default ../shared/data/movingai, read in place; --only picks some) and
the first N agents (--agents, default 10,20,50,100) of its `<map>-random-S.scen` files (--scens,
default 1), robot radius 0.25 cells (d_safe = 0.5 cell), cell = 1 m:

  * lhd:prioritised - HeatDiffusionPlanner, oracle field, coordination "prioritised" on the map's
    own cells (lhd.coordination); its heat grid has --cells-per-cell grid cells per map cell
    (default 1: the field here only prices the moves, and a finer grid costs heat-solve time);
  * lhd:langevin - the paper's sampler (grid_map_config, 5 cells per map cell), up to
    --langevin-max agents (it deadlocks in crowds and takes the longest);
  * lacam - PyPI pymapf's LaCAM (Okumura, AAAI 2023), the installable grid solver: fast, complete
    in practice, 4-connected, point agents (vertex and swap conflicts);
  * eecbs - the official EECBS binary when given (--eecbs PATH or LHD_EECBS; build steps in
    docs/bench.md; never shipped here), w = 1.2, point agents.

How the grid solvers and discs were made comparable: a grid path becomes a trajectory through the
map-cell centres, one cell a step, time-stamped at the speed limit, and goes through the same
continuous validator as lhd's plans (obstacles at r, every pair at d_safe at every instant). With
r = 0.25 cell, point-agent plans are disc-safe: two robots in different cells are at least a cell
apart at the ends of a step, a following robot at least 0.71 cells mid-step, and vertex and swap
conflicts are the remaining ways to come closer than 2r = 0.5 cell; the validator confirms it per
plan. Reported: team success (validator), planning time (the solver's wall time, lhd's includes its
heat fields), and the sum of path lengths in cells (lhd's are continuous; the grid solvers' are
their cells moved, which equals their sum of costs without the waits), with the grid solvers' sum
of costs (moves and waits until each agent's last arrival) beside it.

    python benchmarks/movingai.py [--maps DIR] [--agents 10,20,50,100] [--scens 1] [--out DIR]

Resumable: rows go to OUT/movingai.jsonl as they finish; a re-run skips them.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import Progress, Results, emit_table  # noqa: E402

from lhd.baselines.eecbs import run_eecbs  # noqa: E402
from lhd.baselines.grid import PlanningGrid, paths_to_states  # noqa: E402
from lhd.baselines.mapf import MAPFFailure, lacam  # noqa: E402
from lhd.config import PlannerConfig  # noqa: E402
from lhd.evaluation.metrics import path_lengths  # noqa: E402
from lhd.planning.heat_planner import HeatDiffusionPlanner, max_speed_units  # noqa: E402
from lhd.planning.interface import Problem  # noqa: E402
from lhd.planning.trajectory import Trajectory  # noqa: E402
from lhd.planning.validation import validate_plan  # noqa: E402
from lhd.scenes.user import grid_map_config, movingai_scene, read_movingai_map, read_movingai_scen  # noqa: E402

DEFAULT_MAPS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "movingai"
RADIUS_CELLS = 0.25


def lacam_paths(blocked: np.ndarray, starts, goals, budget: float):
    """(paths as (row, col) lists or None, seconds) from pymapf's LaCAM (lhd.baselines.mapf.lacam)."""
    t0 = time.perf_counter()
    try:
        paths = lacam(blocked, starts, goals, budget)
    except MAPFFailure:                                 # no solution is a row, not a crash
        paths = None
    return paths, time.perf_counter() - t0


def sum_of_costs(paths) -> int:
    """Moves and waits of each agent until its last arrival on its goal, summed."""
    total = 0
    for p in paths:
        last = len(p) - 1
        while last > 0 and p[last - 1] == p[-1]:
            last -= 1
        total += last
    return total


def grid_row(method: str, scene, problem: Problem, blocked: np.ndarray, cfg: PlannerConfig, budget: float,
             binary: str | None) -> dict:
    """One grid solver on one problem, its paths validated as trajectories."""
    grid = PlanningGrid(blocked)
    goal_points = np.array([t.goal for t in problem.tasks])
    starts = [grid.cell_of(p) for p in problem.starts]
    goals = [grid.cell_of(g) for g in goal_points]
    if method == "lacam":
        paths, dt = lacam_paths(blocked, starts, goals, budget)
    else:
        t0 = time.perf_counter()
        try:
            paths = run_eecbs(binary, grid, starts, goals, budget)
        except Exception:                               # noqa: BLE001 - a failed or timed-out run is a row
            paths = None
        dt = time.perf_counter() - t0
    if paths is None:
        return {"success": False, "time": dt, "robots_ok": 0.0, "length_cells": None, "soc": None,
                "note": "no solution"}
    states = paths_to_states(grid, paths, problem.starts, goal_points)
    traj = Trajectory.from_states(states, max_speed_units(cfg.sampler, scene))
    v = validate_plan(problem, traj, cfg.robot, cfg.sampler.goal_eps)
    ok = [r.success for r in v.robots]
    cell = 2.0 / max(blocked.shape)
    return {"success": all(ok), "time": dt, "robots_ok": float(np.mean(ok)),
            "length_cells": float(path_lengths(traj.states, 1.0).sum() / cell), "soc": sum_of_costs(paths),
            "note": "; ".join(sorted({r.status.value for r in v.robots if not r.success}))}


def lhd_row(planner: HeatDiffusionPlanner, problem: Problem, cell: float) -> dict:
    plan = planner.plan(problem, seed=0)
    ok = [r.success for r in plan.robots]
    return {"success": plan.success, "time": plan.timings["total"], "robots_ok": float(np.mean(ok)),
            "length_cells": float(path_lengths(plan.positions(), 1.0).sum() / cell), "soc": None,
            "note": "; ".join(sorted({r.status.value for r in plan.robots if not r.success}))}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--maps", default=str(DEFAULT_MAPS), help="folder of MovingAI .map and -random-S.scen files")
    p.add_argument("--only", default=None, help="comma-separated map names (without .map) to run")
    p.add_argument("--agents", default="10,20,50,100")
    p.add_argument("--scens", default="1", help="comma-separated scenario numbers S of <map>-random-S.scen")
    p.add_argument("--methods", default="lhd:prioritised,lacam,eecbs")
    p.add_argument("--langevin-max", type=int, default=20, help="largest team lhd:langevin is run on")
    p.add_argument("--cells-per-cell", type=int, default=1, help="heat grid cells per map cell for lhd:prioritised")
    p.add_argument("--budget", type=float, default=60.0, help="seconds a grid solver may take")
    p.add_argument("--eecbs", default=os.environ.get("LHD_EECBS"), help="the official EECBS binary")
    p.add_argument("--out", default="benchmarks/results")
    args = p.parse_args()
    maps = sorted(Path(args.maps).glob("*.map"))
    if args.only:
        maps = [m for m in maps if m.stem in args.only.split(",")]
    if not maps:
        sys.exit(f"no .map files in {args.maps}")
    agents = [int(a) for a in args.agents.split(",")]
    scens = [int(s) for s in args.scens.split(",")]
    methods = [m for m in args.methods.split(",") if m != "eecbs" or args.eecbs]
    results = Results(Path(args.out) / "movingai.jsonl")
    prog = Progress(len(maps) * len(agents) * len(scens) * len(methods), "movingai")
    for map_path in maps:
        blocked = read_movingai_map(map_path)
        cell = 2.0 / max(blocked.shape)
        base = grid_map_config(PlannerConfig(), blocked.shape, RADIUS_CELLS * cell)
        planners = {}
        for method in methods:
            if method.startswith("lhd:"):
                coordination = method.partition(":")[2]
                k = args.cells_per_cell if coordination == "prioritised" else None
                scene = movingai_scene(map_path, cells_per_cell=k)
                planners[method] = (scene, HeatDiffusionPlanner(config=base.with_coordination(coordination)))
                planners[method][1].warm_up(scene)
        scene_any = movingai_scene(map_path, cells_per_cell=1)
        for s in scens:
            scen = map_path.with_name(f"{map_path.stem}-random-{s}.scen")
            for n in agents:
                starts, goals = read_movingai_scen(scen, blocked.shape, n)
                for method in methods:
                    key = f"{map_path.stem}|{s}|{n}|{method}"
                    prog.step(key)
                    if results.has(key):
                        continue
                    if method == "lhd:langevin" and n > args.langevin_max:
                        continue
                    if method.startswith("lhd:"):
                        scene, planner = planners[method]
                        row = lhd_row(planner, Problem.from_goals(scene, starts, goals), cell)
                    else:
                        problem = Problem.from_goals(scene_any, starts, goals)
                        row = grid_row(method, scene_any, problem, blocked, base, args.budget, args.eecbs)
                    results.add(key, {"map": map_path.stem, "scen": s, "agents": n, "method": method, **row})
    write_tables(list(results.rows.values()), methods, Path(args.out))


def write_tables(rows: list[dict], methods: list[str], out: Path) -> None:
    maps = sorted({r["map"] for r in rows})
    agents = sorted({r["agents"] for r in rows})
    lines = ["radius 0.25 cells (d_safe 0.5 cell), cell 1 m; success: team success by lhd's validator over the "
             "scenarios run; time: median planning s; length: sum of path lengths in cells (median), "
             "the grid solvers' sum of costs in brackets", "",
             "| map | agents | " + " | ".join(f"{m} success | {m} time s | {m} length" for m in methods) + " |",
             "|---|---|" + "---|---|---|" * len(methods)]
    for m_name in maps:
        for n in agents:
            cells = []
            for m in methods:
                sel = [r for r in rows if r["map"] == m_name and r["agents"] == n and r["method"] == m]
                if not sel:
                    cells += ["-", "-", "-"]
                    continue
                lengths = [r["length_cells"] for r in sel if r["length_cells"] is not None]
                socs = [r["soc"] for r in sel if r.get("soc") is not None]
                length = f"{np.median(lengths):.0f}" if lengths else "-"
                if socs:
                    length += f" ({np.median(socs):.0f})"
                cells += [f"{np.mean([r['success'] for r in sel]):.2f}", f"{np.median([r['time'] for r in sel]):.2f}",
                          length]
            lines.append(f"| {m_name} | {n} | " + " | ".join(cells) + " |")
    emit_table(lines, out / "movingai.md")
    plot(rows, methods, maps, agents, out / "movingai.png")


def plot(rows, methods, maps, agents, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, len(maps), figsize=(3.2 * len(maps), 6), squeeze=False)
    for j, m_name in enumerate(maps):
        for m in methods:
            xs, ok, tm = [], [], []
            for n in agents:
                sel = [r for r in rows if r["map"] == m_name and r["agents"] == n and r["method"] == m]
                if sel:
                    xs.append(n), ok.append(np.mean([r["success"] for r in sel])), tm.append(np.median([r["time"] for r in sel]))
            axes[0, j].plot(xs, ok, "o-", label=m)
            axes[1, j].plot(xs, tm, "o-", label=m)
        axes[0, j].set_title(m_name, fontsize=9)
        axes[0, j].set_ylim(-0.05, 1.05)
        axes[1, j].set_yscale("log")
        axes[1, j].set_xlabel("agents")
    axes[0, 0].set_ylabel("team success")
    axes[1, 0].set_ylabel("planning time (s)")
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110)
    os.replace(tmp, path)
    plt.close(fig)


if __name__ == "__main__":
    main()
