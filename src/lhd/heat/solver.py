"""Heat equation du/dt = div(K grad u), K = 0 on insulators: every level from one chained solve.

Space: 5-point finite volumes on the cell grid. A face between two free cells
conducts; faces touching an insulator or the map border carry zero flux.

Time: dimensional splitting (Lie, alternating x-y / y-x order). Each 1-D step
acts on every run ("segment") of free cells along a row or column with a dense
positive kernel written in closed form on the infinite lattice and folded by
the method of images (reflecting ends = zero flux):

* exact step   exp(-tau L_1d):  G(d) = exp(-2 tau) I_d(2 tau)           (Bessel)
* implicit step (I + tau L_1d)^-1: G(d) = rho^|d| / sqrt(1 + 4 tau)       (backward Euler)

with tau = h / dx^2. In open space the two axes commute, so exact steps give
the lattice heat kernel with no time error at all (Gaussian to lattice
accuracy); splitting error appears only at obstacle corners. The smallest
levels use implicit steps: their kernel has a fatter (geometric) tail, so the
far tail of u stays far above float64 underflow (an exact kernel at sigma below
~1.5 cells underflows to 0 at 100+ cells geodesic distance, which would leave
cells with no field). Every kernel entry is a positive closed-form value and
each application only sums positive terms, so tiny tail values keep full
relative accuracy; kernels are column-stochastic, so heat is conserved exactly.
Kernels depend only on (kind, segment length, tau) and are cached globally.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Literal

import numpy as np
from scipy import ndimage, special

StepKind = Literal["exact", "implicit"]


# -- 1-D kernels ---------------------------------------------------------------------------
def lattice_kernel(d: np.ndarray, tau: float, kind: StepKind) -> np.ndarray:
    """Infinite-lattice kernel G(d) of one 1-D step of length tau (cells^2)."""
    d = np.abs(d)
    if kind == "exact":
        return special.ive(d, 2.0 * tau)
    rho = (1.0 + 2.0 * tau - np.sqrt(1.0 + 4.0 * tau)) / (2.0 * tau)
    with np.errstate(under="ignore"):
        return np.power(rho, d) / np.sqrt(1.0 + 4.0 * tau)


@lru_cache(maxsize=512)
def _lattice_table(tau: float, kind: StepKind) -> np.ndarray:
    """G(d) for d = 0 .. D, D where G falls below float64 range (exact) or rho^D < 1e-300."""
    if kind == "exact":
        reach = int(12.0 * np.sqrt(tau) + 40.0)                  # Gaussian-like decay past ~8 sqrt(2 tau)
    else:
        g = lattice_kernel(np.array([0, 1]), tau, kind)
        reach = int(700.0 / max(-np.log(g[1] / g[0]), 1e-3)) + 1
    return lattice_kernel(np.arange(reach + 1), tau, kind)


@lru_cache(maxsize=4096)
def segment_kernel(n: int, tau: float, kind: StepKind) -> np.ndarray:
    """(n, n) kernel K[i, j] of one 1-D step on a segment of n cells with zero-flux ends:
    K[i, j] = sum_k G(i - j + 2nk) + G(i + j + 1 + 2nk)  (images of reflecting ends)."""
    table = _lattice_table(tau, kind)
    dmax = len(table) - 1
    kmax = dmax // (2 * n) + 1
    i = np.arange(n)[:, None]
    j = np.arange(n)[None, :]
    k = np.arange(-kmax, kmax + 1)[:, None, None]
    out = np.zeros((n, n))
    for d in (i - j + 2 * n * k, i + j + 1 + 2 * n * k):
        d = np.abs(d)
        out += np.where(d <= dmax, table[np.minimum(d, dmax)], 0.0).sum(0)
    out.setflags(write=False)
    return out


# -- segments of free cells ------------------------------------------------------------
def _runs(free_lines: np.ndarray, flat_index: np.ndarray) -> dict[int, np.ndarray]:
    """Group runs of True along each line by length: {n: (count, n) flat indices}."""
    groups: dict[int, list[np.ndarray]] = {}
    for line, idx in zip(free_lines, flat_index):
        padded = np.concatenate([[False], line, [False]])
        edges = np.flatnonzero(padded[1:] != padded[:-1])
        for s, e in zip(edges[::2], edges[1::2]):
            groups.setdefault(int(e - s), []).append(idx[s:e])
    return {n: np.stack(v) for n, v in groups.items()}


def conducting_faces(insulated: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boolean faces: gx (H, W-1) between (i,j),(i,j+1); gy (H-1, W) between (i,j),(i+1,j)."""
    free = ~np.asarray(insulated, dtype=bool)
    return free[:, 1:] & free[:, :-1], free[1:, :] & free[:-1, :]


@dataclass
class SplitHeatSolver:
    """Heat solver for one insulator mask (H, W) on a grid of cell size (dx, dy) units."""
    insulated: np.ndarray
    dx: float
    dy: float
    exact_from_cells: float = 1.4   # levels with sigma >= this many cells use exact steps
    _segments: tuple = field(default=(), repr=False)

    def __post_init__(self):
        self.insulated = np.asarray(self.insulated, dtype=bool)
        h, w = self.insulated.shape
        flat = np.arange(h * w).reshape(h, w)
        free = ~self.insulated
        self._segments = (_runs(free, flat), _runs(free.T, flat.T))

    def _sweep(self, v: np.ndarray, axis: int, h: float, kind: StepKind) -> np.ndarray:
        """One 1-D step of length h (units^2) along axis 0 = x (rows), 1 = y (columns).

        v: (H*W, S); cells outside every segment (insulators) keep their value.
        """
        spacing = self.dx if axis == 0 else self.dy
        tau = float(h / spacing ** 2)
        out = v.copy()
        s = v.shape[1]
        for n, idx in self._segments[axis].items():
            kern = segment_kernel(n, tau, kind)
            g = v[idx]                                        # (count, n, S)
            g = g.transpose(1, 0, 2).reshape(n, -1)           # (n, count*S)
            out[idx] = (kern @ g).reshape(n, -1, s).transpose(1, 0, 2)
        return out

    def switch_level(self, times: np.ndarray) -> int:
        """First level whose sigma is at least exact_from_cells cells (len(times) if none)."""
        sigma_cells = np.sqrt(2.0 * np.asarray(times)) / min(self.dx, self.dy)
        above = np.flatnonzero(sigma_cells >= self.exact_from_cells)
        return int(above[0]) if len(above) else len(times)

    def level_sweeps(self, dt: float, kind: StepKind, m: int, level: int) -> list[tuple[int, float]]:
        """(axis, h) sweeps that advance one level interval dt in m split steps.

        implicit: Lie steps a(h) b(h) with alternating order; exact: Strang steps
        a(h/2) b(h) a(h/2) with the inner half steps merged, a/b alternating per level."""
        h = dt / m
        a, b = (0, 1) if level % 2 == 0 else (1, 0)
        if kind == "implicit":
            return [ax for k in range(m) for ax in (((a, h), (b, h)) if k % 2 == 0 else ((b, h), (a, h)))]
        out = [(a, h / 2)]
        for k in range(m):
            out += [(b, h), (a, h if k < m - 1 else h / 2)]
        return out

    def solve(self, u0: np.ndarray, times: np.ndarray, substeps: int = 2, first_substeps: int = 8) -> np.ndarray:
        """Heat at every level time, chained from t = 0.

        Levels below `exact_from_cells` use implicit steps (first_substeps to the first level,
        one between levels), the others exact steps (`substeps` per level interval).
        u0: (S, H, W) initial heat per source set (zero on insulators); times: (L,) increasing (units^2).
        Returns u: (L, S, H, W) float64 with u[l, s].sum() == u0[s].sum().
        """
        times = np.asarray(times, dtype=float)
        if times.ndim != 1 or times[0] <= 0 or np.any(np.diff(times) <= 0):
            raise ValueError("heat times must be positive and strictly increasing")
        u0 = np.asarray(u0, dtype=float)
        n_src, hh, ww = u0.shape
        v = np.ascontiguousarray(u0.reshape(n_src, hh * ww).T)   # (H*W, S)
        out = np.empty((len(times), n_src, hh, ww))
        switch = self.switch_level(times)
        t_prev = 0.0
        for level, t in enumerate(times):
            kind: StepKind = "exact" if level >= switch else "implicit"
            m = first_substeps if level == 0 else (substeps if kind == "exact" else 1)
            for axis, h in self.level_sweeps(t - t_prev, kind, m, level):
                v = self._sweep(v, axis, h, kind)
            out[level] = v.T.reshape(n_src, hh, ww)
            t_prev = t
        return out


def reachable_from(sources: np.ndarray, insulated: np.ndarray) -> np.ndarray:
    """(S, H, W): free cells 4-connected to a cell holding heat of source set s."""
    labels, _ = ndimage.label(~np.asarray(insulated, dtype=bool))
    out = np.zeros(np.shape(sources), dtype=bool)
    for s, src in enumerate(sources):
        ids = np.unique(labels[(src > 0) & (labels > 0)])
        out[s] = np.isin(labels, ids)
    return out


def explicit_euler(u0: np.ndarray, insulated: np.ndarray, dx: float, times: np.ndarray) -> np.ndarray:
    """The predecessor's method, for benchmarks only: explicit Euler at its stability limit
    dt = dx^2 / 4, every level re-simulated from t = 0. u0 (H, W); returns (L, H, W)."""
    gx, gy = conducting_faces(insulated)
    gx, gy = gx.astype(float), gy.astype(float)
    dt = dx * dx / 4.0
    out = []
    for t in np.asarray(times, dtype=float):
        u = np.array(u0, dtype=float)
        lap = np.empty_like(u)
        for _ in range(max(1, int(round(t / dt)))):
            fx = gx * (u[:, 1:] - u[:, :-1])
            fy = gy * (u[1:, :] - u[:-1, :])
            lap[:] = 0.0
            lap[:, :-1] += fx
            lap[:, 1:] -= fx
            lap[:-1, :] += fy
            lap[1:, :] -= fy
            u += 0.25 * lap
        out.append(u)
    return np.stack(out)
