"""Heat solver: all 20 levels for one source set, ours vs the predecessor's explicit Euler.

Side by side in one run on a 64x64 benchmark map:
  * ours: lhd.heat.solver.SplitHeatSolver (one chained solve through every level);
  * explicit: explicit Euler at its stability limit dt = dx^2/4, every level re-simulated
    from t = 0 (the predecessor's method);
  * fine reference: the exact matrix exponential of the same 5-point operator
    (scipy expm_multiply, float64), level by level.
Errors against the reference: relative L1 error of u (max over levels) and the
u-weighted relative error of the score grad log u where u > 1e-8 max u (mean over levels).

    python benchmarks/heat_solver.py [--family room --variant 3 --repeats 20]
    python benchmarks/heat_solver.py --sizes 64 128 256 512    # time and memory by grid size

--sizes: the same map rasterised at each size, each in a fresh process (so its peak resident memory
is its own): the solver's set-up (insulators, factorisations), the first solve (which binds the
per-level programs), the median of warm solves of one source set, and the process's peak memory.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from scipy.sparse.linalg import expm_multiply

from lhd.config import HeatConfig, RobotConfig
from lhd.heat.schedule import HeatSchedule
from lhd.heat.score import face_gradient_score
from lhd.heat.solver import SplitHeatSolver, explicit_euler, laplacian
from lhd.heat.oracle import splat_sources
from lhd.geometry.grid import cell_size
from lhd.scenes.geometry import inflate_mask
from lhd.scenes.scene import benchmark_scene


def reference(u0: np.ndarray, insulated: np.ndarray, dx: float, dy: float, times: np.ndarray) -> np.ndarray:
    lap = laplacian(insulated, dx, dy)
    free = ~insulated
    out = np.zeros((len(times),) + insulated.shape)
    for k, t in enumerate(times):
        out[k][free] = expm_multiply(-t * lap, u0[free])
    return out


def errors(u: np.ndarray, ref: np.ndarray, insulated, dx, dy) -> tuple[float, float]:
    l1 = max(np.abs(u[k] - ref[k]).sum() / ref[k].sum() for k in range(len(ref)))
    s_u = face_gradient_score(u, insulated, dx, dy)
    s_r = face_gradient_score(np.maximum(ref, 1e-300), insulated, dx, dy)
    errs = []
    for k in range(len(ref)):
        w = ref[k] * (ref[k] > 1e-8 * ref[k].max())
        e = np.linalg.norm(s_u[k] - s_r[k], axis=-1)
        m = np.linalg.norm(s_r[k], axis=-1)
        errs.append((w * e).sum() / max((w * m).sum(), 1e-300))
    return float(l1), float(np.mean(errs))


def timed(fn, repeats: int) -> float:
    best = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best.append(time.perf_counter() - t0)
    return float(np.median(best))


def size_row(family: str, variant: int, n: int, repeats: int) -> dict:
    """Timings (s) and peak memory (GB) of the solver on an n x n grid of the map (this process)."""
    import resource
    scene = benchmark_scene(family, variant, resolution=n)
    cfg = HeatConfig()
    times = HeatSchedule.from_config(cfg).times
    ins = inflate_mask(scene.mask, scene.bounds, RobotConfig().inflation)
    u0 = splat_sources(np.array([o.position for o in scene.instances("apple")]), ins)[None]
    t0 = time.perf_counter()
    solver = SplitHeatSolver(ins, *cell_size(scene.shape), cfg)
    t1 = time.perf_counter()
    solver.solve(u0, times)
    t2 = time.perf_counter()
    warm = timed(lambda: solver.solve(u0, times), repeats)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6          # kB -> GB (Linux)
    return {"n": n, "setup": t1 - t0, "first": t2 - t1, "warm": warm, "peak_gb": peak}


def size_table(family: str, variant: int, sizes: list[int], repeats: int) -> None:
    import json
    import subprocess
    import sys
    print(f"map {family}-{variant}, one source set ('go to the apple'), {HeatConfig().num_levels} levels; "
          f"each size in its own process")
    print("| grid | set-up s | first solve s | warm solve s (median of {0}) | peak memory GB |".format(repeats))
    print("|---|---|---|---|---|")
    for n in sizes:
        code = (f"import json, sys; sys.path.insert(0, {str(Path(__file__).resolve().parent)!r}); "
                f"from heat_solver import size_row; print(json.dumps(size_row({family!r}, {variant}, {n}, {repeats})))")
        r = json.loads(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                      check=True).stdout.splitlines()[-1])
        print(f"| {n} x {n} | {r['setup']:.3f} | {r['first']:.3f} | {r['warm']:.3f} | {r['peak_gb']:.2f} |", flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--family", default="room")
    p.add_argument("--variant", type=int, default=3)
    p.add_argument("--repeats", type=int, default=20, help="timed solves of ours per round")
    p.add_argument("--rounds", type=int, default=7, help="interleaved rounds (explicit once, ours --repeats times)")
    p.add_argument("--sizes", type=int, nargs="+", default=None, help="time and memory at these grid sizes instead")
    args = p.parse_args()
    if args.sizes:
        size_table(args.family, args.variant, args.sizes, min(args.repeats, 5))
        return
    scene = benchmark_scene(args.family, args.variant)
    cfg = HeatConfig()
    times = HeatSchedule.from_config(cfg).times
    robot = RobotConfig()
    ins = inflate_mask(scene.mask, scene.bounds, robot.inflation)
    dx, dy = cell_size(scene.shape)
    u0 = splat_sources(np.array([o.position for o in scene.instances("apple")]), ins)

    t0 = time.perf_counter()
    solver = SplitHeatSolver(ins, dx, dy, cfg)

    def solve(u):
        return solver.solve(u, times)

    ours = solve(u0[None])[:, 0]
    t_setup = time.perf_counter() - t0
    u9 = np.stack([u0] * 9)
    # interleaved rounds: this machine's speed drifts over seconds, so each round times both
    # solvers back to back and the speed-up is the median of the per-round ratios
    rounds = []
    for _ in range(args.rounds):
        t_e = timed(lambda: explicit_euler(u0, ins, dx, times), 1)
        t_o = timed(lambda: solve(u0[None]), args.repeats)
        t_o9 = timed(lambda: solve(u9), max(3, args.repeats // 4)) / 9
        rounds.append((t_e, t_o, t_o9))
    t_expl, t_ours, t_ours9 = (float(np.median(c)) for c in zip(*rounds))
    ratios = np.array([e / o for e, o, _ in rounds])
    ratios9 = np.array([e / o9 for e, _, o9 in rounds])
    expl = explicit_euler(u0, ins, dx, times)
    t0 = time.perf_counter()
    ref = reference(u0, ins, dx, dy, times)
    t_ref = time.perf_counter() - t0
    e_ours, e_expl = errors(ours, ref, ins, dx, dy), errors(expl, ref, ins, dx, dy)
    n_steps = int(sum(max(1, round(t / (dx * dx / 4))) for t in times))

    print(f"map {scene.name} 64x64, {len(times)} levels sigma {np.sqrt(2 * times[0]):.3f}..{np.sqrt(2 * times[-1]):.3f}, "
          f"one source set ('go to the apple'), fine reference: expm_multiply ({t_ref:.1f} s)")
    print("| solver | time per source set ms | speed-up | max rel. L1 error of u | mean weighted score error | min u>0 in free cells |")
    print("|---|---|---|---|---|---|")
    spread = lambda r: f"{np.median(r):.1f}x (rounds {r.min():.0f}-{r.max():.0f}x)"
    for name, t, sp, e, u in (("explicit Euler, dt = dx^2/4, from t=0 per level", t_expl, "1.0x", e_expl, expl),
                              ("lhd split solver (warm)", t_ours, spread(ratios), e_ours, ours)):
        pos = u[:, ~ins]
        print(f"| {name} | {t * 1e3:.2f} | {sp} | {e[0]:.4f} | {e[1]:.4f} | "
              f"{(pos > 0).mean() * 100:.1f}% of cells, min {pos[pos > 0].min():.1e} |")
    print(f"| lhd split solver, 9 source sets batched | {t_ours9 * 1e3:.2f} | {spread(ratios9)} | | | |")
    print(f"explicit steps: {n_steps}; lhd one-off setup per map (LU factorisations, kernels): {t_setup * 1e3:.0f} ms; "
          f"{args.rounds} interleaved rounds, times are medians")
    ratio = float(np.median(ratios))
    print(f"target >= 100x at equal or better accuracy: {ratio:.1f}x "
          f"({'met' if ratio >= 100 else 'MISSED'}), accuracy "
          f"{'better' if e_ours[0] <= e_expl[0] and e_ours[1] <= e_expl[1] else 'NOT better'}; "
          f"target <= 20 ms per source set: {t_ours * 1e3:.1f} ms ({'met' if t_ours <= 0.02 else 'MISSED'})")


if __name__ == "__main__":
    main()
