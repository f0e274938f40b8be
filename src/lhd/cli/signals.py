"""How a long command stops: a job scheduler's SIGTERM (SLURM at its time limit, `kill PID`) is made
the same as Ctrl-C, a KeyboardInterrupt, so that training checkpoints, a benchmark keeps its rows and
each says how to resume."""
from __future__ import annotations

import signal
from contextlib import contextmanager


def _raise_interrupt(signum, frame):
    raise KeyboardInterrupt


@contextmanager
def stop_on_sigterm():
    """Inside the block SIGTERM raises KeyboardInterrupt in this process (the main thread); the handler
    before it is put back on the way out, so a caller of `lhd.cli.main.main` keeps its own."""
    old = signal.signal(signal.SIGTERM, _raise_interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)
