"""Running benchmark cases: a resumable JSONL store, a progress line, crash and timeout handling.

Every case is planned by its method and judged by validate_plan (inside every Planner's plan);
its row holds what the paper's tables need and the machine it ran on. A case that raises is
stored with outcome "crash" and its error; one that runs past the cutoff is stopped (SIGALRM)
or, if it returns late, kept as outcome "timeout"; both count as failures and the run goes on.
With --workers N the parent watches its N processes: a case still unanswered KILL_AFTER_S past the
cutoff and grace (a hang in native code that SIGALRM cannot stop) has its process killed, is kept as a
timeout and a fresh process takes the next case; a process that dies is a crash row. No case can hold
the run for ever. Rows are appended as they finish, so an interrupted run resumes where it stopped.
"""
from __future__ import annotations

import json
import multiprocessing
import multiprocessing.connection
import os
import platform
import signal
import sys
import time
import traceback
from dataclasses import replace
from pathlib import Path

from lhd.evaluation.bench.experiments import Case
from lhd.evaluation.bench.methods import MethodOptions, MethodSet, result_settings

GRACE_S = 10.0          # past the cutoff, a method still running is stopped
KILL_AFTER_S = 30.0     # past cutoff + grace, the parent kills a worker that has not answered
STARTED = "started"     # a worker's word that it has begun a case (its start-up does not count against the case)
STARTUP_S = 120.0       # a worker that has not begun the case it was sent (importing torch, ...) gets this much more


class StoreError(ValueError):
    """A rows file that is not a bench JSONL file (not text, or a line that is not a row)."""


class Store:
    """Append-only JSONL rows keyed by `key`; a torn line (a killed run) is skipped, a line that is JSON
    but no row (another program's file) raises StoreError."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.rows: dict[str, dict] = {}
        self._torn = False                  # the file ends inside a line: the next row starts a new one
        if self.path.exists():
            try:
                text = self.path.read_text()
            except UnicodeDecodeError:
                raise StoreError(f"{self.path} is not a bench rows file (not UTF-8 text)") from None
            self._torn = bool(text) and not text.endswith("\n")
            for n, line in enumerate(text.splitlines(), 1):
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if not isinstance(row, dict) or not isinstance(row.get("key"), str):
                    raise StoreError(f"{self.path} line {n} is not a bench row (a JSON object with a key)")
                self.rows.setdefault(row["key"], row)

    def add(self, row: dict) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.rows[row["key"]] = row
        with self.path.open("a") as f:
            f.write(("\n" if self._torn else "") + json.dumps(row) + "\n")
            self._torn = False
            f.flush()


class Progress:
    """'[label] done/total  elapsed, ETA' on stderr, rewritten in place."""

    def __init__(self, total: int, label: str, stream=None):
        self.total, self.label, self.done, self.t0 = total, label, 0, time.perf_counter()
        self.stream = stream or sys.stderr

    def step(self, note: str = "") -> None:
        self.done += 1
        el = time.perf_counter() - self.t0
        eta = el / self.done * (self.total - self.done)
        print(f"\r[{self.label}] {self.done}/{self.total}  {el:6.0f}s elapsed, ETA {eta:5.0f}s  {note[:48]:<48}",
              end="\n" if self.done == self.total else "", file=self.stream, flush=True)


def machine() -> dict:
    """Where a row was measured."""
    cpu = platform.processor()
    try:
        cpu = next(ln.split(":", 1)[1].strip() for ln in Path("/proc/cpuinfo").read_text().splitlines()
                   if ln.startswith("model name")) or cpu
    except (OSError, StopIteration):
        pass
    return {"host": platform.node(), "cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version()}


class CaseTimeout(Exception):
    pass


def _alarm(signum, frame):
    raise CaseTimeout()


def judge(plan, problem):
    """The statuses of a plan's trajectory as validate_plan gives them here, whatever the plan says
    of itself (no method grades itself)."""
    from lhd.planning.trajectory import Trajectory
    from lhd.planning.validation import validate_plan
    return validate_plan(problem, Trajectory(plan.times(), plan.positions())).robots


def plan_row(plan, problem, seconds: float) -> dict:
    """The measured part of a row: success from the validator's statuses, metrics, timings."""
    from lhd.evaluation.metrics import plan_metrics
    row = plan_metrics(problem.scene, plan)
    judged = judge(plan, problem)
    row["robot_status"] = [r.status.value for r in judged]
    row["success"] = float(all(r.success for r in judged))
    row["self_reported_success"] = bool(plan.success)
    row["timings"] = {k: float(v) for k, v in plan.timings.items()}
    row["goal_time_s"] = float(plan.timings.get("goal_extraction", 0.0))
    row["wall_s"] = seconds
    row["solver"] = plan.info.get("solver", plan.planner)
    if "solved_by" in plan.info:                    # a planner with several solvers: the one that planned
        row["solved_by"] = plan.info["solved_by"]
    row["failure"] = plan.info.get("failure")
    return row


def case_base(case: Case, options: MethodOptions, cutoff: float) -> dict:
    """The part of a row every outcome has: the key, what the case is, the cutoff, what else its
    result depends on (result_settings) and the machine."""
    return {"key": case.key, **case.meta(), "cutoff_s": cutoff,
            "settings": result_settings(case.method, replace(options, time_budget=cutoff)), "machine": machine()}


def check_settings(cases: list[Case], store: Store, options: MethodOptions, cutoff: float) -> None:
    """Refuse (StoreError) to resume over rows of these cases made with other settings: another
    checkpoint's weights, cutoff, EECBS binary or diffusion checkpoints. Their keys are the same, so
    the run would otherwise take them as its own. A row from before rows kept their settings is
    compared by its cutoff alone."""
    now = replace(options, time_budget=cutoff)
    wanted: dict = {}
    clash = []
    for c in cases:
        row = store.rows.get(c.key)
        if row is None:
            continue
        want = wanted.setdefault(c.method, result_settings(c.method, now))
        if "settings" in row:
            had, keys = row["settings"], sorted(set(want) | set(row["settings"]))
        else:
            had, keys = {"cutoff_s": row.get("cutoff_s")}, ["cutoff_s"]
        diff = [k for k in keys if had.get(k) != want.get(k)]
        if diff:
            clash.append((c, had, diff[0]))
    if clash:
        c, had, k = clash[0]
        raise StoreError(f"{store.path} holds {len(clash)} of these cases made with other settings (first: "
                         f"{c.method}, {k} {had.get(k)!r} there, {wanted[c.method].get(k)!r} now): give another "
                         "--out, or the settings they were made with to resume")


def run_case(case: Case, methods: MethodSet, cutoff: float) -> dict:
    """Plan one case; never raises (a crash or a timeout is a row)."""
    base = case_base(case, methods.options, cutoff)
    t0 = time.perf_counter()
    old = signal.signal(signal.SIGALRM, _alarm)
    try:
        problem = case.problem()
        base.update(case.facts(problem))
        methods.warm(case.method, problem)
        t0 = time.perf_counter()
        signal.setitimer(signal.ITIMER_REAL, cutoff + GRACE_S)
        plan = methods.get(case.method).plan(problem, seed=case.seed)
        signal.setitimer(signal.ITIMER_REAL, 0)
        row = plan_row(plan, problem, time.perf_counter() - t0)
        over = row["planning_time_s"] > cutoff or row["wall_s"] > cutoff + GRACE_S
        row.update(outcome="timeout" if over else "ok", success=0.0 if over else row["success"])
    except CaseTimeout:
        row = {"outcome": "timeout", "success": 0.0, "error": f"stopped after {cutoff + GRACE_S:.0f} s"}
    except Exception as e:             # noqa: BLE001 - any crash of a method is a result, not the end of the run
        signal.setitimer(signal.ITIMER_REAL, 0)
        row = {"outcome": "crash", "success": 0.0, "error": f"{type(e).__name__}: {e}",
               "trace": traceback.format_exc(limit=4)}
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    row.setdefault("wall_s", time.perf_counter() - t0)
    return {**base, **row}


def _worker_loop(conn, options: MethodOptions, cutoff: float, threads: int) -> None:
    """A worker process: for each case the parent sends, STARTED as it begins, then its row; None ends it.
    Ctrl-C and SIGTERM are the parent's to handle (it kills a busy worker): a worker that died of one
    would read as a crash of its case, a row that a resumed run would not plan again."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    import torch
    torch.set_num_threads(threads)
    methods = MethodSet(options)
    while (case := conn.recv()) is not None:
        conn.send(STARTED)
        conn.send(run_case(case, methods, cutoff))


class _Workers:
    """`n` forked worker processes, one case each at a time, watched by the parent (a deadline per case)."""

    def __init__(self, n: int, options: MethodOptions, cutoff: float, threads: int):
        self.ctx = multiprocessing.get_context("fork")      # the methods registered in this process go along
        self.args, self.cutoff = (options, cutoff, threads), cutoff
        self.deadline = cutoff + GRACE_S + KILL_AFTER_S
        self.free = [self._start() for _ in range(n)]
        self.busy: dict = {}                                # conn -> (process, case, time sent or begun, begun)

    def _start(self):
        conn, child = self.ctx.Pipe()
        proc = self.ctx.Process(target=_worker_loop, args=(child, *self.args), daemon=True)
        proc.start()
        child.close()
        return conn, proc

    def send(self, case: Case) -> None:
        conn, proc = self.free.pop()
        try:
            conn.send(case)
        except OSError:                                     # it died between cases: a fresh one takes it
            self._replace(conn, proc)
            conn, proc = self.free.pop()
            conn.send(case)
        self.busy[conn] = (proc, case, time.monotonic(), False)

    def _replace(self, conn, proc) -> None:
        proc.kill()
        proc.join()
        conn.close()
        self.free.append(self._start())

    def rows(self, poll_s: float = 1.0):
        """Wait up to poll_s; yield the rows that came back, and a row for each case past its deadline
        (from when it began; STARTUP_S more from when it was sent, for a worker that never began it; its
        process killed) or whose process died."""
        for conn in multiprocessing.connection.wait(list(self.busy), timeout=poll_s):
            proc, case, t0, _ = self.busy.pop(conn)
            try:
                row = conn.recv()
                if row == STARTED:                          # the clock starts now; the row comes later
                    self.busy[conn] = (proc, case, time.monotonic(), True)
                    continue
                self.free.append((conn, proc))
            except (EOFError, OSError):
                proc.join(5)
                row = {**case_base(case, self.args[0], self.cutoff), "outcome": "crash", "success": 0.0,
                       "error": f"the worker process died (exit code {proc.exitcode})",
                       "wall_s": time.monotonic() - t0}
                self._replace(conn, proc)
            yield row
        now = time.monotonic()
        for conn, (proc, case, t0, begun) in list(self.busy.items()):
            if now - t0 > self.deadline + (0.0 if begun else STARTUP_S):
                del self.busy[conn]
                self._replace(conn, proc)
                what = (f"no answer {self.deadline:.0f} s after it began" if begun
                        else f"not begun {self.deadline + STARTUP_S:.0f} s after it was sent")
                yield {**case_base(case, self.args[0], self.cutoff), "outcome": "timeout", "success": 0.0, "wall_s": now - t0,
                       "error": f"{what}: the worker process was killed"}

    def close(self) -> None:
        """Idle workers are told to end, busy ones (an interrupted run) killed; every one is joined."""
        for conn, proc in self.free:
            try:
                conn.send(None)
            except OSError:
                proc.kill()
        for proc, *_ in self.busy.values():
            proc.kill()
        for conn, proc in self.free + [(c, b[0]) for c, b in self.busy.items()]:
            proc.join(5)
            if proc.is_alive():
                proc.kill()
                proc.join()
            conn.close()


def run(cases: list[Case], store: Store, options: MethodOptions, cutoff: float = 180.0, workers: int = 1,
        label: str = "bench") -> int:
    """Plan every case not yet in the store (in `workers` processes); returns how many ran."""
    check_settings(cases, store, options, cutoff)
    todo = [c for c in cases if c.key not in store.rows]
    prog = Progress(len(todo), label)
    if not todo:
        return 0
    if workers <= 1:
        methods = MethodSet(options)
        for c in todo:
            store.add(run_case(c, methods, cutoff))
            prog.step(f"{c.method} {c.family} n={c.robots} v={c.variant} c={c.case}")
        return len(todo)
    threads = max(1, (os.cpu_count() or 1) // workers)
    pool, queue = _Workers(min(workers, len(todo)), options, cutoff, threads), list(reversed(todo))
    try:
        while queue or pool.busy:
            while queue and pool.free:
                pool.send(queue.pop())
            for row in pool.rows():
                store.add(row)
                prog.step(f"{row['method']} {row['family']} n={row['robots']} v={row['variant']} c={row['case']}")
    finally:
        pool.close()
    return len(todo)
