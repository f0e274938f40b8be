"""Heat equation du/dt = div(K grad u), K = 0 on insulators: every level from one chained solve.

Space: 5-point finite volumes on the cell grid. A face between two free cells
conducts; faces touching an insulator or the map border carry zero flux.

Time, chained from t = 0 through the level times:

* the first level: unsplit 2-D backward Euler from the point sources,
  (I + h L) u_new = u_old, with a sparse LU factorised once per step size and
  cached. I + h L is a diagonally dominant M-matrix: its inverse is positive and
  the LU sweeps only add positive terms, so the far tail keeps full relative
  accuracy (about 1e-100 at 100+ cells geodesic distance on 64x64, never a
  clamp, no checkerboard, no exact zeros) and its log-gradient follows the
  geodesic. An exact kernel from a point would underflow to 0 there at this sigma;
  every later step only moves a tail that is already there.
* middle levels (up to sigma = `smooth_from_sigma`): exact 1-D steps exp(-tau L_1d)
  in Strang splitting a(h/2) b(h) a(h/2). Each acts on every run ("segment") of
  free cells of a row or column with a dense kernel in closed form, the lattice heat
  kernel G(d) = exp(-2 tau) I_d(2 tau) folded by the method of images (reflecting
  ends = zero flux), tau = h / dx^2. In open space the axes commute, so these steps
  have no time error at all: the field is the lattice heat kernel, Gaussian to
  lattice accuracy; splitting error appears only at obstacle corners. Two Strang
  steps per level for sigma in [2.5, 8) cells, one elsewhere (HeatConfig's band):
  with one at 2.7-4 cells the navigation test fails on shelf aisles, with one from
  4.5 cells on the oracle planner's 9-robot shelf success falls 0.983 -> 0.975
  (benchmarks/planner_success.py); below 2.5 cells a level's step is about a cell
  long and one suffices.
* large levels: unsplit backward Euler again. There the field is smooth and the
  split steps would be long (tau of tens of cells^2), and their splitting error at
  obstacle corners grows with tau (measured against the exact matrix exponential:
  30-90% score error at the top levels with split steps, about 10% with three
  implicit steps per level; benchmarks/heat_solver.py prints the errors).

Step counts and the thresholds between the three methods are lhd.config.HeatConfig's.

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

from lhd.config import HeatConfig


# -- exact 1-D kernels --------------------------------------------------------------------
@lru_cache(maxsize=512)
def _bessel_table(tau: float) -> np.ndarray:
    """G(d) = exp(-2 tau) I_d(2 tau) for d = 0 .. D = 53 sqrt(tau) + 200; past D,
    G(d) < 1e-300 G(0) (tested for tau from 1e-3 to 1e4), so the far tail is not cut."""
    return special.ive(np.arange(int(53.0 * np.sqrt(tau) + 200.0) + 1), 2.0 * tau)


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


def _implicit_op(lu, gather: np.ndarray | None):
    """Backward Euler (I + h L) v_new = v, v taken to the free-cell order first."""
    if gather is None:
        return lu.solve
    return lambda v: lu.solve(np.take(v, gather, axis=0, mode="clip"))   # indices valid by construction


def _sweep_op(gather: np.ndarray, buffers: tuple, blocks: list):
    """Exact 1-D kernels on every run: v gathered into buffers[0] in the axis's order, each
    (kernel, source view, target view) block multiplied into buffers[1]."""
    def sweep(v):
        np.take(v, gather, axis=0, out=buffers[0], mode="clip")   # indices valid by construction
        for kernel, src, dst in blocks:
            np.matmul(kernel, src, out=dst)
        return buffers[1]
    return sweep


@dataclass
class SplitHeatSolver:
    """Heat solver for one insulator mask (H, W) on a grid of cell size (dx, dy) units.

    The state is a (F, S) array over the F free cells, held in one of three orders: "free"
    (row-major, the LU's), "x" (runs along rows, grouped by length) or "y" (runs along columns);
    each step gathers it into the order it needs, so a sweep is one gather and a few dense
    matmuls between two reused buffers.
    A solver caches its factorisations, kernels and step programs (with their work buffers):
    use one solver per thread."""
    insulated: np.ndarray
    dx: float
    dy: float
    heat: HeatConfig = field(default_factory=HeatConfig)   # step counts and method thresholds
    _lu: dict = field(default_factory=dict, repr=False)
    _kernels: dict = field(default_factory=dict, repr=False)
    _programs: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        self.heat.validate()
        self.insulated = np.asarray(self.insulated, dtype=bool)
        h, w = self.insulated.shape
        flat = np.arange(h * w).reshape(h, w)
        free = ~self.insulated
        (x_order, x_groups), (y_order, y_groups) = (_segment_order(_runs(free, flat)),
                                                    _segment_order(_runs(free.T, flat.T)))
        self._order = {"free": flat[free], "x": x_order, "y": y_order}
        self._groups = {"x": x_groups, "y": y_groups}
        self._spacing = {"x": self.dx, "y": self.dy}
        position = {}
        for name, order in self._order.items():
            position[name] = np.empty(h * w, dtype=int)
            position[name][order] = np.arange(len(order))
        self._gather = {(a, b): position[a][self._order[b]] for a in self._order for b in self._order if a != b}
        self._laplacian = laplacian(self.insulated, self.dx, self.dy)

    # -- steps on (F, S) states ----------------------------------------------------------
    def _factor(self, h: float):
        """Sparse LU of I + h L, cached per step size h."""
        key = float(h)
        if key not in self._lu:
            n = self._laplacian.shape[0]
            self._lu[key] = splu((sparse.identity(n, format="csc") + h * self._laplacian).tocsc(),
                                 permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                 options={"SymmetricMode": True})
        return self._lu[key]

    def _segment_kernels(self, axis: str, h: float) -> tuple[np.ndarray, ...]:
        """exp(-h L_1d) of every run length along axis, in the order of its groups."""
        key = (axis, float(h))
        if key not in self._kernels:
            if len(self._kernels) >= 256:
                self._kernels.clear()
            tau = float(h / self._spacing[axis] ** 2)
            self._kernels[key] = tuple(segment_kernel(n, tau) for n, _, _ in self._groups[axis])
        return self._kernels[key]

    def _program(self, plan: list, n_sources: int) -> list[tuple[list, str]]:
        """The plan as operations bound to their factors, kernels, gathers and two (F, S)
        buffers, so that running it allocates and looks up nothing: per level, the list of
        operations (each state -> state) and the order the level's state ends in."""
        n_free = len(self._order["free"])
        buffers = (np.empty((n_free, n_sources)), np.empty((n_free, n_sources)))
        views = [{axis: [buf[a:e].reshape(n, -1) for n, a, e in g] for axis, g in self._groups.items()}
                 for buf in buffers]
        program, at = [], "free"
        for steps in plan:
            ops = []
            for op, h in steps:
                order = "free" if op == "implicit" else op
                gather = None if at == order else self._gather[at, order]
                if op == "implicit":
                    ops.append(_implicit_op(self._factor(h), gather))
                else:                                   # a sweep reads buffers[0]: gather into it
                    gather = np.arange(n_free) if gather is None else gather
                    ops.append(_sweep_op(gather, buffers, list(zip(self._segment_kernels(op, h),
                                                                   views[0][op], views[1][op]))))
                at = order
            program.append((ops, at))
        return program

    # -- the schedule of steps -----------------------------------------------------------
    def switch_level(self, times: np.ndarray) -> int:
        """First level solved with split steps: level 0 always takes implicit steps from the
        point sources (only they give the far tail), later levels from sigma >= exact_from_cells
        cells on (len(times) if none)."""
        sigma_cells = np.sqrt(2.0 * np.asarray(times)) / min(self.dx, self.dy)
        above = np.flatnonzero(sigma_cells >= self.heat.exact_from_cells)
        return max(1, int(above[0])) if len(above) else len(times)

    def level_steps(self, times: np.ndarray) -> list[list[tuple[str, float]]]:
        """Per level, the (op, h) steps from the previous level's time to its own: op "implicit"
        is backward Euler (I + h L) v_new = v, op "x" or "y" the exact 1-D kernel exp(-h L_axis)
        on every run of free cells along that axis (h in units^2). Counts and thresholds: self.heat.

        Implicit levels take first_substeps (level 0) or substeps equal steps. Split levels take
        m Strang steps a(h/2) b(h) a(h/2) with the inner half steps merged: m = split_substeps
        for sigma in [band_from_cells, band_to_cells) cells, else split_substeps_outside; the
        first axis alternates per level."""
        cfg = self.heat
        times = np.asarray(times, dtype=float)
        switch = self.switch_level(times)
        cell = min(self.dx, self.dy)
        plan, t_prev = [], 0.0
        for level, t in enumerate(times):
            sigma = np.sqrt(2.0 * t)
            dt = t - t_prev
            if level < switch or sigma >= cfg.smooth_from_sigma:
                m = cfg.first_substeps if level == 0 else cfg.substeps
                plan.append([("implicit", dt / m)] * m)
            else:
                in_band = cfg.band_from_cells * cell <= sigma < cfg.band_to_cells * cell
                m = cfg.split_substeps if in_band else cfg.split_substeps_outside
                a, b = ("x", "y") if level % 2 == 0 else ("y", "x")
                steps = [(a, dt / m / 2)]
                for k in range(m):
                    steps += [(b, dt / m), (a, dt / m if k < m - 1 else dt / m / 2)]
                plan.append(steps)
            t_prev = t
        return plan

    # -- all levels ----------------------------------------------------------------------
    def solve(self, u0: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Heat at every level time.

        u0: (S, H, W) initial heat per source set (zero on insulators); times: (L,) strictly
        increasing heat times (units^2); steps as in level_steps().
        Returns u: (L, S, H, W) float64, u[l, s].sum() == u0[s].sum()."""
        times = np.asarray(times, dtype=float)
        if times.ndim != 1 or times[0] <= 0 or np.any(np.diff(times) <= 0):
            raise ValueError("heat times must be positive and strictly increasing")
        u0 = np.asarray(u0, dtype=float)
        n_src, hh, ww = u0.shape
        out = np.zeros((len(times), n_src, hh * ww))
        key = (tuple(times.tolist()), n_src)
        if key not in self._programs:
            if len(self._programs) >= 64:
                self._programs.clear()
            self._programs[key] = self._program(self.level_steps(times), n_src)
        v = np.ascontiguousarray(u0.reshape(n_src, hh * ww)[:, self._order["free"]].T)
        for level, (ops, at) in enumerate(self._programs[key]):
            for op in ops:
                v = op(v)
            order = self._order[at]
            for s in range(n_src):
                out[level, s][order] = v[:, s]
        return out.reshape(len(times), n_src, hh, ww)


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
