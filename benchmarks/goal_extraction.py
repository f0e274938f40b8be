"""What a `-grounding` baseline's goal extraction costs: the grounding head alone against the full prediction.

For the first `--cases` problems of each family (variant i, case 0) at `--robots`, the goal points of
lhd.baselines.goals.GroundingGoals taken two ways on the same picture: from
LearnedFieldProvider.predict (the score field decoded too, the way before 2026-12-24 evening) and from
LearnedFieldProvider.ground (the grounding head alone, what GroundingGoals calls now). The provider's
image cache is emptied before each call, so each time includes reading the picture, as a baseline's
first problem on a map does. One row per family: median seconds each way, their ratio, and in how many
problems the two give the same goal points.

    python benchmarks/goal_extraction.py [--checkpoint minilm-64-robust] [--cases 12] [--robots 9] [--views 1]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from lhd.baselines.goals import region_point
from lhd.evaluation.bench.experiments import FAMILIES
from lhd.planning.learned import LearnedFieldProvider
from lhd.planning.problems import sample_case


def _points(goal_maps) -> np.ndarray:
    return np.array([p if (p := region_point(m)) is not None else (np.nan, np.nan) for m in goal_maps])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", default="minilm-64-robust")
    ap.add_argument("--cases", type=int, default=12)
    ap.add_argument("--robots", type=int, default=9)
    ap.add_argument("--views", type=int, default=1)
    args = ap.parse_args(argv)
    provider = LearnedFieldProvider(args.checkpoint, views=args.views)
    ways = {"predict": lambda im, texts: provider.predict(im, texts)[2],
            "ground": lambda im, texts: provider.ground(im, texts)[0]}
    warm = sample_case(FAMILIES[0], 0, args.robots, 0)
    for way in ways.values():                          # the encoders' first calls are not timed
        way(warm.scene.image, [warm.tasks[0].instruction])
    print("| family | problems | predict, median (s) | ground, median (s) | ratio | same goal points |")
    print("|---|---|---|---|---|---|")
    for family in FAMILIES:
        t, same = {w: [] for w in ways}, 0
        for i in range(args.cases):
            problem = sample_case(family, i % 12, args.robots, 0)
            texts = list(dict.fromkeys(task.instruction for task in problem.tasks))
            points = {}
            for name, way in ways.items():
                provider._images.clear()
                t0 = time.perf_counter()
                points[name] = _points(way(problem.scene.image, texts))
                t[name].append(time.perf_counter() - t0)
            same += np.array_equal(points["predict"], points["ground"], equal_nan=True)
        a, b = np.median(t["predict"]), np.median(t["ground"])
        print(f"| {family} | {args.cases} | {a:.4f} | {b:.4f} | {a / b:.1f}x | {same} of {args.cases} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
