"""Cold start: wall time from the shell prompt to the written plan of the learned demo.

Each run is a fresh process (`lhd demo --out DIR`, as a user types it), timed from launch to exit
(plan.json, plan.png, plan.gif written) and to plan.json's modification time, with the CPU time
(user + system) the process used: on a machine that other jobs keep busy the wall time follows the
load, the CPU time much less. Rows: the demo with the instruction embeddings in the disk cache (the
usual case after a first call), and with an empty cache (the text encoder imported and run), and
`python -c "import torch"` for reference (the floor of a learned plan). With --baseline SRC (the
src/ directory of another checkout, e.g. a `git worktree` of an older commit) each cached run of
this tree alternates with one of SRC's, so that both see the same load. Prints a markdown table and
writes it to docs/benchmarks/cold_start.md.

    python benchmarks/cold_start.py [--runs 5] [--baseline /tmp/old/src]
"""
from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import emit_table  # noqa: E402

LHD = [sys.executable, "-m", "lhd.cli.main"]


def wall(cmd: list[str], env: dict, plan: Path | None = None) -> tuple[float, float, float]:
    """(seconds from launch to exit, seconds from launch to `plan`'s modification (nan without it),
    CPU seconds of the process and its children) of one fresh process (fails loudly on a non-zero exit)."""
    if plan is not None and plan.exists():
        plan.unlink()
    t0, start = time.perf_counter(), time.time()
    p = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    err = p.stderr.read()
    _, status, usage = os.wait4(p.pid, 0)
    dt = time.perf_counter() - t0
    p.returncode = code = os.waitstatus_to_exitcode(status)      # reaped here (wait4), for its CPU time
    if code:
        raise SystemExit(f"{' '.join(cmd)} failed ({code}): {err.strip()[-400:]}")
    return dt, (plan.stat().st_mtime - start if plan is not None else float("nan")), usage.ru_utime + usage.ru_stime


def measure(runs: int, tmp: Path, baseline: str | None) -> dict[str, list[tuple[float, float, float]]]:
    """The rows' runs: {name: [(exit s, plan.json s, CPU s), ...]}."""
    cached = {**os.environ, "LHD_CACHE_DIR": str(tmp / "cache")}
    demo, plan = LHD + ["demo", "--out", str(tmp / "demo")], tmp / "demo" / "plan.json"
    trees = {"lhd demo, embeddings cached": cached}
    if baseline:
        trees[f"baseline {baseline}: lhd demo, embeddings cached"] = {**cached, "PYTHONPATH": baseline}
    for env in trees.values():
        wall(demo, env)                                     # fills the embedding cache (and the OS file cache)
    rows: dict[str, list] = {name: [] for name in trees}
    for _ in range(runs):                                   # alternating: both trees under the same load
        for name, env in trees.items():
            rows[name].append(wall(demo, env, plan))
    rows["lhd demo, empty embedding cache"] = [
        wall(demo, {**os.environ, "LHD_CACHE_DIR": str(tmp / f"empty{k}")}, plan) for k in range(runs)]
    rows["python -c 'import torch' (floor)"] = [wall([sys.executable, "-c", "import torch"], dict(os.environ))
                                                for _ in range(runs)]
    return rows


def table(rows: dict, runs: int, loads: tuple[float, float]) -> list[str]:
    lines = [f"Cold start, {runs} fresh processes each ({os.cpu_count()} CPU cores, 1-minute load average "
             f"{loads[0]:.1f} at the start, {loads[1]:.1f} at the end; target: <= 3 s for the cached demo). "
             f"Command: `python benchmarks/cold_start.py{' --baseline SRC' if len(rows) > 3 else ''}`.", "",
             "| run | median s to exit (plan.json, .png, .gif written) | min | max | median s to plan.json | "
             "median CPU s | runs to exit (s) |", "|---|---|---|---|---|---|---|"]
    for name, rs in rows.items():
        ts, js, cs = [r[0] for r in rs], [r[1] for r in rs], [r[2] for r in rs]
        lines.append(f"| {name} | {statistics.median(ts):.2f} | {min(ts):.2f} | {max(ts):.2f} | "
                     f"{statistics.median(js):.2f} | {statistics.median(cs):.2f} | "
                     + ", ".join(f"{t:.2f}" for t in ts) + " |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--baseline", help="src/ directory of another checkout, timed alternately with this one")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "docs" / "benchmarks" / "cold_start.md"))
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="lhd-cold-"))
    start_load = os.getloadavg()[0]
    try:
        rows = measure(args.runs, tmp, args.baseline)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    emit_table(table(rows, args.runs, (start_load, os.getloadavg()[0])), Path(args.out))


if __name__ == "__main__":
    main()
