"""`lhd baselines`: expert data and training of the trajectory-diffusion baselines (docs/baselines.md).

    lhd baselines data --out DIR [--layouts N] [--config FILE] [--quick]
    lhd baselines train --robots N --data DIR --out DIR [--steps S] [--config FILE] [--resume] [--quick]

--robots 1: the single-robot model of MPD and MMD; 3, 6, 9: the joint model of DM and SMD for that
team size. Both commands resume where they stopped (the same command again; train: --resume).
Bad input: one line on stderr and exit status 2.
"""
from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

from lhd.cli.signals import stop_on_sigterm

EXIT_BAD_INPUT = 2
QUICK = {"layouts": 8, "shard_size": 4, "steps": 50}


def _config(args):
    from lhd.config import TrajectoryTrainConfig
    cfg = TrajectoryTrainConfig()
    if args.config:
        try:
            cfg = TrajectoryTrainConfig.from_dict(json.loads(Path(args.config).read_text()))
        except (OSError, json.JSONDecodeError) as e:
            raise ValueError(f"cannot read config {args.config}: {e}") from None
    if getattr(args, "quick", False):                   # a first look and the tests: 8 layouts, 50 steps
        cfg = replace(cfg, data=replace(cfg.data, layouts=QUICK["layouts"], shard_size=QUICK["shard_size"]),
                      steps=QUICK["steps"], log_every=10, checkpoint_every=25)
    if getattr(args, "layouts", None) is not None:
        cfg = replace(cfg, data=replace(cfg.data, layouts=args.layouts))
    if getattr(args, "robots", None) is not None:
        cfg = replace(cfg, model=replace(cfg.model, robots=args.robots))
    if getattr(args, "steps", None) is not None:
        cfg = replace(cfg, steps=args.steps)
    if getattr(args, "local_features", None) is not None:
        cfg = replace(cfg, model=replace(cfg.model, local_features=args.local_features))
    return cfg.validate()


def _run(job, interrupted: str) -> int:
    """Run job(); Ctrl-C / SIGTERM -> the resume hint and 130; a bad setting or file -> one line and 2
    (ConfigError, ExpertDataError and CheckpointError are ValueErrors)."""
    try:
        with stop_on_sigterm():
            job()
    except KeyboardInterrupt:
        print(interrupted, file=sys.stderr)
        return 130
    except ValueError as e:
        print(f"lhd: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return 0


def cmd_data(args) -> int:
    from lhd.baselines.diffusion.data import generate

    def job():
        cfg = _config(args)
        generate(cfg.data, args.out, cfg.model.horizon)
    return _run(job, f"lhd baselines data: interrupted; the same command completes {args.out}")


def cmd_train(args) -> int:
    from lhd.baselines.diffusion.train import train

    def job():
        train(_config(args), args.data, args.out, resume=args.resume)
    return _run(job, "lhd baselines train: interrupted; continue with the same command and --resume")


def add_baselines_parser(subparsers) -> None:
    pb = subparsers.add_parser("baselines", help="expert data and training of the diffusion baselines "
                                                  "(DM, MPD, MMD, SMD; docs/baselines.md)")
    sub = pb.add_subparsers(dest="baselines_command", required=True)
    pd = sub.add_parser("data", help="generate (or complete) the expert trajectories")
    pd.add_argument("--out", required=True, help="data directory")
    pd.add_argument("--layouts", type=int, default=None, help="random layouts (default 2000)")
    pd.add_argument("--config", default=None, help="JSON file of a TrajectoryTrainConfig (its data part is used)")
    pd.add_argument("--quick", action="store_true", help="8 layouts (seconds), for a first look and tests")
    pd.set_defaults(func=cmd_data)
    pt = sub.add_parser("train", help="train a trajectory model (resumable)")
    pt.add_argument("--robots", type=int, required=True, help="1: MPD/MMD's single-robot model; N: DM/SMD's joint model")
    pt.add_argument("--data", required=True, help="expert data directory (lhd baselines data)")
    pt.add_argument("--out", required=True, help="checkpoint directory")
    pt.add_argument("--steps", type=int, default=None, help="training steps (default 6000)")
    pt.add_argument("--layouts", type=int, default=None, help="layouts of the data set (default 2000)")
    pt.add_argument("--local-features", type=int, default=None, metavar="F",
                    help="map features read at each robot's waypoints (default 0: the map as one global code)")
    pt.add_argument("--config", default=None, help="JSON file of a TrajectoryTrainConfig")
    pt.add_argument("--resume", action="store_true", help="continue the checkpoint in --out")
    pt.add_argument("--quick", action="store_true", help="50 steps on the --quick data (seconds)")
    pt.set_defaults(func=cmd_train)
