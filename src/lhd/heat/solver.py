"""Heat equation du/dt = div(K grad u), K = 0 on insulators: every level from one chained solve.

Space: 5-point finite volumes on the cell grid. A face between two free cells
conducts; faces touching an insulator or the map border carry zero flux.

Time, chained from t = 0 through the level times:

* small levels (sigma below `exact_from_cells` cells): unsplit 2-D backward
  Euler, (I + h L) u_new = u_old, with a sparse LU factorised once per step size
  and cached. I + h L is a diagonally dominant M-matrix: its inverse is positive
  and the LU sweeps only add positive terms, so the far tail keeps full relative
  accuracy (about 1e-100 at 100+ cells geodesic distance on 64x64, never a
  clamp, no checkerboard, no exact zeros) and its log-gradient follows the
  geodesic. An exact kernel would underflow to 0 there at these sigma.
* middle levels (up to sigma = `smooth_from_sigma`): exact 1-D steps exp(-tau L_1d) in Strang splitting
  a(h/2) b(h) a(h/2). Each acts on every run ("segment") of free cells of a row
  or column with a dense kernel in closed form, the lattice heat kernel
  G(d) = exp(-2 tau) I_d(2 tau) folded by the method of images (reflecting ends
  = zero flux), tau = h / dx^2. In open space the axes commute, so these steps
  have no time error at all: the field is the lattice heat kernel, Gaussian to
  lattice accuracy; splitting error appears only at obstacle corners.

* large levels: unsplit backward Euler again. There the field is smooth and the
  split steps would be long (tau of tens of cells^2), and their splitting error at
  obstacle corners grows with tau (measured against the exact matrix exponential:
  30-90% score error at the top levels with split steps, about 10% with three
  implicit steps per level; benchmarks/heat_solver.py prints the errors).

Every kernel entry is positive and column-stochastic, so heat is conserved
exactly and positivity is preserved. Kernels depend only on (segment length,
tau) and are cached globally.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy import ndimage, sparse, special
from scipy.sparse.linalg import splu


# -- exact 1-D kernels --------------------------------------------------------------------
@lru_cache(maxsize=512)
def _bessel_table(tau: float) -> np.ndarray:
    """G(d) = exp(-2 tau) I_d(2 tau) for d = 0 .. D, past D it is negligible (< 1e-300 G(0))."""
    return special.ive(np.arange(int(12.0 * np.sqrt(tau) + 40.0) + 1), 2.0 * tau)


@lru_cache(maxsize=4096)
def segment_kernel(n: int, tau: float) -> np.ndarray:
    """(n, n) kernel exp(-tau L) of a segment of n cells with zero-flux ends:
    K[i, j] = sum_k G(i - j + 2nk) + G(i + j + 1 + 2nk)  (images of the reflecting ends)."""
    table = _bessel_table(tau)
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


def _runs(free_lines: np.ndarray, flat_index: np.ndarray) -> dict[int, np.ndarray]:
    """Runs of True along each line grouped by length: {n: (count, n) flat indices}."""
    groups: dict[int, list[np.ndarray]] = {}
    for line, idx in zip(free_lines, flat_index):
        padded = np.concatenate([[False], line, [False]])
        edges = np.flatnonzero(padded[1:] != padded[:-1])
        for s, e in zip(edges[::2], edges[1::2]):
            groups.setdefault(int(e - s), []).append(idx[s:e])
    return {n: np.stack(v) for n, v in groups.items()}


def _segment_order(runs: dict[int, np.ndarray]) -> tuple[np.ndarray, list[tuple[int, int, int]]]:
    """Flat cell order of all runs, grouped by run length n and position-major within a group
    (cell p of every run of the group, then p + 1, ...), with each group's (n, start, end) rows:
    rows start..end of v[order] reshape to (n, count * S) without a copy."""
    order, groups, at = [], [], 0
    for n, idx in sorted(runs.items()):
        order.append(idx.T.ravel())
        groups.append((n, at, at + idx.size))
        at += idx.size
    return (np.concatenate(order) if order else np.zeros(0, dtype=int)), groups


def conducting_faces(insulated: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boolean faces: gx (H, W-1) between (i,j),(i,j+1); gy (H-1, W) between (i,j),(i+1,j)."""
    free = ~np.asarray(insulated, dtype=bool)
    return free[:, 1:] & free[:, :-1], free[1:, :] & free[:-1, :]


def laplacian(insulated: np.ndarray, dx: float, dy: float) -> sparse.csc_matrix:
    """(F, F) finite-volume Laplacian L (positive semi-definite, zero row sums) over the free
    cells in row-major order; -L u is the discrete div(K grad u)."""
    free = ~np.asarray(insulated, dtype=bool)
    idx = -np.ones(free.shape, dtype=int)
    idx[free] = np.arange(free.sum())
    gx, gy = conducting_faces(insulated)
    rows, cols, vals = [], [], []
    for faces, a, b, w in ((gx, idx[:, :-1], idx[:, 1:], 1 / dx ** 2), (gy, idx[:-1, :], idx[1:, :], 1 / dy ** 2)):
        i, j = a[faces], b[faces]
        rows += [i, j]
        cols += [j, i]
        vals += [np.full(len(i), -w)] * 2
    n = int(free.sum())
    off = sparse.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n))
    return (sparse.diags(-np.asarray(off.sum(axis=1)).ravel()) + off).tocsc()


@dataclass
class SplitHeatSolver:
    """Heat solver for one insulator mask (H, W) on a grid of cell size (dx, dy) units."""
    insulated: np.ndarray
    dx: float
    dy: float
    exact_from_cells: float = 1.4   # levels with sigma >= this many cells use exact split steps
    smooth_from_sigma: float = 0.33 # levels with sigma >= this (units) use unsplit implicit steps again
    _lu: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        self.insulated = np.asarray(self.insulated, dtype=bool)
        h, w = self.insulated.shape
        flat = np.arange(h * w).reshape(h, w)
        free = ~self.insulated
        self._free_index = flat[free]
        self._segments = tuple(_segment_order(r) for r in (_runs(free, flat), _runs(free.T, flat.T)))
        self._laplacian = laplacian(self.insulated, self.dx, self.dy)

    # -- steps ---------------------------------------------------------------------------
    def implicit_step(self, v: np.ndarray, h: float) -> np.ndarray:
        """Backward Euler (I + h L) v_new = v for v (H*W, S); LU cached per h."""
        key = float(h)
        if key not in self._lu:
            n = self._laplacian.shape[0]
            self._lu[key] = splu((sparse.identity(n, format="csc") + h * self._laplacian).tocsc(),
                                 permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                 options={"SymmetricMode": True})
        out = v.copy()
        out[self._free_index] = self._lu[key].solve(np.ascontiguousarray(v[self._free_index]))
        return out

    def exact_sweep(self, v: np.ndarray, axis: int, h: float) -> np.ndarray:
        """exp(-h L_axis) along axis 0 = x (rows) or 1 = y (columns) for v (H*W, S)."""
        spacing = self.dx if axis == 0 else self.dy
        tau = float(h / spacing ** 2)
        order, groups = self._segments[axis]
        g = v[order]                                   # one gather: runs of equal length, position-major
        s = v.shape[1]
        for n, a, b in groups:                         # (n, count*S) blocks, contiguous
            g[a:b] = (segment_kernel(n, tau) @ g[a:b].reshape(n, -1)).reshape(-1, s)
        out = v.copy()
        out[order] = g
        return out

    def strang_sweeps(self, dt: float, m: int, level: int) -> list[tuple[int, float]]:
        """(axis, h) sweeps for m Strang steps a(h/2) b(h) a(h/2) over dt, inner half steps
        merged; the first axis alternates per level."""
        h = dt / m
        a, b = (0, 1) if level % 2 == 0 else (1, 0)
        out = [(a, h / 2)]
        for k in range(m):
            out += [(b, h), (a, h if k < m - 1 else h / 2)]
        return out

    def switch_level(self, times: np.ndarray) -> int:
        """First level whose sigma is at least exact_from_cells cells (len(times) if none)."""
        sigma_cells = np.sqrt(2.0 * np.asarray(times)) / min(self.dx, self.dy)
        above = np.flatnonzero(sigma_cells >= self.exact_from_cells)
        return int(above[0]) if len(above) else len(times)

    # -- all levels ----------------------------------------------------------------------
    def solve_config(self, u0: np.ndarray, times: np.ndarray, heat) -> np.ndarray:
        """solve() with the step counts of a lhd.config.HeatConfig."""
        return self.solve(u0, times, heat.substeps, heat.first_substeps, heat.split_substeps)

    def solve(self, u0: np.ndarray, times: np.ndarray, substeps: int = 1, first_substeps: int = 2,
              split_substeps: int = 2) -> np.ndarray:
        """Heat at every level time.

        u0: (S, H, W) initial heat per source set (zero on insulators); times: (L,) strictly
        increasing heat times (units^2). first_substeps steps reach the first level; each later
        level takes `substeps` backward-Euler steps (small and large sigma) or `split_substeps`
        Strang steps (middle levels). Returns u: (L, S, H, W) float64, u[l, s].sum() == u0[s].sum().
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
            if level < switch or np.sqrt(2.0 * t) >= self.smooth_from_sigma:
                m = first_substeps if level == 0 else substeps
                for _ in range(m):
                    v = self.implicit_step(v, (t - t_prev) / m)
            else:
                m = first_substeps if level == 0 else split_substeps
                for axis, h in self.strang_sweeps(t - t_prev, m, level):
                    v = self.exact_sweep(v, axis, h)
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
