"""What blind deblurring (LearnedFieldProvider(deblur=True), the default) costs a plan and what it buys.

For Table IV's first unseen layouts (lhd.evaluation.bench.experiments.shifted_case) in each rendering
style and team size, the learned planner with and without deblurring, one after the other on the same
problem (the provider's image cache emptied before each plan): median planning time, team success, and
how many pictures were read deconvolved. One row per (style, robots).

    python benchmarks/deblur_cost.py [--checkpoint minilm-64-robust] [--layouts 12] [--robots 3 9]
                                     [--styles default texture blur]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from lhd.evaluation.bench.experiments import FAMILIES, shifted_case
from lhd.planning.heat_planner import HeatDiffusionPlanner
from lhd.planning.learned import LearnedFieldProvider


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", default="minilm-64-robust")
    ap.add_argument("--layouts", type=int, default=12)
    ap.add_argument("--robots", type=int, nargs="+", default=[3, 9])
    ap.add_argument("--styles", nargs="+", default=["default", "texture", "blur"])
    args = ap.parse_args(argv)
    planners = {on: HeatDiffusionPlanner(LearnedFieldProvider(args.checkpoint, deblur=on)) for on in (True, False)}
    for planner in planners.values():                 # warm: the encoders' first calls are not timed
        planner.plan(shifted_case(FAMILIES[0], 0, args.robots[0], args.styles[0]), seed=0)
    print("| style | robots | layouts | median T, deblur on / off (s) | team success on / off | read deconvolved |")
    print("|---|---|---|---|---|---|")
    for style in args.styles:
        for n in args.robots:
            t, ok, deconvolved = {True: [], False: []}, {True: [], False: []}, 0
            for i in range(args.layouts):
                problem = shifted_case(FAMILIES[i % len(FAMILIES)], i, n, style)
                for on, planner in planners.items():
                    planner.provider._images.clear()
                    t0 = time.perf_counter()
                    plan = planner.plan(problem, seed=0)
                    t[on].append(time.perf_counter() - t0)
                    ok[on].append(plan.success)
                    deconvolved += on and planner.provider.last_deblur_px > 0
            print(f"| {style} | {n} | {args.layouts} | {np.median(t[True]):.3f} / {np.median(t[False]):.3f} | "
                  f"{np.mean(ok[True]):.2f} / {np.mean(ok[False]):.2f} | {deconvolved} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
