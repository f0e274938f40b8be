"""The `eecbs` baseline: grid MAPF on a 32 x 32 grid of the map, paths back as continuous trajectories.

Two solvers behind one planner:

* the official EECBS binary (Li, Ruml, Koenig, AAAI 2021) when the user gives one
  (`EECBSPlanner(binary=...)`, `lhd bench --eecbs PATH` or the environment variable LHD_EECBS;
  built from its public source, never shipped here: docs/bench.md has the steps). The map and
  the agents go to it as MovingAI .map and .scen files, its --outputPaths file comes back.
  EECBS treats agents as points (a vertex or a swap conflict), so its paths may pass two robots
  in neighbouring cells, which the continuous validator then reports as robot collisions;
* otherwise the stand-in, lhd.baselines.mapf.FocalCBS (ECBS: focal search at both levels, over
  disc conflicts; after 10 s prioritised planning; the plan's info names which one solved).

`eecbs-safe` is the same planner on the finest grid whose cell is at least sqrt(2) d_safe
(safe_grid_size: 14 x 14 for the default robots): there, plans made for point agents keep every
pair of robots d_safe apart, so the official binary's paths pass the continuous validator too, and
the stand-in is pymapf's own bounded-suboptimal CBS over point conflicts for a few seconds, then its
LaCAM (lhd.baselines.mapf.point_mapf; the plan's info names which one solved).

Either way the grid is lhd.baselines.grid.planning_grid (cells whose centre the inflated
obstacles cover are blocked), the starts and goals are snapped to their nearest free cells, and
the trajectory runs start -> start cell, one cell a step, goal cell -> goal point, time-stamped at
max_speed and judged by validate_plan like every plan.
"""
from __future__ import annotations

import os
import re
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from lhd.baselines.base import BaselineFailure, BaselinePlanner
from lhd.baselines.grid import Cell, PlanningGrid, paths_to_states, planning_grid
from lhd.baselines.mapf import FocalCBS, MAPFFailure, point_mapf
from lhd.planning.interface import Problem

GRID_SIZE = 32          # the paper's grid for EECBS
_CELL = re.compile(r"\((\d+),(\d+)\)")


def safe_grid_size(d_safe: float, extent: float = 2.0) -> int:
    """Cells along a side of `extent` (units) for the finest grid with cells of at least sqrt(2) d_safe.

    Moves free of vertex and swap conflicts bring two robots no closer than cell / sqrt(2): side by side
    they are a cell apart; one entering the cell another leaves at a right angle is cell / sqrt(2) from
    it halfway. So on this grid a point-agent plan keeps every pair d_safe apart."""
    return max(1, int(np.floor(extent / (np.sqrt(2.0) * d_safe) + 1e-9)))


def movingai_map(blocked: np.ndarray) -> str:
    """A MovingAI .map text of a (H, W) bool grid ('@' blocked, '.' free)."""
    h, w = blocked.shape
    rows = ["".join("@" if b else "." for b in row) for row in blocked]
    return "\n".join(["type octile", f"height {h}", f"width {w}", "map", *rows]) + "\n"


def movingai_scen(map_name: str, shape: tuple[int, int], starts: list[Cell], goals: list[Cell]) -> str:
    """A MovingAI .scen text (x = column, y = row) of one agent per (start, goal) cell pair."""
    h, w = shape
    lines = ["version 1"]
    for (sr, sc), (gr, gc) in zip(starts, goals):
        lines.append(f"0\t{map_name}\t{w}\t{h}\t{sc}\t{sr}\t{gc}\t{gr}\t{abs(sr - gr) + abs(sc - gc)}")
    return "\n".join(lines) + "\n"


def parse_paths(text: str, n: int) -> list[list[Cell]]:
    """Agents' paths from an EECBS --outputPaths file ("Agent i: (row,col)->(row,col)->...")."""
    paths: dict[int, list[Cell]] = {}
    for line in text.splitlines():
        head, _, body = line.partition(":")
        m = re.fullmatch(r"\s*Agent\s+(\d+)\s*", head)
        if m:
            paths[int(m.group(1))] = [(int(r), int(c)) for r, c in _CELL.findall(body)]
    if sorted(paths) != list(range(n)) or any(not p for p in paths.values()):
        raise BaselineFailure(f"EECBS wrote paths for agents {sorted(paths)}, expected 0..{n - 1}")
    return [paths[i] for i in range(n)]


def run_eecbs(binary: str, grid: PlanningGrid, starts: list[Cell], goals: list[Cell], seconds: float,
              suboptimality: float = 1.2) -> list[list[Cell]]:
    """Solve with the official EECBS binary within `seconds`; BaselineFailure when it does not."""
    with tempfile.TemporaryDirectory(prefix="lhd-eecbs-") as tmp:
        tmp = Path(tmp)
        (tmp / "grid.map").write_text(movingai_map(grid.blocked))
        (tmp / "agents.scen").write_text(movingai_scen("grid.map", grid.shape, starts, goals))
        cmd = [binary, "-m", str(tmp / "grid.map"), "-a", str(tmp / "agents.scen"), "-o", str(tmp / "stats.csv"),
               f"--outputPaths={tmp / 'paths.txt'}", "-k", str(len(starts)), "-t", f"{max(seconds, 0.01):.3f}",
               f"--suboptimality={suboptimality}"]
        try:
            done = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds + 5.0)
        except subprocess.TimeoutExpired:
            raise BaselineFailure(f"EECBS did not return within {seconds:.0f} s") from None
        out = tmp / "paths.txt"
        if done.returncode != 0 or not out.exists():
            tail = (done.stdout + done.stderr).strip().splitlines()[-1:] or ["no output"]
            raise BaselineFailure(f"EECBS found no solution (exit {done.returncode}: {tail[0][:120]})")
        return parse_paths(out.read_text(), len(starts))


class EECBSPlanner(BaselinePlanner):
    """Grid MAPF on a 32 x 32 grid, or with safe_grid on safe_grid_size's (module docstring); binary None:
    LHD_EECBS, else the stand-in."""
    method = "eecbs"

    def __init__(self, goal_source: str = "true", time_budget: float = 180.0, binary: str | None = None,
                 grid_size: int = GRID_SIZE, safe_grid: bool = False, **kw):
        if safe_grid:
            self.method = "eecbs-safe"
        super().__init__(goal_source, time_budget, **kw)
        self.binary = binary or os.environ.get("LHD_EECBS") or None
        if self.binary and not os.access(self.binary, os.X_OK):
            raise ValueError(f"EECBS binary {self.binary!r} is not an executable file")
        self.grid_size = safe_grid_size(self.config.robot.safe_distance) if safe_grid else grid_size
        self.safe_grid = bool(safe_grid)
        stand_in = "weighted-cbs+lacam(pymapf)" if safe_grid else FocalCBS.name
        self.solver = ("eecbs-binary" if self.binary else stand_in) + f" {self.grid_size}x{self.grid_size}"

    def solve(self, problem: Problem, goals: np.ndarray, deadline: float, rng: np.random.Generator) -> np.ndarray:
        robot = self.config.robot
        try:
            grid = planning_grid(problem.scene, robot.radius, self.grid_size)
        except ValueError as e:
            raise BaselineFailure(str(e)) from None
        try:
            starts, goal_cells = grid.distinct_cells(problem.starts), grid.distinct_cells(goals)
        except ValueError as e:
            raise BaselineFailure(str(e)) from None
        if self.binary:
            paths = run_eecbs(self.binary, grid, starts, goal_cells, deadline - time.perf_counter())
        else:
            try:
                if self.safe_grid:
                    paths, self.notes["solved_by"] = point_mapf(grid, starts, goal_cells, deadline)
                else:
                    search = FocalCBS(grid, robot.safe_distance)
                    paths = search.solve(starts, goal_cells, deadline)
                    self.notes["solved_by"] = search.solved_by
            except MAPFFailure as e:
                raise BaselineFailure(str(e)) from None
        return paths_to_states(grid, paths, problem.starts, goals)
