"""Training steps a second with the batches made in the training process and ahead in a second one.

`lhd train`'s loop on a real config, side by side in one run: the same steps, once with
`prefetch` 0 (each batch made, then the model's step) and once with the given prefetch (a forked
process makes the next batches while the model trains, lhd.training.stream). Validation and
periodic checkpoints are off; the rate is read from the run's history between step `--skip` and the
last (data loading and the first steps left out). The two runs end with the same weights (the batches
are a function of the step); the table says whether they did.

    python benchmarks/training_throughput.py [--config configs/robust-finetune-10.json] [--steps 60]
        [--prefetch 2] [--threads 1]
"""
from __future__ import annotations

import argparse
import json
import tempfile
from dataclasses import replace
from pathlib import Path

import torch

from lhd.config import TrainConfig
from lhd.model.checkpoint import load_checkpoint
from lhd.training.loop import checksum, train


def rate(history: Path, skip: int) -> float:
    """Steps a second between step `skip` and the last step of a run's history.jsonl."""
    steps = [json.loads(line) for line in history.read_text().splitlines()]
    steps = [s for s in steps if "step" in s and "elapsed_s" in s]
    first = next(s for s in steps if s["step"] >= skip)
    last = steps[-1]
    return (last["step"] - first["step"]) / (last["elapsed_s"] - first["elapsed_s"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--config", default="configs/robust-finetune-10.json")
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--skip", type=int, default=10, help="steps left out of the rate (warm-up)")
    ap.add_argument("--prefetch", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1, help="torch threads of the training process")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    cfg = TrainConfig.from_dict(json.loads(Path(args.config).read_text()))
    cfg = replace(cfg, steps=args.steps, max_minutes=None, validation_cases=0, validate_every=10 ** 9,
                  checkpoint_every=10 ** 9, log_every=1)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for prefetch in (0, args.prefetch):
            out = Path(tmp) / f"prefetch{prefetch}"
            train(replace(cfg, prefetch=prefetch), out, device="cpu", log=lambda *_: None)
            rows.append((prefetch, rate(out / "history.jsonl", args.skip), checksum(load_checkpoint(out).model)))
    base = rows[0][1]
    print(f"{args.config}: augment {cfg.augment}, batch {cfg.batch_size}, steps {args.skip}-{args.steps}, "
          f"{args.threads} torch thread(s)")
    print("| prefetch | steps/s | speed-up | final weights |")
    print("|---|---|---|---|")
    for prefetch, r, digest in rows:
        same = "the same" if digest == rows[0][2] else "DIFFER"
        print(f"| {prefetch} | {r:.2f} | {r / base:.2f}x | {digest[:12]} ({same}) |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
