"""`lhd bench`: the paper's evaluation (docs/bench.md).

    lhd bench table2 [--methods ...] [--families ...] [--robots ...] [--cases N] [--variants N]
                     [--quick] [--out DIR] [--workers N] [--shard I/N] [--cutoff S] [--eecbs PATH]
                     [--checkpoint PATH] [--views N]
    lhd bench table3 | table4 | reachability | ablation [the same options; table4: --checkpoint A,B;
                     reachability: --cases N trials per team size]
    lhd bench merge DIR... [--out DIR]

Bad input: one line on stderr and exit status 2.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from lhd.cli.signals import stop_on_sigterm

EXIT_BAD_INPUT = 2


class BenchUsageError(ValueError):
    pass


DEFAULTS = {   # experiment -> (methods, families, robots); --quick: robots, variants, cases
    "table2": {"methods": ("lhd", "baselines"), "families": None, "robots": (3, 6, 9),
               "quick": {"methods": ("lhd-learned", "lhd-oracle", "eecbs", "ompl-rrtc", "ompl-prrt"),
                         "robots": (3, 6), "variants": 1, "cases": 1}},
    "table3": {"methods": ("lhd-learned",), "families": None, "robots": (15, 20, 25, 30),
               "quick": {"robots": (15,), "variants": 1, "cases": 1}},
    "table4": {"methods": None, "families": None, "robots": (3, 6, 9), "variants": 50, "cases": 1,
               "quick": {"robots": (3,), "variants": 4}},
    "reachability": {"methods": ("lhd", "eecbs-true", "ompl-rrtc-true", "ompl-prrt-true"), "families": None,
                     "robots": (3, 6, 9), "cases": 50, "quick": {"cases": 4}},
    "ablation": {"methods": ("ablation",), "families": ("drop_region",), "robots": (6,),
                 "quick": {"methods": ("lhd-oracle/full", "lhd-oracle/no-heat-kernel-no-shield",
                                       "lhd-oracle/no-robot-coordination", "lhd-oracle/no-retreat"), "variants": 2, "cases": 1}},
}
HELP = {"table2": "Table II: lhd against the baselines on the four families",
        "table3": "Table III: 15-30 robots over 9 shared instructions (learned field, current success rule)",
        "table4": "Table IV: visual shifts on unseen layouts, one row per --checkpoint A,B",
        "reachability": "reachability: one of two apples sealed, lhd against the baselines given the nearest one",
        "ablation": "ablation: lhd with one sampler heuristic off, or on an obstacle-free Gaussian kernel"}


def _add_run_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--methods", nargs="+", default=None,
                   help="method names or groups (lhd, eecbs, ompl, baselines, ablation, all), spaces or commas")
    p.add_argument("--families", nargs="+", default=None, help="default: all four (ablation: drop_region)")
    p.add_argument("--robots", nargs="+", type=int, default=None, help="team sizes")
    p.add_argument("--variants", type=int, default=None, help="variants per family, the first N (default 12)")
    p.add_argument("--cases", type=int, default=None, help="random cases per variant (default 10; reachability: trials per team size, 50)")
    p.add_argument("--quick", action="store_true", help="a small subset for a first look (minutes)")
    p.add_argument("--out", default="bench-results", help="output folder (default bench-results)")
    p.add_argument("--workers", type=int, default=1, help="parallel processes (default 1)")
    p.add_argument("--shard", default=None, help="run slice I of N (1-based), e.g. 2/8, for job arrays")
    p.add_argument("--cutoff", type=float, default=None, help="seconds per case (default 180; --quick 8)")
    p.add_argument("--eecbs", default=None, help="official EECBS binary (default $LHD_EECBS, else the stand-in)")
    p.add_argument("--diffusion", default=None,
                   help="folder of the diffusion baselines' models (single, joint-N; default: the shipped ones)")
    p.add_argument("--checkpoint", default=None,
                   help="learned field checkpoint (default: the shipped one); table4: A,B for one row each")
    p.add_argument("--views", type=int, default=1,
                   help="learned field: test-time views of the image (1, 2, 4 or 8, averaged; the rows are "
                        "named lhd-learned...#N; default 1)")
    p.set_defaults(func=cmd_bench)


def add_bench_parser(subparsers) -> argparse.ArgumentParser:
    """Register `lhd bench` (table2, table3, table4, reachability, ablation, merge) on an argparse subparsers object."""
    pb = subparsers.add_parser("bench", help="run the paper's benchmark tables (resumable; docs/bench.md)")
    exp = pb.add_subparsers(dest="experiment", required=True)
    for name in DEFAULTS:
        _add_run_options(exp.add_parser(name, help=HELP[name]))
    pm = exp.add_parser("merge", help="join the JSONL files of several runs or shards into one set of tables")
    pm.add_argument("dirs", nargs="+", help="folders holding EXPERIMENT.jsonl files")
    pm.add_argument("--out", default=None, help="output folder (default: the first DIR)")
    pm.set_defaults(func=cmd_bench)
    return pb


# experiment -> (the option it does not use, what to give instead)
UNUSED = {"table4": ("cases", "one case per layout; --variants N sets its unseen layouts (default 50)"),
          "reachability": ("variants", "each trial takes its own variant; --cases N sets its trials per team "
                                       "size (default 50)")}


def _settings(args) -> dict:
    from lhd.evaluation.bench.experiments import FAMILIES, QUICK_CUTOFF
    from lhd.evaluation.bench.methods import expand_methods, with_views
    from lhd.scenes.families import FAMILIES as FAMILY_NAMES, NUM_VARIANTS
    d = DEFAULTS[args.experiment]
    q = d["quick"] if args.quick else {}
    from lhd.config import VIEWS
    if args.views not in VIEWS:
        raise BenchUsageError(f"--views must be 1, 2, 4 or 8 (symmetries of the square), got {args.views}")
    methods = args.methods or q.get("methods", d["methods"]) or _checkpoint_methods(args.checkpoint)
    s = {"methods": list(dict.fromkeys(with_views(m, args.views) for m in expand_methods(methods))),
         "families": list(args.families or d["families"] or FAMILIES),
         "robots": list(args.robots or q.get("robots", d["robots"])),
         "variants": _given(args.variants, q.get("variants", d.get("variants", NUM_VARIANTS))),
         "cases": _given(args.cases, q.get("cases", d.get("cases", 10))),
         "cutoff": _given(args.cutoff, QUICK_CUTOFF if args.quick else 180.0)}
    bad = [f for f in s["families"] if f not in FAMILY_NAMES]
    if bad:
        raise BenchUsageError(f"unknown family {bad[0]!r} (choose from {', '.join(FAMILY_NAMES)})")
    unused = UNUSED.get(args.experiment)
    if unused and getattr(args, unused[0]) is not None:
        raise BenchUsageError(f"{args.experiment} does not use --{unused[0]}: {unused[1]}")
    if args.experiment == "table4":                                             # --variants: unseen layouts
        if any(n < 1 for n in s["robots"]) or s["variants"] < 1:
            raise BenchUsageError("--robots and --variants (unseen layouts) must be positive")
    elif any(n < 1 for n in s["robots"]) or s["cases"] < 1 or not 1 <= s["variants"] <= NUM_VARIANTS:
        raise BenchUsageError(f"--robots and --cases must be positive and --variants in 1..{NUM_VARIANTS}")
    if not (math.isfinite(s["cutoff"]) and s["cutoff"] > 0) or args.workers < 1:
        raise BenchUsageError("--cutoff (a finite number of seconds) and --workers must be positive")
    _check_models(args)
    return s


def _check_models(args) -> None:
    """--checkpoint and --diffusion name readable models before any case runs: a typo would otherwise make
    every learned case a crash row, which a run with the right path would then take as done."""
    from lhd.model.checkpoint import CheckpointError, read_config
    from lhd.planning.learned import checkpoint_path
    if args.checkpoint:                                  # table4: one or more, A,B
        for name in (args.checkpoint.split(",") if args.experiment == "table4" else [args.checkpoint]):
            try:
                read_config(checkpoint_path(name))
            except CheckpointError as e:
                raise BenchUsageError(f"--checkpoint: {e}") from None
    if args.diffusion and not Path(args.diffusion).is_dir():
        raise BenchUsageError(f"--diffusion {args.diffusion!r} is not a folder")


def _given(value, default):
    """The user's value where one was given, even 0 (which the range checks then refuse), else the default."""
    return default if value is None else value


def _checkpoint_methods(checkpoints: str | None) -> list[str]:
    """table4's rows: lhd-learned@PATH for each of --checkpoint A,B (default: the shipped checkpoint; a packaged
    checkpoint by its name)."""
    from lhd.planning.learned import PACKAGED_CHECKPOINTS, SHIPPED_CHECKPOINT, checkpoint_path
    paths = [checkpoint_path(p) for p in (checkpoints or str(SHIPPED_CHECKPOINT)).split(",") if p]
    missing = [p for p in paths if not p.is_dir()]
    if missing:
        raise BenchUsageError(f"checkpoint {str(missing[0])!r} is not a folder")
    packaged = PACKAGED_CHECKPOINTS.resolve()

    def shown(p: Path) -> str:      # the name only where it means this directory (a local folder of that name wins)
        same = p.resolve().parent == packaged and checkpoint_path(p.name).resolve() == p.resolve()
        return p.name if same else str(p.resolve())
    return [f"lhd-learned@{shown(p)}" for p in paths]


def _shard_and_binary(args) -> tuple[tuple[int, int], str | None]:
    from lhd.evaluation.bench.experiments import parse_shard
    try:
        shard = parse_shard(args.shard) if args.shard else (1, 1)
    except ValueError as e:
        raise BenchUsageError(str(e)) from None
    eecbs = args.eecbs or os.environ.get("LHD_EECBS")
    if eecbs and not os.access(eecbs, os.X_OK):
        raise BenchUsageError(f"EECBS binary {eecbs!r} is not an executable file")
    return shard, eecbs


def _run_experiment(args) -> int:
    from lhd.evaluation.bench import experiments
    from lhd.evaluation.bench.methods import MethodOptions
    from lhd.evaluation.bench.report import write_reports
    from lhd.evaluation.bench.runner import Store, run
    s = _settings(args)
    shard, eecbs = _shard_and_binary(args)
    out, name = Path(args.out), args.experiment
    build = getattr(experiments, f"{name}_cases")
    cases = experiments.shard(build(s["methods"], s["families"], s["robots"], s["variants"], s["cases"]), *shard)
    store = Store(out / f"{name}.jsonl")
    options = MethodOptions(time_budget=s["cutoff"], eecbs=eecbs, checkpoint=args.checkpoint,
                            prrt_chunk=0.25 if args.quick else 1.0, diffusion=args.diffusion)
    interrupted = False
    try:
        with stop_on_sigterm():                        # a job scheduler's stop: the same as Ctrl-C
            run(cases, store, options, s["cutoff"], args.workers, name + (f" shard {args.shard}" if args.shard else ""))
    except KeyboardInterrupt:
        interrupted = True
        print("\ninterrupted: the rows so far are kept; the same command resumes", file=sys.stderr)
    keys = {c.key for c in cases}
    rows = [r for k, r in store.rows.items() if k in keys]
    paths = write_reports(name, rows, out) if rows else []
    print(f"{len(rows)}/{len(cases)} cases in {store.path}" + "".join(f"; wrote {p}" for p in paths))
    return 130 if interrupted else 0


def _run_merge(args) -> int:
    from lhd.evaluation.bench.report import REPORTS, merge
    dirs = [Path(d) for d in args.dirs]
    for d in dirs:
        if not any((d / f"{e}.jsonl").is_file() for e in REPORTS):
            raise BenchUsageError(f"no {', '.join(f'{e}.jsonl' for e in REPORTS)} in {d}")
    out = Path(args.out) if args.out else dirs[0]
    for e in REPORTS:
        have = [d for d in dirs if (d / f"{e}.jsonl").is_file()]
        if have:
            n, clash = merge(have, out, e)
            print(f"merged {n} rows into {out / (e + '.jsonl')}; wrote {out / (e + '.md')}, {out / (e + '.png')}"
                  + (f"; {clash} keys with different results in different folders (the first kept)" if clash else ""))
    return 0


def cmd_bench(args) -> int:
    """Run `lhd bench EXPERIMENT`; bad input -> one line on stderr, exit 2."""
    from lhd.evaluation.bench.methods import MethodError
    from lhd.evaluation.bench.runner import StoreError
    try:
        return _run_merge(args) if args.experiment == "merge" else _run_experiment(args)
    except (BenchUsageError, MethodError, StoreError) as e:
        print(f"lhd: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
