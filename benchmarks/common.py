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
