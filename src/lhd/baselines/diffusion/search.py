"""MMD's high level: conflict-based search over robots, each robot's path from a low-level
diffusion planner under soft constraints.

A node holds every robot's path (K, 2) and the constraints that produced them. Its first conflict
is the contact (two robots closer than d_safe on the densified paths) that starts first, taken at
its closest approach; it branches into two children, each constraining one of the two robots away
from the other's position there over +-window waypoints (costs.constraint_cost); only the
constrained robot is replanned (both children in one batch). CBS expands the node of least total
path length; ECBS expands, among the nodes within focal_weight of the least length, the one with
the fewest conflicting pairs.
"""
from __future__ import annotations

import heapq
import itertools
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch

from lhd.baselines.diffusion.costs import densify, pair_distances

DENSIFY = 4          # costs.densify's points per segment (its default)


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
    first: tuple | None                     # its earliest conflict (conflicts()), None when conflict-free


def conflicts(paths: np.ndarray, d_safe: float) -> tuple[int, tuple | None]:
    """(number of conflicting robot pairs, the earliest conflict or None) of paths (K, N, 2).

    The earliest conflict is (i, j, k, p_i, p_j): the pair whose contact (closer than d_safe on the
    densified paths) starts first, at the moment of its closest approach within that contact, as the
    nearest waypoint k and the two robots' densified positions p_i, p_j there."""
    n = paths.shape[1]
    if n < 2:
        return 0, None
    dense = densify(torch.from_numpy(paths)[None])          # (1, K', N, 2)
    d = pair_distances(dense, dense=True)[0]                # (K', P)
    dense = dense[0]
    hit = d < d_safe
    pairs = hit.any(0)
    if not bool(pairs.any()):
        return 0, None
    i, j = torch.triu_indices(n, n, 1)
    t0 = int(torch.where(hit.any(1))[0][0])
    p = int(torch.where(hit[t0])[0][0])
    t1 = t0
    while t1 + 1 < len(d) and bool(hit[t1 + 1, p]):
        t1 += 1
    t = t0 + int(torch.argmin(d[t0:t1 + 1, p]))
    a, b = int(i[p]), int(j[p])
    k = min(int(round(t / DENSIFY)), len(paths) - 1)
    return int(pairs.sum()), (a, b, k, dense[t, a].numpy().copy(), dense[t, b].numpy().copy())


def length(paths: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(paths, axis=0), axis=-1).sum())


def cbs(root_paths: np.ndarray, replan: Callable[[list, np.ndarray], list[np.ndarray]],
        d_safe: float, window: int, deadline: float, focal_weight: float | None = None) -> tuple[Node | None, int]:
    """(the first conflict-free node or None when the deadline passes, nodes expanded).

    replan([(robot, its constraints), ...], the parent's paths (K, N, 2)) -> that robot's new path
    (K, 2) for each request.
    focal_weight None: CBS; else ECBS's focal rule (module docstring)."""
    tie = itertools.count()

    def make(paths, constraints):
        return Node(paths, constraints, length(paths), *conflicts(paths, d_safe))

    root = make(root_paths, ())
    open_list = [(root.cost, root.conflicts, next(tie), root)]
    expanded = 0
    while open_list and time.perf_counter() < deadline:
        node = _pop(open_list, focal_weight)
        if node.first is None:
            return node, expanded
        expanded += 1
        i, j, k, p_i, p_j = node.first
        k0, k1 = max(k - window, 1), min(k + window, len(node.paths) - 2)
        new = [Constraint(a, (float(q[0]), float(q[1])), k0, k1) for a, q in ((i, p_j), (j, p_i))]
        requests = [(c.robot, tuple(x for x in node.constraints if x.robot == c.robot) + (c,)) for c in new]
        for c, path in zip(new, replan(requests, node.paths)):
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
