"""Re-plan the failed cases of a planner_success run under changed sampler settings.

Prints how many previously failing cases a setting fixes and how many of a sample of
previous successes it breaks, the quick check used to try coordination changes before a
full benchmark run.

    python benchmarks/failure_cases.py --set steps_per_level=14 --set max_step=0.022
"""
from __future__ import annotations

import argparse
import ast
import json
from dataclasses import fields
from pathlib import Path

from lhd.config import PlannerConfig, SamplerConfig
from lhd.planning.heat_planner import HeatDiffusionPlanner
from lhd.planning.problems import sample_case


def parse_setting(text: str) -> tuple[str, object]:
    name, _, value = text.partition("=")
    known = {f.name for f in fields(SamplerConfig)}
    if name not in known:
        raise SystemExit(f"unknown sampler setting {name!r}; known: {', '.join(sorted(known))}")
    return name, ast.literal_eval(value)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--results", default="benchmarks/results/planner_success.jsonl")
    p.add_argument("--robots", type=int, nargs="+", default=[3, 6, 9])
    p.add_argument("--sample-every", type=int, default=12, help="re-plan every k-th previous success")
    p.add_argument("--set", action="append", default=[], metavar="NAME=VALUE", help="SamplerConfig override")
    args = p.parse_args()
    rows = [json.loads(line) for line in Path(args.results).read_text().splitlines() if line.strip()]
    rows = [r for r in rows if r["robots"] in args.robots]
    failed = [r for r in rows if not r["success"]]
    passed = [r for r in rows if r["success"]][::args.sample_every]
    overrides = dict(parse_setting(s) for s in args.set)
    planner = HeatDiffusionPlanner(config=PlannerConfig(sampler=SamplerConfig(**overrides)))

    def ok(r):
        return planner.plan(sample_case(r["family"], r["variant"], r["robots"], r["case"]), seed=r["case"]).success

    fixed = sum(ok(r) for r in failed)
    kept = sum(ok(r) for r in passed)
    print(f"settings {overrides or 'default'}: fixes {fixed}/{len(failed)} failed cases, "
          f"keeps {kept}/{len(passed)} sampled successes")


if __name__ == "__main__":
    main()
