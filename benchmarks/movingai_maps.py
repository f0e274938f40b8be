"""MovingAI maps as they are: lhd's connectivity verdict against a breadth-first search, and
single-robot plans against the grid's 8-connected shortest paths.

For every .map in DIR (default ../shared/data/movingai, read in place) with its
`<map>-random-1.scen`, robot radius 0.25 cells (unless --radius-cells):
  * connectivity: for the first --agents agents (200), whether lhd's validator connects the
    start to the goal (the free space of the inflated insulators on the heat grid,
    lhd.planning.validation.connected_robots) against a 4-connected breadth-first search on
    the .map itself (a disc of radius < cell / 2 passes between two free cells that share a
    side, never through a corner);
  * planning: the first --plans agents (20), one robot each, oracle field: success (our
    validator), planning time, and the path length in metres against the 8-connected shortest
    path on the .map (diagonal steps sqrt 2 only where both side cells are free), cell = 1 m.

    python benchmarks/movingai_maps.py [--maps DIR] [--agents 200] [--plans 20] [--out DIR]
"""
from __future__ import annotations

import argparse
import heapq
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import Progress, emit_table  # noqa: E402

from lhd.config import PlannerConfig  # noqa: E402
from lhd.evaluation.metrics import path_lengths  # noqa: E402
from lhd.geometry.grid import grid_to_world  # noqa: E402
from lhd.planning.heat_planner import HeatDiffusionPlanner  # noqa: E402
from lhd.planning.interface import Problem  # noqa: E402
from lhd.planning.validation import connected_robots  # noqa: E402
from lhd.scenes.user import grid_map_config, movingai_scene, read_movingai_map, read_movingai_scen  # noqa: E402

DEFAULT_MAPS = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "movingai"


def scenario_cells(path: Path, count: int) -> np.ndarray:
    """(count, 4) start x, start y, goal x, goal y cells of a .scen file's first agents."""
    rows = [ln.split("\t") for ln in path.read_text().splitlines() if ln.strip() and not ln.startswith("version")]
    return np.array([[int(r[4]), int(r[5]), int(r[6]), int(r[7])] for r in rows[:count]])


def bfs_connected(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> bool:
    """4-connected breadth-first search on the map's free cells, (row, col) start and goal."""
    if blocked[start] or blocked[goal]:
        return False
    seen = np.zeros_like(blocked)
    seen[start] = True
    todo = deque([start])
    while todo:
        r, c = todo.popleft()
        if (r, c) == goal:
            return True
        for rr, cc in ((r + 1, c), (r - 1, c), (r, c + 1), (r, c - 1)):
            if 0 <= rr < blocked.shape[0] and 0 <= cc < blocked.shape[1] and not blocked[rr, cc] and not seen[rr, cc]:
                seen[rr, cc] = True
                todo.append((rr, cc))
    return False


def octile_shortest(blocked: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> float:
    """Length (cells) of the 8-connected shortest path, no corner cutting (Dijkstra); inf if none."""
    h, w = blocked.shape
    dist = np.full(blocked.shape, np.inf)
    dist[start] = 0.0
    heap = [(0.0, start)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) == goal:
            return d
        if d > dist[r, c]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if (dr, dc) == (0, 0) or not (0 <= rr < h and 0 <= cc < w) or blocked[rr, cc]:
                    continue
                if dr and dc and (blocked[r + dr, c] or blocked[r, c + dc]):
                    continue
                nd = d + (1.4142135623730951 if dr and dc else 1.0)
                if nd < dist[rr, cc]:
                    dist[rr, cc] = nd
                    heapq.heappush(heap, (nd, (rr, cc)))
    return float("inf")


def map_row(map_path: Path, agents: int, plans: int, radius_cells: float, prog: Progress) -> dict:
    """Connectivity agreement and single-robot planning results of one map."""
    blocked = read_movingai_map(map_path)
    scen = map_path.with_name(map_path.stem + "-random-1.scen")
    n = min(agents, len(scenario_cells(scen, agents)))
    cells = scenario_cells(scen, n)
    starts, goals = read_movingai_scen(scen, blocked.shape, n)
    scene = movingai_scene(map_path)
    cfg = grid_map_config(PlannerConfig(), blocked.shape, radius_cells * 2.0 / max(blocked.shape))
    ours = connected_robots(Problem.from_goals(scene, starts, goals), cfg.robot)
    bfs = np.array([bfs_connected(blocked, (sy, sx), (gy, gx)) for sx, sy, gx, gy in cells])
    # the scenarios connect every agent; random pairs of free cells also test cut-off ones
    free = np.argwhere(~blocked)
    rng = np.random.default_rng(0)
    pairs = free[rng.integers(0, len(free), (n, 2))]                                   # (n, 2, (row, col))
    centres = grid_to_world(pairs.astype(float), blocked.shape)
    ours_r = connected_robots(Problem.from_goals(scene, centres[:, 0], centres[:, 1]), cfg.robot)
    bfs_r = np.array([bfs_connected(blocked, tuple(a), tuple(b)) for a, b in pairs])
    planner = HeatDiffusionPlanner(config=cfg)
    planner.provider.warm_up(scene)
    ok, ratio, secs = [], [], []
    for i in range(min(plans, n)):
        t0 = time.perf_counter()
        plan = planner.plan(Problem.from_goals(scene, starts[i:i + 1], goals[i:i + 1]), seed=i)
        secs.append(time.perf_counter() - t0)
        sx, sy, gx, gy = cells[i]
        grid_m = octile_shortest(blocked, (sy, sx), (gy, gx)) * 1.0           # 1 m cells
        ours_m = path_lengths(plan.positions(), scene.metres_per_unit)[0]
        ok.append(plan.success)
        if plan.success and grid_m > 0:
            ratio.append(ours_m / grid_m)
        prog.step(f"{map_path.stem} agent {i}")
    return {"map": map_path.stem, "size": f"{blocked.shape[1]}x{blocked.shape[0]}", "grid": f"{scene.shape[1]}x{scene.shape[0]}",
            "agents": n, "agree": int((ours == bfs).sum()), "connected": int(bfs.sum()),
            "pairs_agree": int((ours_r == bfs_r).sum()), "pairs_connected": int(bfs_r.sum()),
            "plans": len(ok), "success": int(sum(ok)), "ratio_median": float(np.median(ratio)) if ratio else float("nan"),
            "ratio_max": float(np.max(ratio)) if ratio else float("nan"), "time_median": float(np.median(secs))}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--maps", default=str(DEFAULT_MAPS), help="folder of MovingAI .map and -random-1.scen files")
    p.add_argument("--agents", type=int, default=200)
    p.add_argument("--plans", type=int, default=20)
    p.add_argument("--radius-cells", type=float, default=0.25)
    p.add_argument("--out", default="benchmarks/results")
    args = p.parse_args()
    maps = sorted(Path(args.maps).glob("*.map"))
    if not maps:
        sys.exit(f"no .map files in {args.maps}")
    prog = Progress(len(maps) * args.plans, "movingai")
    rows = [map_row(m, args.agents, args.plans, args.radius_cells, prog) for m in maps]
    lines = [f"radius {args.radius_cells} cells, cell 1 m, oracle field; connectivity: first {args.agents} agents of "
             f"random-1 vs 4-connected BFS on the .map; plans: first {args.plans} agents, one robot each",
             "", "| map | cells | heat grid | agents | verdicts equal to BFS | connected (BFS) | random free-cell pairs: "
             "equal to BFS, connected | plans | success | length / 8-connected shortest (median, max) | "
             "median plan time s |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['map']} | {r['size']} | {r['grid']} | {r['agents']} | {r['agree']}/{r['agents']} | "
                     f"{r['connected']} | {r['pairs_agree']}/{r['agents']}, {r['pairs_connected']} | "
                     f"{r['plans']} | {r['success']}/{r['plans']} | {r['ratio_median']:.3f}, "
                     f"{r['ratio_max']:.4f} | {r['time_median']:.2f} |")
    emit_table(lines, Path(args.out) / "movingai_maps.md")


if __name__ == "__main__":
    main()
