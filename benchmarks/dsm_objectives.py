"""Points DSM (positions drawn from u_t, the paper) vs the dense variant (every cell weighted by u_t),
and the dense variant with a distractor share (weight on another object's heat).

Trains the same small network with each objective for the same number of steps on
the same data and batches, side by side in one run, and prints wall time per step
and the held-out field error / direction agreement / grounding IoU of each
(lhd.training.loop.field_metrics).
Runs are kept under --out and resume if interrupted.

    python benchmarks/dsm_objectives.py --steps 300
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import emit_table  # noqa: E402

from lhd.config import TrainConfig  # noqa: E402
from lhd.model.checkpoint import load_checkpoint
from lhd.training.loop import train


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--config", default="configs/shipped.json", help="data settings come from this config")
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--batch-size", type=int, default=8)
    p.add_argument("--out", default="benchmarks/results/dsm")
    args = p.parse_args()
    base = TrainConfig.from_dict(json.loads(Path(args.config).read_text()))
    base = replace(base, model=replace(base.model, channels=(16, 32, 48, 64)), steps=args.steps,
                   batch_size=args.batch_size, warmup_steps=min(50, args.steps // 4), validate_every=args.steps,
                   checkpoint_every=max(1, args.steps // 4), validation_cases=0, max_minutes=None)
    rows = []
    variants = (("points", "points", 0.0), ("dense", "dense", 0.0), ("dense-distractor", "dense", 0.15))
    for objective, kind, share in variants:
        cfg = replace(base, objective=kind, distractor_share=share)
        run = Path(args.out) / objective
        t0 = time.time()
        resume = (run / "config.json").exists()
        if not (resume and load_checkpoint(run).step >= cfg.steps):
            train(cfg, run, resume=resume, device="cpu", log=lambda m: print(f"[{objective}] {m}", file=sys.stderr))
        wall = time.time() - t0
        m = load_checkpoint(run).metrics
        rows.append((objective, wall / cfg.steps if not resume else float("nan"), m))
    lines = [f"small ScoreNet {base.model.channels}, batch {base.batch_size}, {base.steps} steps each, same data",
             "| objective | s / step | held-out field error E_u|F - F*|^2 | cosine (all levels) | cosine (lower half) "
             "| grounding IoU |",
             "|---|---|---|---|---|---|"]
    for name, sps, m in rows:
        lines.append(f"| {name} | {sps:.2f} | {m.get('val_field_error', float('nan')):.4f} | "
                     f"{m.get('val_cosine', float('nan')):.3f} | {m.get('val_cosine_low_levels', float('nan')):.3f} | "
                     f"{m.get('val_goal_iou', float('nan')):.3f} |")
    emit_table(lines, Path(args.out) / "dsm_objectives.md")


if __name__ == "__main__":
    main()
