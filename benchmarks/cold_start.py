"""Cold start: wall time from the shell prompt to the written plan of the learned demo.

Each run is a fresh process (`lhd demo --out DIR`, as a user types it), timed from launch to exit
(plan.json, plan.png, plan.gif written) and to plan.json's modification time. Rows: the demo with the instruction embeddings in the
disk cache (the usual case after a first call), and with an empty cache (the text encoder
imported and run), and `python -c "import torch"` for reference (the floor of a learned plan).
Prints a markdown table and writes it to docs/benchmarks/cold_start.md.

    python benchmarks/cold_start.py [--runs 5]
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


def wall(cmd: list[str], env: dict, plan: Path | None = None) -> tuple[float, float]:
    """(seconds from launch to exit, seconds from launch to `plan`'s modification, nan without it)
    of one fresh process (fails loudly on a non-zero exit)."""
    if plan is not None and plan.exists():
        plan.unlink()
    t0, start = time.perf_counter(), time.time()
    p = subprocess.run(cmd, env=env, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if p.returncode:
        raise SystemExit(f"{' '.join(cmd)} failed ({p.returncode}): {p.stderr.strip()[-400:]}")
    return dt, (plan.stat().st_mtime - start if plan is not None else float("nan"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "docs" / "benchmarks" / "cold_start.md"))
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="lhd-cold-"))
    try:
        cached = {**os.environ, "LHD_CACHE_DIR": str(tmp / "cache")}
        demo, plan = LHD + ["demo", "--out", str(tmp / "demo")], tmp / "demo" / "plan.json"
        wall(demo, cached)                                  # fills the embedding cache (and the OS file cache)
        rows = {"lhd demo, embeddings cached": [wall(demo, cached, plan) for _ in range(args.runs)]}
        rows["lhd demo, empty embedding cache"] = [
            wall(demo, {**os.environ, "LHD_CACHE_DIR": str(tmp / f"empty{k}")}, plan) for k in range(args.runs)]
        rows["python -c 'import torch' (floor)"] = [wall([sys.executable, "-c", "import torch"], dict(os.environ))
                                                    for _ in range(args.runs)]
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    load = os.getloadavg()[0]
    lines = [f"Cold start, {args.runs} fresh processes each ({os.cpu_count()} CPU cores, load average "
             f"{load:.1f} at the end; target: <= 3 s for the cached demo). "
             "Command: `python benchmarks/cold_start.py`.", "",
             "| run | median s to exit (plan.json, .png, .gif written) | min | max | median s to plan.json | "
             "runs to exit (s) |", "|---|---|---|---|---|---|"]
    for name, runs in rows.items():
        ts, js = [r[0] for r in runs], [r[1] for r in runs]
        lines.append(f"| {name} | {statistics.median(ts):.2f} | {min(ts):.2f} | {max(ts):.2f} | "
                     f"{statistics.median(js):.2f} | " + ", ".join(f"{t:.2f}" for t in ts) + " |")
    emit_table(lines, Path(args.out))


if __name__ == "__main__":
    main()
