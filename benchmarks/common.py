"""Helpers shared by the benchmark scripts: resumable JSONL results and progress lines."""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path


class Results:
    """Append-only JSONL store keyed by a tuple; a re-run skips keys already stored, so an
    interrupted benchmark resumes where it stopped (a torn last line is ignored)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rows: dict[str, dict] = {}
        if self.path.exists():
            for line in self.path.read_text().splitlines():
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    continue
                self.rows[row["key"]] = row

    def has(self, key: str) -> bool:
        return key in self.rows

    def add(self, key: str, row: dict) -> None:
        row = {"key": key, **row}
        self.rows[key] = row
        with self.path.open("a") as f:
            f.write(json.dumps(row) + "\n")
            f.flush()


class Progress:
    def __init__(self, total: int, label: str):
        self.total, self.label, self.done, self.t0 = total, label, 0, time.perf_counter()

    def step(self, note: str = "") -> None:
        self.done += 1
        el = time.perf_counter() - self.t0
        eta = el / self.done * (self.total - self.done)
        print(f"\r[{self.label}] {self.done}/{self.total}  {el:6.0f}s elapsed, ETA {eta:5.0f}s  {note:<40}",
              end="", file=sys.stderr, flush=True)
        if self.done == self.total:
            print(file=sys.stderr)


def run_cases(planner, cases, results: Results, label: str | None = None) -> None:
    """Plan every (key, meta dict, make_problem() -> (Problem, seed)) case not yet in `results`.

    Warm: a provider's per-map set-up (warm_up) runs untimed before the map's first case.
    One case's crash is stored as a failure with its error, and the run goes on.
    """
    import traceback
    from lhd.evaluation.metrics import plan_metrics
    todo = [c for c in cases if not results.has(c[0])]
    prog = Progress(len(todo), label or planner.name)
    warmed = set()
    for key, meta, make in todo:
        try:
            problem, seed = make()
            if planner.provider.capabilities.warm_up and problem.scene.fingerprint not in warmed:
                planner.provider.warm_up(problem.scene)
                warmed.add(problem.scene.fingerprint)
            plan = planner.plan(problem, seed=seed)
            row = plan_metrics(problem.scene, plan)
            row["robot_success"] = [bool(r.success) for r in plan.robots]
            row["robot_status"] = [r.status.value for r in plan.robots]
            row["timings"] = {k: float(v) for k, v in plan.timings.items()}
            row["reasons"] = sorted({r.split(":")[0].split(" at t=")[0] for rr in plan.robots for r in rr.reasons})
        except Exception as e:
            row = {"success": 0.0, "error": f"{type(e).__name__}: {e}", "trace": traceback.format_exc(limit=3)}
        results.add(key, {"planner": planner.name, **meta, **row})
        prog.step(" ".join(f"{k}={v}" for k, v in meta.items() if k != "planner")[:40])


def failure_counts(rows: list[dict]) -> str:
    """'goal_not_reached x3; error x1': per failure status (RobotStatus values), the cases it occurs in."""
    fails: dict[str, int] = {}
    for r in rows:
        whys = {s for s in r.get("robot_status", []) if s not in ("reached", "not_validated")}
        for why in sorted(whys) + (["error"] if "error" in r else []):
            fails[why] = fails.get(why, 0) + 1
    return "; ".join(f"{k} x{v}" for k, v in sorted(fails.items()))


def emit_table(lines: list[str], path: Path) -> None:
    """Print a benchmark's table (lines of markdown) and write it atomically to path."""
    from lhd.io import atomic_write_text
    text = "\n".join(lines)
    print(text)
    atomic_write_text(Path(path), text + "\n")
