"""Re-plan the failed cases of a benchmark run under changed sampler settings.

Prints how many previously failing cases a setting fixes and how many of a sample of
previous successes it breaks, the quick check used to try coordination changes before a
full benchmark run.

    python benchmarks/failure_cases.py --set steps_per_level=14 --set max_step=0.022
    python benchmarks/failure_cases.py --field learned --results benchmarks/results/learned.jsonl --robots 9

Reads the oracle's planner_success.jsonl, or the held-out section of learned_planner.py's
learned.jsonl (rows of the chosen field only).
"""
from __future__ import annotations

import argparse
import ast
import json
from dataclasses import fields
from pathlib import Path

from lhd.config import PlannerConfig, SamplerConfig
from lhd.planning.heat_planner import HeatDiffusionPlanner
from lhd.planning.learned import LearnedFieldProvider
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
    p.add_argument("--field", choices=["oracle", "learned"], default="oracle")
    p.add_argument("--checkpoint", default=None, help="learned field: default the shipped checkpoint")
    p.add_argument("--views", type=int, default=1, help="learned field: test-time symmetric views (1, 2, 4, 8)")
    args = p.parse_args()
    rows = [json.loads(line) for line in Path(args.results).read_text().splitlines() if line.strip()]
    provider = LearnedFieldProvider(args.checkpoint, views=args.views) if args.field == "learned" else None
    rows = [r for r in rows if r["robots"] in args.robots and r.get("section", "heldout") == "heldout"
            and r.get("planner", f"lhd-{args.field}") == f"lhd-{args.field}"
            and (provider is None or r.get("ck") == provider.tag)]      # the rows of this checkpoint and views
    failed = [r for r in rows if not r["success"]]
    passed = [r for r in rows if r["success"]][::args.sample_every]
    overrides = dict(parse_setting(s) for s in args.set)
    planner = HeatDiffusionPlanner(provider, PlannerConfig(sampler=SamplerConfig(**overrides)))

    def ok(r):
        return planner.plan(sample_case(r["family"], r["variant"], r["robots"], r["case"]), seed=r["case"]).success

    fixed = sum(ok(r) for r in failed)
    kept = sum(ok(r) for r in passed)
    print(f"settings {overrides or 'default'}: fixes {fixed}/{len(failed)} failed cases, "
          f"keeps {kept}/{len(passed)} sampled successes")


if __name__ == "__main__":
    main()
