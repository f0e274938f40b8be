"""Shared check: is a score field a navigation function on its grid?"""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from lhd.geometry.readout import bilinear
from lhd.geometry.grid import cell_centres, cell_size, world_to_grid


def geodesic_distance(free: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """(H, W) 8-connected Dijkstra distance (units) through free cells from the sources' cells
    (diagonal moves only where both side cells are free)."""
    h, w = free.shape
    dx, dy = cell_size(free.shape)
    idx = np.arange(h * w).reshape(h, w)
    ii, jj = np.nonzero(free)
    rows, cols, vals = [], [], []
    for di, dj in ((0, 1), (1, 0), (1, 1), (1, -1)):
        ni, nj = ii + di, jj + dj
        ok = (ni < h) & (nj >= 0) & (nj < w)
        ok[ok] &= free[ni[ok], nj[ok]]
        if di and dj:
            ok[ok] &= free[ni[ok], jj[ok]] & free[ii[ok], nj[ok]]
        rows.append(idx[ii[ok], jj[ok]])
        cols.append(idx[ni[ok], nj[ok]])
        vals.append(np.full(ok.sum(), np.hypot(di * dy, dj * dx)))
    r, c, v = (np.concatenate(x) for x in (rows, cols, vals))
    g = coo_matrix((np.r_[v, v], (np.r_[r, c], np.r_[c, r])), shape=(h * w, h * w)).tocsr()
    centres = cell_centres(free.shape)[free]
    src = [idx[ii[k], jj[k]] for k in (np.argmin(np.linalg.norm(centres - p, axis=1)) for p in sources)]
    return dijkstra(g, indices=src, min_only=True).reshape(h, w)


def follow(score: np.ndarray, clearance, radius: float, starts: np.ndarray, sources: np.ndarray,
           max_steps: int, tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Follow the normalised score (H, W, 2) with half-cell steps from starts (n, 2).

    A path reaches a source when it comes within `tol` of one; it enters the inflated
    obstacles when clearance(p) < radius at a visited point.
    Returns (reached (n,), entered (n,), path_length (n,) units)."""
    shape = score.shape[:2]
    half = 0.5 * min(cell_size(shape))
    x = np.array(starts, dtype=float)
    n = len(x)
    reached = np.zeros(n, bool)
    entered = np.zeros(n, bool)
    length = np.zeros(n)
    field = score[None]
    target = np.zeros(n, int)
    for _ in range(max_steps):
        d = np.min(np.linalg.norm(x[:, None] - sources[None], axis=-1), axis=1)
        reached |= d <= tol
        active = ~reached & ~entered
        if not active.any():
            break
        s = bilinear(field, target[active], x[active])
        norm = np.linalg.norm(s, axis=-1, keepdims=True)
        step = half * s / np.maximum(norm, 1e-300)
        step[norm[:, 0] == 0] = 0.0
        x[active] += step
        length[active] += np.linalg.norm(step, axis=-1)
        hit = clearance(x[active]) < radius
        ent = entered[active]
        ent |= hit
        entered[active] = ent
    return reached, entered, length


def navigation_fraction(score: np.ndarray, insulated: np.ndarray, reachable: np.ndarray,
                        sources: np.ndarray, clearance, radius: float, sigma: float,
                        ratio: float = 1.5) -> tuple[float, dict]:
    """Fraction of reachable free cells whose score-following path reaches a source, never enters
    the obstacles inflated by `radius` (configuration space) and is at most `ratio` x the
    geodesic distance through the heat domain (Dijkstra on the same mask).

    "Reaches" means within max(1 cell, sigma): at level sigma the heat of a source that lies
    closer than sigma to an insulator peaks at the insulator (u'' < 0 there for the reflected
    kernel G(x - x0) + G(x + x0) when x0 < sigma), so sigma is the resolution of the field."""
    geo = geodesic_distance(~insulated, sources)
    cells = np.argwhere(reachable & np.isfinite(geo))
    starts = cell_centres(insulated.shape)[cells[:, 0], cells[:, 1]]
    g = geo[cells[:, 0], cells[:, 1]]
    half = 0.5 * min(cell_size(insulated.shape))
    max_steps = int(ratio * g.max() / half) + 8
    tol = max(2 * half, sigma)
    reached, entered, length = follow(score, clearance, radius, starts, sources, max_steps, tol)
    slack = 2 * half                      # half-cell step quantisation and the reach radius
    ok = reached & ~entered & (length <= ratio * g + slack)
    return float(ok.mean()), {"reached": float(reached.mean()), "entered": float(entered.mean()),
                              "too_long": float((reached & (length > ratio * g + slack)).mean()), "cells": len(ok)}
