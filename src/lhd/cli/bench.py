"""`lhd bench`: the paper's evaluation (docs/bench.md).

    lhd bench table2 [--methods ...] [--families ...] [--robots ...] [--cases N] [--variants N]
                     [--quick] [--out DIR] [--workers N] [--shard I/N] [--cutoff S] [--eecbs PATH]
    lhd bench merge DIR... [--out DIR]

Bad input: one line on stderr and exit status 2.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

EXIT_BAD_INPUT = 2


class BenchUsageError(ValueError):
    pass


def add_bench_parser(subparsers) -> argparse.ArgumentParser:
    """Register `lhd bench` (experiments table2 and merge) on an argparse subparsers object."""
    pb = subparsers.add_parser("bench", help="run the paper's benchmark tables (resumable; docs/bench.md)")
    exp = pb.add_subparsers(dest="experiment", required=True)
    t2 = exp.add_parser("table2", help="Table II: lhd against the baselines on the four families")
    t2.add_argument("--methods", nargs="+", default=None,
                    help="method names or groups (lhd, eecbs, ompl, baselines, all), spaces or commas")
    t2.add_argument("--families", nargs="+", default=None, help="default: all four")
    t2.add_argument("--robots", nargs="+", type=int, default=None, help="team sizes (default 3 6 9)")
    t2.add_argument("--variants", type=int, default=None, help="variants per family, the first N (default 12)")
    t2.add_argument("--cases", type=int, default=None, help="random cases per variant (default 10)")
    t2.add_argument("--quick", action="store_true", help="a small subset for a first look (minutes)")
    t2.add_argument("--out", default="bench-results", help="output folder (default bench-results)")
    t2.add_argument("--workers", type=int, default=1, help="parallel processes (default 1)")
    t2.add_argument("--shard", default=None, help="run slice I of N (1-based), e.g. 2/8, for job arrays")
    t2.add_argument("--cutoff", type=float, default=None, help="seconds per case (default 180; --quick 8)")
    t2.add_argument("--eecbs", default=None, help="official EECBS binary (default $LHD_EECBS, else the stand-in)")
    t2.add_argument("--checkpoint", default=None, help="learned field checkpoint (default: the shipped one)")
    t2.set_defaults(func=cmd_bench)
    pm = exp.add_parser("merge", help="join the JSONL files of several runs or shards into one set of tables")
    pm.add_argument("dirs", nargs="+", help="folders holding table2.jsonl")
    pm.add_argument("--out", default=None, help="output folder (default: the first DIR)")
    pm.set_defaults(func=cmd_bench)
    return pb


def _table2_settings(args) -> dict:
    from lhd.evaluation.bench.experiments import FAMILIES, QUICK, TABLE2_ROBOTS, parse_shard
    from lhd.evaluation.bench.methods import expand_methods
    from lhd.scenes.families import FAMILIES as FAMILY_NAMES, NUM_VARIANTS
    q = args.quick
    s = {"methods": expand_methods(args.methods or (QUICK["methods"] if q else ("lhd", "baselines"))),
         "families": list(args.families or FAMILIES),
         "robots": list(args.robots or (QUICK["robots"] if q else TABLE2_ROBOTS)),
         "variants": args.variants or (QUICK["variants"] if q else NUM_VARIANTS),
         "cases": args.cases or (QUICK["cases"] if q else 10),
         "cutoff": args.cutoff or (QUICK["cutoff"] if q else 180.0)}
    bad = [f for f in s["families"] if f not in FAMILY_NAMES]
    if bad:
        raise BenchUsageError(f"unknown family {bad[0]!r} (choose from {', '.join(FAMILY_NAMES)})")
    if any(n < 1 for n in s["robots"]) or s["cases"] < 1 or not 1 <= s["variants"] <= NUM_VARIANTS:
        raise BenchUsageError(f"--robots and --cases must be positive and --variants in 1..{NUM_VARIANTS}")
    if s["cutoff"] <= 0 or args.workers < 1:
        raise BenchUsageError("--cutoff and --workers must be positive")
    try:
        s["shard"] = parse_shard(args.shard) if args.shard else (1, 1)
    except ValueError as e:
        raise BenchUsageError(str(e)) from None
    eecbs = args.eecbs or os.environ.get("LHD_EECBS")
    if eecbs and not os.access(eecbs, os.X_OK):
        raise BenchUsageError(f"EECBS binary {eecbs!r} is not an executable file")
    s["eecbs"] = eecbs
    return s


def _run_table2(args) -> int:
    from lhd.evaluation.bench.experiments import shard, table2_cases
    from lhd.evaluation.bench.methods import MethodOptions
    from lhd.evaluation.bench.report import write_reports
    from lhd.evaluation.bench.runner import Store, run
    s = _table2_settings(args)
    out = Path(args.out)
    cases = shard(table2_cases(s["methods"], s["families"], s["robots"], s["variants"], s["cases"]), *s["shard"])
    store = Store(out / "table2.jsonl")
    options = MethodOptions(time_budget=s["cutoff"], eecbs=s["eecbs"], checkpoint=args.checkpoint,
                            prrt_chunk=0.25 if args.quick else 1.0)
    label = "table2" + (f" shard {args.shard}" if args.shard else "")
    try:
        run(cases, store, options, s["cutoff"], args.workers, label)
    except KeyboardInterrupt:
        print("\ninterrupted: the rows so far are kept; the same command resumes", file=sys.stderr)
    keys = {c.key for c in cases}
    rows = [r for k, r in store.rows.items() if k in keys]
    paths = write_reports("table2", rows, out) if rows else []
    print(f"{len(rows)}/{len(cases)} cases in {store.path}" + "".join(f"; wrote {p}" for p in paths))
    return 0


def _run_merge(args) -> int:
    from lhd.evaluation.bench.report import merge
    dirs = [Path(d) for d in args.dirs]
    missing = [d for d in dirs if not (d / "table2.jsonl").is_file()]
    if missing:
        raise BenchUsageError(f"no table2.jsonl in {missing[0]}")
    out = Path(args.out) if args.out else dirs[0]
    n, clash = merge(dirs, out)
    print(f"merged {n} rows into {out / 'table2.jsonl'}; wrote {out / 'table2.md'}, {out / 'table2.png'}"
          + (f"; {clash} keys with different results in different folders (the first kept)" if clash else ""))
    return 0


def cmd_bench(args) -> int:
    """Run `lhd bench EXPERIMENT`; bad input -> one line on stderr, exit 2."""
    from lhd.evaluation.bench.methods import MethodError
    try:
        return _run_merge(args) if args.experiment == "merge" else _run_table2(args)
    except (BenchUsageError, MethodError) as e:
        print(f"lhd: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
