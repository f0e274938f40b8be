"""Annealed Langevin sampling over the score fields (the paper's Algorithm 1, inference).

    x <- x + 0.5 alpha_t^2 [s(x, t) - beta grad c_int(x)] + alpha_t eps,   alpha_t = c sigma_t    (Eq. 4)

for t = L-1 .. 0 with K steps per level, vectorised over robots; every state is
a waypoint. What this implementation adds, each for a measured failure of the
plain version (see docs in README "Planner"):

* trust region: the score displacement is capped at `max_step`, so one step
  never jumps a wall and waypoints are dense;
* barrier scaled per step: the repulsion of c_int = sum max(0, -log(d / d_margin))
  is applied as a displacement gain * (x_i - x_j) / d^2, level-independent
  (beta = gain / (0.5 alpha_t^2)); a right-hand tangential share breaks head-on
  symmetry, and the robot of lower priority (arrived robots lowest, then index)
  takes the larger share, so one of two robots in a door yields;
* safety shield: a step whose segment would bring a robot within r of an
  obstacle (or, for a robot already that close, closer than it is: a learned
  planner's estimated map may place a robot inside an obstacle, and it must be
  able to leave) is retried
  as the pure score step, then as that step slid along the obstacle (its part
  into the obstacle removed), else the robot waits; of a pair
  that would come within d_safe, the lower-priority robot waits; so every
  waypoint and segment is collision-free by construction;
* pursuit floor: a robot not yet at its goal moves at least pursuit * max_step
  along the score direction (the score's magnitude is not informative in the
  far tail at small sigma, its direction is);
* deadlock retreat: of two travelling robots that stand face to face (within d_margin)
  for stall_steps, the lower-priority one backs away along -s for retreat_steps, so
  the other can pass through the door or lane they share;
* settling: after the last level, steps at sigma_min continue while any robot is
  not yet at its field's minimum (|s| sigma^2 < arrive_tol and, where the provider
  gives goal regions, on one of them) or not yet within settle_tol of it, up to
  settle_steps. The distance estimate sigma_min^2 |s| reads low a few cells out (the
  implicit solver's tail, learned alike: 0.025 at about 0.045), so a robot that has just
  "arrived" may stand at nearly goal_eps; the tighter settle_tol lets it close in.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Callable

import numpy as np

from lhd.config import RobotConfig, SamplerConfig


def bilinear_weights(pos: np.ndarray, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Flat cell indices (N, 4) and weights (N, 4) of the bilinear read-out at positions (N, 2)
    (x, y); positions off the grid read the nearest border cells."""
    h, w = shape
    dx, dy = 2.0 / w, 2.0 / h
    c = np.minimum(np.maximum((pos[:, 0] + 1.0) / dx - 0.5, 0), w - 1)
    r = np.minimum(np.maximum((1.0 - pos[:, 1]) / dy - 0.5, 0), h - 1)
    c0 = np.minimum(c.astype(int), max(w - 2, 0))
    r0 = np.minimum(r.astype(int), max(h - 2, 0))
    fc, fr = c - c0, r - r0
    idx = (r0 * w + c0)[:, None] + _corner_offsets(w)
    gc, gr = 1 - fc, 1 - fr
    wts = np.empty((len(pos), 4))
    wts[:, 0], wts[:, 1], wts[:, 2], wts[:, 3] = gr * gc, gr * fc, fr * gc, fr * fc
    return idx, wts


@functools.lru_cache(maxsize=16)
def _corner_offsets(w: int) -> np.ndarray:
    """Flat offsets of the 4 cells of a bilinear read-out on a grid of width w (read-only)."""
    a = np.array([0, 1, w, w + 1])
    a.setflags(write=False)
    return a


def bilinear(field: np.ndarray, target: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Read-out of fields (K, H, W, C) at positions (N, 2) (x, y) for robot targets (N,) -> (N, C)."""
    k, h, w, ch = field.shape
    idx, wts = bilinear_weights(np.asarray(pos, dtype=float), (h, w))
    return read(field.reshape(k * h * w, ch), np.asarray(target) * (h * w), idx, wts)


def read(flat_field: np.ndarray, offset: np.ndarray, idx: np.ndarray, wts: np.ndarray) -> np.ndarray:
    """(N, C) values of a flattened field (K*H*W, C) at precomputed read-out weights."""
    return np.einsum("nk,nkc->nc", wts, flat_field[idx + offset[:, None]])


def norm(v: np.ndarray, keepdims: bool = False) -> np.ndarray:
    """Euclidean length over the last axis (faster than np.linalg.norm for small arrays)."""
    return np.sqrt(np.einsum("...i,...i->...", v, v))[..., None] if keepdims else np.sqrt(np.einsum("...i,...i->...", v, v))


def cap_norm(v: np.ndarray, cap: float) -> np.ndarray:
    n = norm(v, keepdims=True)
    return v * np.minimum(1.0, cap / np.maximum(n, 1e-300))


def langevin_drift(s: np.ndarray, alpha: float, max_step: float, min_step: np.ndarray) -> np.ndarray:
    """0.5 alpha^2 s, its length clipped to [min_step, max_step] (N,) units.

    The floor keeps robots that have not arrived moving along the field's direction
    where |s| underestimates the distance (the fat implicit tail at small sigma,
    where 0.5 alpha^2 |s| would be far below the Gaussian value 0.5 c^2 d).
    """
    drift = 0.5 * alpha ** 2 * s
    n = norm(drift, keepdims=True)
    length = np.clip(n, min_step[:, None], max_step)
    return drift * (length / np.maximum(n, 1e-300))


def priority_rank(arrived: np.ndarray) -> np.ndarray:
    """(N,) rank, 0 = highest priority: robots still travelling before arrived ones, then index."""
    order = np.lexsort((np.arange(len(arrived)), arrived))
    rank = np.empty(len(arrived), dtype=int)
    rank[order] = np.arange(len(arrived))
    return rank


def separations(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, N, 2) vectors from robot j to robot i and their lengths (N, N)."""
    diff = x[:, None, :] - x[None, :, :]
    return diff, norm(diff)


def barrier_displacement(x: np.ndarray, rank: np.ndarray, d_margin: float, gain: float,
                         yield_weight: float, swirl: float,
                         separation: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Displacements (N, 2) from -grad c_int, c_int = sum_{i<j} max(0, -log(|x_i - x_j| / d_margin)):
    the push along -grad c_int, and its `swirl` share turned to the right, so that two robots
    that meet head-on circle past each other instead of stopping face to face.
    `separation`: separations(x) when the caller has it already."""
    diff, d = separations(x) if separation is None else separation
    near = (d < d_margin) & _off_diagonal(len(x))
    if not near.any():
        return np.zeros_like(x), np.zeros_like(x)
    d = np.where(near, d, 1.0)
    grad = diff / (d ** 2)[..., None]                             # -grad_{x_i} of -log(d/d_margin)
    share = np.where(rank[:, None] < rank[None, :], yield_weight, 1.0 - yield_weight) * 2.0
    push = gain * ((near * share)[..., None] * grad).sum(axis=1)   # (N, 2)
    return push, swirl * np.stack([push[:, 1], -push[:, 0]], axis=-1)


def slide_along_obstacle(x: np.ndarray, step: np.ndarray, point_clearance: Callable[[np.ndarray], np.ndarray],
                         h: float) -> np.ndarray:
    """Steps (M, 2) at x (M, 2) with their component along -grad(clearance) removed where it
    points into the obstacle (central differences of half-width h units): a robot whose field
    leads into a wall (a learned field near a door, say) slides along it instead of waiting."""
    m = len(x)
    probes = np.concatenate([x + [h, 0.0], x - [h, 0.0], x + [0.0, h], x - [0.0, h]])
    c = point_clearance(probes)
    grad = np.stack([c[:m] - c[m:2 * m], c[2 * m:3 * m] - c[3 * m:]], axis=-1)
    normal = grad / np.maximum(norm(grad, keepdims=True), 1e-12)
    into = np.minimum((step * normal).sum(-1), 0.0)
    return step - into[:, None] * normal


def deadlock_retreat(x: np.ndarray, new: np.ndarray, arrived: np.ndarray, rank: np.ndarray, d: np.ndarray,
                     d_margin: float, stall: np.ndarray, retreat: np.ndarray, stall_steps: int,
                     retreat_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Updated (stall, retreat) counters (N,). Two travelling robots within d_margin (distances d
    (N, N)) that have both stood still for stall_steps face each other in a passage: the one of
    lower priority (rank) backs away along its field for retreat_steps, and the other passes."""
    moved = np.any(new != x, axis=1)
    stall = np.where(moved | arrived, 0, stall + 1)
    retreat = np.maximum(retreat - 1, 0)
    stuck = stall >= stall_steps
    if stuck.sum() >= 2:
        i, j = np.nonzero((d < d_margin) & _upper(len(x)) & stuck[:, None] & stuck[None, :])
        if len(i):
            back = np.where(rank[i] > rank[j], i, j)
            retreat[back] = retreat_steps
            stall[i] = stall[j] = 0
    return stall, retreat


def linear_min_distance(d0: np.ndarray, d1: np.ndarray) -> np.ndarray:
    """(...,) minimum of |d(tau)| over tau in [0, 1] for the separation d(tau) = d0 + tau (d1 - d0) (..., 2)."""
    dd = d1 - d0
    den = (dd ** 2).sum(-1)
    tau = np.clip(-(d0 * dd).sum(-1) / np.maximum(den, 1e-30), 0.0, 1.0)
    return norm(d0 + tau[..., None] * dd)


def segment_pair_min_distance(a0: np.ndarray, a1: np.ndarray) -> np.ndarray:
    """(..., N, N) minimum distance between robots moving linearly a0 -> a1 (..., N, 2) over one step."""
    return linear_min_distance(a0[..., :, None, :] - a0[..., None, :, :], a1[..., :, None, :] - a1[..., None, :, :])


def pair_candidates(d0: np.ndarray, a0: np.ndarray, a1: np.ndarray, radius: float):
    """Index arrays (..., i, j), i < j, of the robot pairs that may come within `radius` while
    moving a0 -> a1 (..., N, 2), given their distances d0 (..., N, N) at a0: the others cannot,
    since the distance falls by at most the sum of the two step lengths."""
    step = norm(a1 - a0)
    bound = d0 - step[..., :, None] - step[..., None, :]
    return np.nonzero((bound < radius) & _upper(a0.shape[-2]))


@functools.lru_cache(maxsize=16)
def _off_diagonal(n: int) -> np.ndarray:
    """(n, n) bool, False on the diagonal (read-only)."""
    a = ~np.eye(n, dtype=bool)
    a.setflags(write=False)
    return a


@functools.lru_cache(maxsize=16)
def _upper(n: int) -> np.ndarray:
    """(n, n) bool, True above the diagonal (the pairs i < j; read-only)."""
    a = np.triu(np.ones((n, n), dtype=bool), 1)
    a.setflags(write=False)
    return a


def pair_min_distance(a0: np.ndarray, a1: np.ndarray, idx: tuple[np.ndarray, ...]) -> np.ndarray:
    """Exact minimum distance over one linear step of the pairs idx = (..., i, j) (pair_candidates)."""
    *lead, i, j = idx
    return linear_min_distance(a0[(*lead, i)] - a0[(*lead, j)], a1[(*lead, i)] - a1[(*lead, j)])


@dataclass(frozen=True)
class SampleResult:
    states: np.ndarray           # (T, N, 2) every intermediate state, starts first
    level_of_step: np.ndarray    # (T-1,) level index of each step, -1 for settling steps
    arrived: np.ndarray          # (N,) at the field's minimum when sampling ended
    held: int                    # robot-steps the safety shield held back


def annealed_langevin(starts: np.ndarray, score: np.ndarray, sigma: np.ndarray, target: np.ndarray,
                      cfg: SamplerConfig, robot: RobotConfig,
                      point_clearance: Callable[[np.ndarray], np.ndarray],
                      segment_clearance: Callable[[np.ndarray, np.ndarray], np.ndarray],
                      rng: np.random.Generator, goal_region: np.ndarray | None = None) -> SampleResult:
    """Sample trajectories from the score fields.

    starts (N, 2); score (L, K, H, W, 2); sigma (L,) ascending; target (N,) field per robot;
    point_clearance(p) -> (N,) obstacle/border distance of points; segment_clearance(p0, p1) -> (N,)
    its minimum along each segment (exact; only called for robots near an obstacle);
    goal_region (K, H, W) bool or None: a robot of target k counts as arrived only where one of
    the 4 cells of its read-out is in region k (None: wherever its field is at a minimum).
    """
    x = np.array(starts, dtype=float)
    n = len(x)
    d_safe = robot.safe_distance
    d_margin = cfg.d_margin_factor * d_safe
    arrive_tol = cfg.goal_eps / 2 if cfg.arrive_tol is None else cfg.arrive_tol
    settle_tol = cfg.goal_eps / 5 if cfg.settle_tol is None else cfg.settle_tol
    states, levels = [x.copy()], []
    held = 0
    n_lvl, k_t, h, w, _ = score.shape
    flat = score.reshape(n_lvl, k_t * h * w, 2)
    offset = np.asarray(target) * (h * w)
    half_cell = 0.5 * min(2.0 / w, 2.0 / h)    # units: the slide's finite-difference half-width
    stall = np.zeros(n, dtype=int)             # consecutive steps a travelling robot has not moved
    retreat = np.zeros(n, dtype=int)           # steps left that a robot backs away along -s

    region = None if goal_region is None else np.asarray(goal_region, dtype=bool).reshape(-1)

    def arrived_at(idx, wts, tol=arrive_tol):
        at_minimum = norm(read(flat[0], offset, idx, wts)) * sigma[0] ** 2 < tol
        if region is None:
            return at_minimum
        return at_minimum & region[idx + offset[:, None]].any(axis=1)

    schedule = [lvl for lvl in range(len(sigma) - 1, -1, -1) for _ in range(cfg.steps_per_level)]
    schedule += [0] * cfg.settle_steps
    main_steps = len(sigma) * cfg.steps_per_level
    for k, level in enumerate(schedule):
        idx, wts = bilinear_weights(x, (h, w))
        arrived = arrived_at(idx, wts)
        if k >= main_steps and arrived.all() and (settle_tol >= arrive_tol or arrived_at(idx, wts, settle_tol).all()):
            break
        alpha = cfg.step_scale * sigma[level]
        s = read(flat[level], offset, idx, wts)
        s = np.where((retreat > 0)[:, None], -s, s)
        drift = langevin_drift(s, alpha, cfg.max_step, np.where(arrived, 0.0, cfg.pursuit * cfg.max_step))
        rank = priority_rank(arrived)
        sep = separations(x)
        push, turn = barrier_displacement(x, rank, d_margin, cfg.barrier_gain, cfg.yield_weight, cfg.swirl, sep)
        noise = min(cfg.noise_scale * alpha, cfg.noise_cap) * rng.standard_normal(x.shape)
        noise[arrived] = 0.0                      # no dithering on the goal: it only adds path length
        new = x + cap_norm(drift + push + turn + noise, 2.0 * cfg.max_step)
        # safety shield: obstacles (retry as the pure score step, else wait) ...
        r_shield = robot.radius * 1.02
        here = point_clearance(x)
        near = here < r_shield + norm(new - x)   # the others cannot touch anything
        bad = np.zeros(n, dtype=bool)

        def blocked(idx, to):        # would come within r, or closer than it is (inside an estimated obstacle)
            return segment_clearance(x[idx], to) < np.minimum(r_shield, here[idx]) - 1e-12

        if near.any():
            bad[near] = blocked(near, new[near])
        for fallback in (lambda i: drift[i],     # the pure score step, then that step slid along the obstacle
                         lambda i: slide_along_obstacle(x[i], drift[i], point_clearance, half_cell)):
            if not bad.any():
                break
            new[bad] = x[bad] + fallback(bad)
            still = np.zeros(n, dtype=bool)
            still[bad] = blocked(bad, new[bad])
            bad = still
        new[bad] = x[bad]
        held += int(bad.sum())
        # ... and robot pairs: the lower-priority robot of a violating pair waits
        d_here = sep[1]
        for _ in range(n):
            cand = pair_candidates(d_here, x, new, d_safe * 1.02)
            viol = pair_min_distance(x, new, cand) < d_safe * 1.02
            if not viol.any():
                break
            i, j = cand[0][viol], cand[1][viol]
            moving = ~np.all(new == x, axis=1)
            wait = np.where(rank[i] > rank[j], i, j)
            wait = np.where(moving[wait], wait, np.where(wait == i, j, i))
            new[wait] = x[wait]
            held += len(np.unique(wait))
        if cfg.retreat_steps:
            stall, retreat = deadlock_retreat(x, new, arrived, rank, d_here, d_margin, stall, retreat,
                                              cfg.stall_steps, cfg.retreat_steps)
        x = new
        states.append(x.copy())
        levels.append(level if k < main_steps else -1)
    return SampleResult(np.stack(states), np.array(levels, dtype=int), arrived_at(*bilinear_weights(x, (h, w))), held)
