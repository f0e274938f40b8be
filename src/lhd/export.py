"""A plan's files: plan.json, plan.png, plan.gif and the trajectories as CSV (one function each
for the command line, the API and the app; every file written atomically)."""
from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from lhd.io import atomic_write_text
from lhd.planning.interface import Plan, Problem

CSV_HEADER = "robot,t,x,y"


def plan_csv(plan: Plan) -> str:
    """The trajectories as CSV text: one row per robot and waypoint, `robot,t,x,y` with t in seconds
    and x, y in metres (the scene's workspace: m = origin_m + metres_per_unit * units)."""
    buf = io.StringIO()
    buf.write(CSV_HEADER + "\n")
    for r in plan.robots:
        xy = plan.workspace.to_metres(r.waypoints[:, 1:])
        rows = np.column_stack([np.full(len(xy), r.robot), r.waypoints[:, 0], xy])
        np.savetxt(buf, rows, fmt=["%d", "%.6f", "%.6f", "%.6f"], delimiter=",")
    return buf.getvalue()


PLAN_FILES = ("json", "png", "gif")


def write_plan_files(problem: Problem, plan: Plan, out: str | Path, radius: float, kinds=PLAN_FILES,
                     csv: str | Path | None = None) -> dict[str, Path]:
    """Write the plan's files of `kinds` into out/: plan.json, plan.png, plan.gif; and the CSV at
    `csv` when given. `radius` in units (the robots' discs in the figures). Returns {kind: path}."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    paths = {k: out / f"plan.{k}" for k in kinds}
    if "json" in paths:
        atomic_write_text(paths["json"], json.dumps(plan.to_dict(), indent=1))
    if "gif" in paths or "png" in paths:
        from lhd.visualisation.plots import animate_plan, plot_plan     # matplotlib: after plan.json is written
    if "gif" in paths:
        animate_plan(problem.scene, plan, paths["gif"], radius)
    if "png" in paths:
        plot_plan(problem.scene, plan, paths["png"], radius)
    if csv is not None:
        paths["csv"] = Path(csv)
        atomic_write_text(paths["csv"], plan_csv(plan))
    return paths
