"""What the score network's image heads see under each rendering: wall contrast, obstacle IoU, grounding.

For case 0 of every held-out benchmark variant (4 families x 12, 6 robots), each rendering style of
lhd.scenes.render: the contrast of walls against the floor in the picture (mean luminance of floor
pixels minus that of wall pixels, 0-1, and that difference over the picture's pixel std), the IoU of
the obstacle head's mask with the true one, and per instruction whether the grounding head's goal map
covers an instance of the instructed object (hit: a goal cell within 1.5 cells of one) and whether it
also marks cells away from every instance (false: a goal cell farther than 0.3 units from all of
them). One row per style; no planning.

    python benchmarks/vision_heads.py [--checkpoint DIR] [--styles default dark ...] [--out DIR]
"""
from __future__ import annotations

import argparse
import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from lhd.geometry.grid import cell_centres, cell_size
from lhd.io import atomic_write_text
from lhd.planning.learned import LearnedFieldProvider
from lhd.planning.problems import sample_case
from lhd.scenes.families import NUM_VARIANTS
from lhd.scenes.render import STYLES, render
from lhd.scenes.tasks import task_sources

FAMILIES = ("drop_region", "conveyor", "room", "shelf")


def head_metrics(provider: LearnedFieldProvider, style: str, robots: int = 6) -> dict:
    """Means over the held-out cases of one rendering style (see the module docstring)."""
    contrast, contrast_z, iou, hit, false = [], [], [], [], []
    for f in FAMILIES:
        for v in range(NUM_VARIANTS):
            p = sample_case(f, v, robots, 0)
            sc = p.scene
            image = render(sc.boxes, sc.objects, sc.shape, seed=0, style=style)
            lum = image.astype(np.float64).mean(-1) / 255.0
            wall, floor = sc.mask, ~sc.mask
            contrast.append(lum[floor].mean() - lum[wall].mean())
            contrast_z.append(contrast[-1] / (lum.std() + 1e-9))
            texts = [t.instruction for t in p.tasks]
            _, obstacles, goals = provider.predict(image, texts)
            iou.append((obstacles & wall).sum() / max(1, (obstacles | wall).sum()))
            c = cell_centres(sc.shape)
            d_cell = cell_size(sc.shape)[0]
            for k, t in enumerate(p.tasks):
                src = task_sources(replace(sc, image=image), t)
                d = np.min(np.linalg.norm(c[:, :, None, :] - src[None, None], axis=-1), axis=-1)
                g = goals[k]
                hit.append(bool((g & (d <= 1.5 * d_cell)).any()))
                false.append(bool((g & (d > 0.3)).any()))
    return {"style": style, "cases": len(iou), "wall_contrast": float(np.mean(contrast)),
            "wall_contrast_over_std": float(np.mean(contrast_z)), "obstacle_iou": float(np.mean(iou)),
            "goal_hit": float(np.mean(hit)), "goal_false": float(np.mean(false))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", default=None, help="checkpoint directory (default: the shipped one)")
    ap.add_argument("--styles", nargs="+", default=list(STYLES), choices=STYLES)
    ap.add_argument("--out", default="benchmarks/results", help="writes vision_heads.jsonl there (appends)")
    args = ap.parse_args(argv)
    provider = LearnedFieldProvider(args.checkpoint)
    rows = []
    print("| style | cases | wall contrast | contrast / std | obstacle IoU | goal hit | goal false |")
    print("|---|---|---|---|---|---|---|")
    for st in args.styles:
        r = {"checkpoint": str(provider.checkpoint), **head_metrics(provider, st)}
        rows.append(r)
        print(f"| {st} | {r['cases']} | {r['wall_contrast']:.3f} | {r['wall_contrast_over_std']:.2f} | "
              f"{r['obstacle_iou']:.3f} | {r['goal_hit']:.3f} | {r['goal_false']:.3f} |", flush=True)
    out = Path(args.out) / "vision_heads.jsonl"
    out.parent.mkdir(parents=True, exist_ok=True)
    old = out.read_text() if out.exists() else ""
    atomic_write_text(out, old + "".join(json.dumps(r) + "\n" for r in rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
