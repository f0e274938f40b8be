"""Annealed Langevin sampling over the score fields (the paper's Algorithm 1, inference).

The paper's update (Eq. 3), for t = L-1 .. 0 with K steps per level:

    x <- x + 0.5 alpha_t^2 [s(x, t) - beta grad c_int(x)] + alpha_t eps,   alpha_t = c sigma_t

(the paper prints "+ beta grad c_int"; the guidance descends the cost c_int of Eq. 4, as its text says).

`LangevinSampler.step` runs it as named stages, each a function below with its formula:

1. `langevin_drift`          0.5 alpha_t^2 s, with a trust region (|.| <= max_step) and a pursuit
                             floor (|.| >= pursuit * max_step for robots not yet arrived);
2. `interaction_displacement` -beta grad c_int with beta = gain / (0.5 alpha_t^2), i.e. a displacement
                             gain * (x_i - x_j) / d^2 that does not depend on the level, shared by
                             priority, plus a right-hand `swirl` share (`interaction_cost` is c_int);
3. `langevin_noise`          alpha_t eps with its std min(noise_scale alpha_t, noise_cap); none for an
                             arrived robot;
4. the sum, its length capped at step_cap * max_step;
5. `obstacle_shield`         a step that would bring a robot within r of an obstacle is retried as the
                             pure drift, then that drift slid along the obstacle, else the robot waits;
6. `pair_shield`             of a pair that would come within d_safe, the lower-priority robot waits;
7. `deadlock_retreat`        two travelling robots face to face for stall_steps: the lower-priority
                             one backs away along -s for retreat_steps.

Where the code departs from Eq. 3, and why (each measured, see docs/sampler.md): the noise is
scaled down (noise_scale) and capped, since every state is a waypoint and the full alpha_t eps
only adds path length; the barrier is applied as a displacement, since beta grad c_int with a
fixed beta is negligible at small sigma and explosive at large; the trust region, pursuit floor,
shields and retreat have no counterpart in the paper. Every one of them can be switched off in
`SamplerConfig` (trust_region, pursuit=0, barrier_gain=0, swirl=0, noise_scale=0,
obstacle_shield, pair_shield, retreat_steps=0), and then the step is Eq. 3 with beta scaled
per step.

`annealed_langevin` is the driver: the schedule of levels, then settling at sigma_min until
every robot is within settle_tol of its field's minimum (up to settle_steps).

Two departures are off on the paper's maps and on for grid maps or shared goals:
`LangevinSampler.reached_field` (anneal_field=False: the drift reads, per robot, the smallest
level whose heat has reached it, the geodesic direction) and, for robots that share a goal,
`contact_arrival`, `LangevinSampler.at_sink` and `LangevinSampler.packing` (docs/sampler.md).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, replace

import numpy as np

from lhd.config import RobotConfig, SamplerConfig
from lhd.geometry.clearance import Clearance
from lhd.geometry.grid import cell_size
from lhd.geometry.distance import norm, pair_candidates, pair_min_distance, upper_pairs
from lhd.geometry.readout import bilinear_weights, read


# -- stages ------------------------------------------------------------------------------------
def cap_norm(v: np.ndarray, cap: float) -> np.ndarray:
    """Vectors (N, 2) with their lengths clipped to at most `cap`."""
    n = norm(v, keepdims=True)
    return v * np.minimum(1.0, cap / np.maximum(n, 1e-300))


def langevin_drift(s: np.ndarray, alpha: float | np.ndarray, max_step: float, min_step: np.ndarray) -> np.ndarray:
    """0.5 alpha^2 s (N, 2), its length clipped to [min_step (N,), max_step] units; alpha a number or
    one per robot (N, 1).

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


def interaction_cost(x: np.ndarray, d_margin: float) -> float:
    """c_int = sum_{i<j} max(0, -log(|x_i - x_j| / d_margin)) of positions (N, 2) (the paper's Eq. 4)."""
    _, d = separations(x)
    d = d[upper_pairs(len(x))]
    return float(np.maximum(0.0, -np.log(np.maximum(d, 1e-300) / d_margin)).sum())


def interaction_displacement(x: np.ndarray, rank: np.ndarray, d_margin: float, gain: float,
                             yield_weight: float, swirl: float,
                             separation: tuple[np.ndarray, np.ndarray] | None = None,
                             packing: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Displacements (N, 2) from -grad c_int: the push -gain grad c_int (units; each pair's part
    split by priority, the higher-priority robot taking yield_weight of it, 1/2 each at 0.5), and
    its `swirl` share turned to the right, so that two robots that meet head-on circle past each
    other instead of stopping face to face. `separation`: separations(x) when the caller has it;
    `packing` (N, N) bool: pairs left out (robots packing around their shared goal: the pair shield
    alone keeps them d_safe apart)."""
    diff, d = separations(x) if separation is None else separation
    near = (d < d_margin) & _off_diagonal(len(x))
    if packing is not None:
        near &= ~packing
    if not near.any():
        return np.zeros_like(x), np.zeros_like(x)
    d = np.where(near, d, 1.0)
    grad = diff / (d ** 2)[..., None]                             # -grad_{x_i} of -log(d/d_margin)
    share = np.where(rank[:, None] < rank[None, :], yield_weight, 1.0 - yield_weight) * 2.0
    push = gain * ((near * share)[..., None] * grad).sum(axis=1)   # (N, 2)
    return push, swirl * np.stack([push[:, 1], -push[:, 0]], axis=-1)


def langevin_noise(alpha: float, cfg: SamplerConfig, arrived: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """alpha_t eps (N, 2), its std min(noise_scale alpha_t, noise_cap) units; zero for arrived robots
    (no dithering on the goal: it only adds path length). Draws N x 2 normals every call."""
    noise = min(cfg.noise_scale * alpha, cfg.noise_cap) * rng.standard_normal((len(arrived), 2))
    noise[arrived] = 0.0
    return noise


def slide_along_obstacle(x: np.ndarray, step: np.ndarray, clearance: Clearance, h: float) -> np.ndarray:
    """Steps (M, 2) at x (M, 2) with their component along -grad(clearance) removed where it
    points into the obstacle (central differences of half-width h units): a robot whose field
    leads into a wall (a learned field near a door, say) slides along it instead of waiting."""
    m = len(x)
    probes = np.concatenate([x + [h, 0.0], x - [h, 0.0], x + [0.0, h], x - [0.0, h]])
    c = clearance.point(probes)
    grad = np.stack([c[:m] - c[m:2 * m], c[2 * m:3 * m] - c[3 * m:]], axis=-1)
    normal = grad / np.maximum(norm(grad, keepdims=True), 1e-12)
    into = np.minimum((step * normal).sum(-1), 0.0)
    return step - into[:, None] * normal


def obstacle_shield(x: np.ndarray, new: np.ndarray, drift: np.ndarray, clearance: Clearance, radius: float,
                    half_cell: float) -> tuple[np.ndarray, int]:
    """(positions (N, 2), robots held): a step x -> new whose segment comes within `radius` of an
    obstacle, or closer than the robot is already (a learned map may place it inside one, and it
    must be able to leave), is retried as the pure drift, then as the drift slid along the
    obstacle; a robot whose every try is blocked waits at x."""
    new = new.copy()
    here = clearance.point(x)
    near = here < radius + norm(new - x)          # the others cannot touch anything
    bad = np.zeros(len(x), dtype=bool)

    def blocked(idx, to):
        return clearance.segment(x[idx], to) < np.minimum(radius, here[idx]) - 1e-12

    if near.any():
        bad[near] = blocked(near, new[near])
    for fallback in (lambda i: drift[i], lambda i: slide_along_obstacle(x[i], drift[i], clearance, half_cell)):
        if not bad.any():
            break
        new[bad] = x[bad] + fallback(bad)
        still = np.zeros(len(x), dtype=bool)
        still[bad] = blocked(bad, new[bad])
        bad = still
    new[bad] = x[bad]
    return new, int(bad.sum())


def pair_shield(x: np.ndarray, new: np.ndarray, rank: np.ndarray, d_here: np.ndarray,
                d_safe: float) -> tuple[np.ndarray, int]:
    """(positions (N, 2), robot holds): of each pair whose segments x -> new come within d_safe
    (distances d_here (N, N) at x), the lower-priority robot that moves waits; repeated until no
    pair does (at most N rounds)."""
    new = new.copy()
    held = 0
    for _ in range(len(x)):
        cand = pair_candidates(d_here, x, new, d_safe)
        viol = pair_min_distance(x, new, cand) < d_safe
        if not viol.any():
            break
        i, j = cand[0][viol], cand[1][viol]
        moving = ~np.all(new == x, axis=1)
        wait = np.where(rank[i] > rank[j], i, j)
        wait = np.where(moving[wait], wait, np.where(wait == i, j, i))
        new[wait] = x[wait]
        held += len(np.unique(wait))
    return new, held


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
        i, j = np.nonzero((d < d_margin) & upper_pairs(len(x)) & stuck[:, None] & stuck[None, :])
        if len(i):
            back = np.where(rank[i] > rank[j], i, j)
            retreat[back] = retreat_steps
            stall[i] = stall[j] = 0
    return stall, retreat


def contact_arrival(x: np.ndarray, arrived: np.ndarray, d_est: np.ndarray, group: np.ndarray, reach: np.ndarray,
                    d_margin: float) -> np.ndarray:
    """(N,) arrived, extended to the robots of a shared goal (reach (N,) > 0: their packing radius, units)
    that stand within reach of their field's minimum (distance estimate d_est (N,)) and within d_margin
    of an arrived robot of their group (N,): the spot beside it is theirs (repeated along chains)."""
    cand = (reach > 0) & ~arrived & (d_est < reach)
    if not cand.any():
        return arrived
    _, d = separations(x)
    near_same = (d < d_margin) & (group[:, None] == group[None, :]) & _off_diagonal(len(x))
    arrived = arrived.copy()
    for _ in range(len(x)):
        new = cand & ~arrived & (near_same & arrived[None, :]).any(axis=1)
        if not new.any():
            break
        arrived |= new
    return arrived


@functools.lru_cache(maxsize=16)
def _off_diagonal(n: int) -> np.ndarray:
    """(n, n) bool, False on the diagonal (read-only)."""
    a = ~np.eye(n, dtype=bool)
    a.setflags(write=False)
    return a


REACHED = 1e-6       # units: below this sigma^2 |s| a level's heat has not reached a robot (reached_field)


# -- the stepper -------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SamplerState:
    """The team between two steps."""
    x: np.ndarray                # (N, 2) positions, units
    arrived: np.ndarray          # (N,) bool: at its field's minimum (and on its goal region)
    stall: np.ndarray            # (N,) consecutive steps a travelling robot has not moved
    retreat: np.ndarray          # (N,) steps left that a robot backs away along -s
    readout: tuple               # bilinear_weights(x): (idx (N, 4), wts (N, 4)), for the next step


@dataclass(frozen=True, eq=False)
class StepOutput:
    state: SamplerState
    held: int                    # robot-steps the shields held back in this step


class LangevinSampler:
    """One annealed Langevin step over fixed score fields (diffusers' scheduler.step, for a team).

    score (L, K, H, W, 2) units^-1 for K targets; sigma (L,) ascending units; target (N,) field
    of each robot; clearance: the shield's view of the obstacles; goal_region (K, H, W) bool or
    None: a robot of target k counts as arrived only where one of the 4 cells of its read-out
    is in region k (None: wherever its field is at a minimum).
    """

    def __init__(self, score: np.ndarray, sigma: np.ndarray, target: np.ndarray, cfg: SamplerConfig,
                 robot: RobotConfig, clearance: Clearance, goal_region: np.ndarray | None = None,
                 group: np.ndarray | None = None, reach: np.ndarray | None = None):
        self.cfg, self.robot, self.clearance, self.sigma = cfg, robot, clearance, sigma
        n = len(target)
        self.group = np.arange(n) if group is None else np.asarray(group)       # robots sharing a goal
        self.reach = np.zeros(n) if reach is None else np.asarray(reach, dtype=float)   # their packing radius
        n_lvl, k_t, h, w, _ = score.shape
        self.shape = (h, w)
        self.flat = score.reshape(n_lvl, k_t * h * w, 2)
        self.offset = np.asarray(target) * (h * w)
        self.region = None if goal_region is None else np.asarray(goal_region, dtype=bool).reshape(-1)
        self.d_safe = robot.safe_distance
        self.d_margin = cfg.d_margin_factor * self.d_safe
        self.arrive_tol, self.settle_tol = cfg.arrival_tolerance, cfg.settle_tolerance
        self.half_cell = 0.5 * min(cell_size((h, w)))    # units: the slide's finite-difference half-width

    def arrived_at(self, readout: tuple, tol: float | None = None) -> np.ndarray:
        """(N,) at the minimum of its field, sigma_min^2 |s| < tol (arrive_tol), and on its goal region;
        for a robot of a shared goal also at a sink, not a saddle between two instances (at_sink)."""
        idx, wts = readout
        at_minimum = norm(read(self.flat[0], self.offset, idx, wts)) * self.sigma[0] ** 2 < \
            (self.arrive_tol if tol is None else tol)
        if self.reach.any():
            at_minimum &= (self.reach == 0) | self.at_sink(idx)
        if self.region is None:
            return at_minimum
        return at_minimum & self.region[idx + self.offset[:, None]].any(axis=1)

    def at_sink(self, idx: np.ndarray) -> np.ndarray:
        """(N,) the smallest level's score on the 4 read-out cells (N, 4) points into them (a sink):
        sum_k s_k . (c - c_k) > 0 with c their centre; between two instances it points out (a saddle)."""
        s = self.flat[0][idx + self.offset[:, None]]                                  # (N, 4, 2)
        h, w = self.shape
        rc = np.stack([idx // w, idx % w], axis=-1).astype(float)                     # (N, 4, (row, col))
        toward = np.stack([rc[..., 1] - rc[..., 1].mean(1, keepdims=True),
                           rc[..., 0].mean(1, keepdims=True) - rc[..., 0]], axis=-1)  # (x, y) to the centre, reversed
        return (s * -toward).sum(axis=(1, 2)) > 0

    def packing(self, arrived: np.ndarray) -> np.ndarray | None:
        """(N, N) pairs of one shared goal of which a robot has arrived (None when no goal is shared)."""
        if not self.reach.any():
            return None
        shared = self.reach > 0
        same = (self.group[:, None] == self.group[None, :]) & shared[:, None] & shared[None, :]
        return same & (arrived[:, None] | arrived[None, :])

    def reached_field(self, readout: tuple) -> tuple[np.ndarray, np.ndarray]:
        """(level (N,), score (N, 2)): for each robot the smallest level whose heat has reached it,
        sigma_l^2 |s_l| >= REACHED (units; the solver's tail floors u far out, and s = 0 there)."""
        level = np.zeros(len(self.offset), dtype=int)
        s = read(self.flat[0], self.offset, *readout)
        for lvl in range(1, len(self.sigma)):
            low = norm(s) * self.sigma[level] ** 2 < REACHED
            if not low.any():
                break
            idx, wts = readout
            s[low] = read(self.flat[lvl], self.offset[low], idx[low], wts[low])
            level[low] = lvl
        return level, s

    def state_at(self, x: np.ndarray, stall: np.ndarray | None = None,
                 retreat: np.ndarray | None = None) -> SamplerState:
        readout = bilinear_weights(x, self.shape)
        zeros = np.zeros(len(x), dtype=int)
        arrived = self.arrived_at(readout)
        if self.reach.any():
            d_est = norm(read(self.flat[0], self.offset, *readout)) * self.sigma[0] ** 2
            arrived = contact_arrival(x, arrived, d_est, self.group, self.reach, self.d_margin)
        return SamplerState(x, arrived, zeros if stall is None else stall,
                            zeros if retreat is None else retreat, readout)

    def settled(self, state: SamplerState) -> bool:
        """Every robot arrived, and within settle_tol of its field's minimum (a robot of a shared goal:
        arrived, its spot is beside the others)."""
        return bool(state.arrived.all() and (self.settle_tol >= self.arrive_tol or (
            self.arrived_at(state.readout, self.settle_tol) | (self.reach > 0)).all()))

    def step(self, state: SamplerState, level: int, rng: np.random.Generator) -> StepOutput:
        """Eq. 3 at level `level` (index into sigma) as its stages (module docstring)."""
        cfg, x, arrived = self.cfg, state.x, state.arrived
        alpha = cfg.step_scale * self.sigma[level]                                    # alpha_t = c sigma_t
        if cfg.anneal_field:
            field_level = np.full(len(x), level)
            s = read(self.flat[level], self.offset, *state.readout)                   # s(x, t)
        else:
            field_level, s = self.reached_field(state.readout)
        sig = self.sigma[field_level][:, None]
        floor = np.where(arrived, 0.0, cfg.pursuit * cfg.max_step)
        if cfg.tail_pursuit:                     # near the level's mode the drift is Gaussian: no floor
            floor = np.where(norm(s) * sig[:, 0] ** 2 > cfg.tail_ratio * sig[:, 0], floor, 0.0)
        s = np.where((state.retreat > 0)[:, None], -s, s)
        max_step = cfg.max_step if cfg.trust_region else np.inf
        drift = langevin_drift(s, cfg.step_scale * sig, max_step, floor)
        rank = priority_rank(arrived)
        sep = separations(x)
        push, turn = interaction_displacement(x, rank, self.d_margin, cfg.barrier_gain, cfg.yield_weight,
                                              cfg.swirl, sep, self.packing(arrived))
        noise = langevin_noise(alpha, cfg, arrived, rng)
        new = x + cap_norm(drift + push + turn + noise, cfg.step_cap * max_step)
        held = 0
        if cfg.obstacle_shield:
            new, held = obstacle_shield(x, new, drift, self.clearance, self.robot.radius * cfg.shield_slack,
                                        self.half_cell)
        if cfg.pair_shield:
            new, pair_held = pair_shield(x, new, rank, sep[1], self.d_safe * cfg.shield_slack)
            held += pair_held
        stall, retreat = state.stall, state.retreat
        if cfg.retreat_steps:
            stall, retreat = deadlock_retreat(x, new, arrived, rank, sep[1], self.d_margin, stall, retreat,
                                              cfg.stall_steps, cfg.retreat_steps)
        return StepOutput(self.state_at(new, stall, retreat), held)


# -- the driver (Algorithm 1) ------------------------------------------------------------------
@dataclass(frozen=True)
class SampleResult:
    states: np.ndarray           # (T, N, 2) every intermediate state, starts first
    level_of_step: np.ndarray    # (T-1,) level index of each step, -1 for settling steps
    arrived: np.ndarray          # (N,) at the field's minimum when sampling ended
    held: int                    # robot-steps the safety shield held back


def level_schedule(num_levels: int, cfg: SamplerConfig) -> list[int]:
    """Level of every step: L-1 .. 0, steps_per_level each, then settle_steps at level 0."""
    return [lvl for lvl in range(num_levels - 1, -1, -1) for _ in range(cfg.steps_per_level)] + \
        [0] * cfg.settle_steps


def annealed_langevin(sampler: LangevinSampler, starts: np.ndarray, rng: np.random.Generator) -> SampleResult:
    """Run the annealed schedule from starts (N, 2); the settling steps stop once the team has
    settled (LangevinSampler.settled). Every state is a waypoint."""
    state = sampler.state_at(np.array(starts, dtype=float))
    states, levels, held = [state.x.copy()], [], 0
    main_steps = len(sampler.sigma) * sampler.cfg.steps_per_level
    for k, level in enumerate(level_schedule(len(sampler.sigma), sampler.cfg)):
        if k >= main_steps and sampler.settled(state):
            break
        out = sampler.step(state, level, rng)
        state, held = out.state, held + out.held
        states.append(state.x.copy())
        levels.append(level if k < main_steps else -1)
    return SampleResult(np.stack(states), np.array(levels, dtype=int), state.arrived, held)
