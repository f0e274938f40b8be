"""How a long command stops: a job scheduler's SIGTERM (SLURM at its time limit, `kill PID`) is made
the same as Ctrl-C, a KeyboardInterrupt, so that training checkpoints, a benchmark keeps its rows and
each says how to resume."""
from __future__ import annotations

import signal


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


def stop_on_sigterm() -> None:
    """From now on SIGTERM raises KeyboardInterrupt in this process (the main thread)."""
    signal.signal(signal.SIGTERM, _raise_interrupt)
