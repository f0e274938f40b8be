"""MMD's high level: conflict-based search over robots, each robot's path from a low-level
diffusion planner under soft constraints.

A node holds every robot's path (K, 2) and the constraints that produced them. Its first conflict
is the earliest densified time at which two robots are closer than d_safe; it branches into two
children, each constraining one of the two robots away from the other's position at that time
over +-window waypoints (costs.constraint_cost); only the constrained robot is replanned (both
children in one batch). CBS expands the node of least total path length; ECBS expands, among the
nodes within focal_weight of the least length, the one with the fewest conflicting pairs.
"""
from __future__ import annotations

import heapq
import itertools
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch

from lhd.baselines.diffusion.costs import pair_distances

DENSIFY = 4          # costs.densify's points per segment


@dataclass(frozen=True)
class Constraint:
    robot: int
    point: tuple[float, float]     # where the robot must not be (units)
    first: int                     # waypoint window [first, last]
    last: int


@dataclass(frozen=True)
class Node:
    paths: np.ndarray                       # (K, N, 2)
    constraints: tuple[Constraint, ...]
    cost: float                             # summed path length (units)
    conflicts: int                          # robot pairs that conflict somewhere


def conflicts(paths: np.ndarray, d_safe: float) -> tuple[int, tuple | None]:
    """(number of conflicting robot pairs, the earliest conflict (i, j, k) or None) of paths (K, N, 2);
    k is the waypoint at or before the densified conflict time."""
    x = torch.from_numpy(paths)[None]
    n = paths.shape[1]
    if n < 2:
        return 0, None
    d = pair_distances(x)[0]                                # (K', P)
    hit = d < d_safe
    pairs = hit.any(0)
    if not bool(pairs.any()):
        return 0, None
    i, j = torch.triu_indices(n, n, 1)
    times = torch.where(hit.any(1))[0]
    t = int(times[0])
    p = int(torch.where(hit[t])[0][0])
    return int(pairs.sum()), (int(i[p]), int(j[p]), min(t // DENSIFY, len(paths) - 1))


def length(paths: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(paths, axis=0), axis=-1).sum())


def cbs(root_paths: np.ndarray, replan: Callable[[list[tuple[int, tuple[Constraint, ...]]]], list[np.ndarray]],
        d_safe: float, window: int, deadline: float, focal_weight: float | None = None) -> tuple[Node | None, int]:
    """(the first conflict-free node or None when the deadline passes, nodes expanded).

    replan([(robot, its constraints), ...]) -> that robot's new path (K, 2) for each request.
    focal_weight None: CBS; else ECBS's focal rule (module docstring)."""
    tie = itertools.count()

    def make(paths, constraints):
        c, _ = conflicts(paths, d_safe)
        return Node(paths, constraints, length(paths), c)

    root = make(root_paths, ())
    open_list = [(root.cost, root.conflicts, next(tie), root)]
    expanded = 0
    while open_list and time.perf_counter() < deadline:
        node = _pop(open_list, focal_weight)
        _, first = conflicts(node.paths, d_safe)
        if first is None:
            return node, expanded
        expanded += 1
        i, j, k = first
        k0, k1 = max(k - window, 1), min(k + window, len(node.paths) - 2)
        new = [Constraint(a, tuple(map(float, node.paths[k, b])), k0, k1) for a, b in ((i, j), (j, i))]
        requests = [(c.robot, tuple(x for x in node.constraints if x.robot == c.robot) + (c,)) for c in new]
        for c, path in zip(new, replan(requests)):
            paths = node.paths.copy()
            paths[:, c.robot] = path
            child = make(paths, node.constraints + (c,))
            heapq.heappush(open_list, (child.cost, child.conflicts, next(tie), child))
    return None, expanded


def _pop(open_list: list, focal_weight: float | None) -> Node:
    """The next node: least cost (CBS), or fewest conflicts among those within focal_weight (ECBS)."""
    if focal_weight is None:
        return heapq.heappop(open_list)[3]
    bound = open_list[0][0] * focal_weight
    best = min((e for e in open_list if e[0] <= bound), key=lambda e: (e[1], e[0], e[2]))
    open_list.remove(best)
    heapq.heapify(open_list)
    return best[3]
