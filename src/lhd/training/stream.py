"""The training loop's batches, step by step, made ahead in a second process.

A batch is a function of (seed, rank, step) alone (`batch_of_step`), so it may be made anywhere:
with `TrainConfig.prefetch` > 0 a forked process makes the next ones while the model trains on this
one, and on a CPU the augmentation's numpy and the network's step then run on two cores instead of
one after the other. The run is the same with or without it (a test compares the weights).
"""
from __future__ import annotations

import multiprocessing as mp
import queue as queue_
import signal
import traceback

import numpy as np
import torch

from lhd.config import TrainConfig

POLL_S = 5.0          # how often a wait for the next batch looks whether its process is still alive


def batch_of_step(cfg: TrainConfig, batcher, rank: int, step: int) -> dict[str, torch.Tensor]:
    """The batch of (cfg.seed, rank, step): cfg.batch_size examples drawn from the batcher's data."""
    rng = np.random.default_rng([cfg.seed, rank, step])
    return batcher(rng, rng.integers(0, len(batcher.data["kind"]), cfg.batch_size))


def _make_batches(cfg: TrainConfig, batcher, rank: int, start: int, out) -> None:
    """The second process: (step, batch) for every step from `start`, or ("error", trace) once. The
    arrays go through the queue's pipe as numpy (a copy of a few MB a step): torch's shared-memory
    tensors would need this process alive until the last one is read."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)            # Ctrl-C is the training process's to handle,
    signal.signal(signal.SIGTERM, signal.SIG_DFL)           # and its close() ends this one quietly
    torch.set_num_threads(1)
    try:
        for step in range(start, cfg.steps):
            out.put((step, {k: v.numpy() for k, v in batch_of_step(cfg, batcher, rank, step).items()}))
    except Exception:                                        # noqa: BLE001 - reported by the training process
        out.put(("error", traceback.format_exc(limit=6)))


class BatchStream:
    """The batches of steps start, start + 1, ... in order; `ahead` of them made in a forked process
    (0: each made when asked, in this process)."""

    def __init__(self, cfg: TrainConfig, batcher, rank: int, start: int, ahead: int):
        self.cfg, self.batcher, self.rank = cfg, batcher, rank
        self.proc = None
        if ahead > 0 and start < cfg.steps:
            ctx = mp.get_context("fork")                     # the data in memory goes along, not copied
            self.queue = ctx.Queue(maxsize=ahead)
            self.proc = ctx.Process(target=_make_batches, args=(cfg, batcher, rank, start, self.queue), daemon=True)
            self.proc.start()

    def batch(self, step: int) -> dict[str, torch.Tensor]:
        if self.proc is None:
            return batch_of_step(self.cfg, self.batcher, self.rank, step)
        while True:
            try:
                got, batch = self.queue.get(timeout=POLL_S)
                break
            except queue_.Empty:
                if not self.proc.is_alive():
                    raise RuntimeError(f"the batch process died (exit code {self.proc.exitcode})") from None
        if got == "error":
            raise RuntimeError(f"the batch process failed:\n{batch}")
        if got != step:
            raise RuntimeError(f"the batch process sent step {got}, the training is at {step}")
        return {k: torch.from_numpy(v) for k, v in batch.items()}

    def close(self) -> None:
        if self.proc is not None:
            self.proc.terminate()
            self.proc.join(5)
            self.queue.close()
            self.proc = None
