"""Command line: `lhd plan`, `lhd fields`, `lhd demo`, `lhd train`, `lhd data`.

Bad input exits with status 2 and one line naming the problem; `--strict` makes a
plan whose team failed exit with status 3.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

# numpy, scipy and the planner's modules are imported where they are used: the one-shot commands
# choose their thread settings (command_settings) before numpy loads its BLAS
from lhd.cli.signals import stop_on_sigterm
from lhd.config import COORDINATION_METHODS, ConfigError, CoordinationConfig, PlannerConfig
from lhd.scenes.objects import KINDS

if TYPE_CHECKING:
    from lhd.planning.interface import Problem, Task

EXIT_BAD_INPUT, EXIT_TEAM_FAILED = 2, 3
KNOWN_OBJECTS = ", ".join(KINDS)           # the goal-object catalogue (lhd.scenes.objects)
DEMO_FILE = Path(__file__).resolve().parent.parent / "data" / "demo.json"


class UsageError(Exception):
    """Bad command-line input; printed as one line, exit status 2."""


# -- parsing helpers ------------------------------------------------------------------------
def _xy(text: str, what: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise UsageError(f"{what} {text!r} is not of the form X,Y (e.g. -0.5,0.25)") from None
    return x, y


def _numbers(text: str | None, what: str, n: int, kind=float):
    """None, or the n comma-separated numbers of an option (UsageError naming the option otherwise)."""
    if text is None:
        return None
    try:
        values = tuple(kind(v) for v in text.split(","))
    except ValueError:
        values = ()
    if len(values) != n:
        form = "W_M,H_M (e.g. 18,12)" if n == 2 else "X0,Y0,X1,Y1 (e.g. 100,40,900,620)"
        raise UsageError(f"{what} {text!r} is not of the form {form}")
    return values


def _add_scene_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("scene (one of)")
    g.add_argument("--family", help="map family: drop_region, conveyor, room, shelf, empty (default room "
                                                  "when no scene is given)")
    g.add_argument("--variant", type=int, default=0, help="benchmark variant 0..11 (default 0)")
    g.add_argument("--scene", help="scene JSON written by lhd (Scene.save)")
    g.add_argument("--image", help="top-down picture of the user's scene (PNG or JPEG, any size and aspect, "
                                   "RGB, RGBA or grayscale)")
    g.add_argument("--extent", help="--image: W_M,H_M, the metres the picture (or --crop) spans (default: the "
                                    "paper's 18 m on its longer side)")
    g.add_argument("--crop", help="--image: X0,Y0,X1,Y1, the region of interest in pixels (x right, y down)")
    g.add_argument("--mask", help="obstacle mask PNG, same size as --image (dark = obstacle)")
    g.add_argument("--goals", help="goals JSON: [{\"kind\": \"apple\", \"x\": 0.5, \"y\": -0.2}, ...]")
    g.add_argument("--movingai", help="MovingAI .map grid (obstacles only), any size up to 512 cells a side")
    g.add_argument("--cell-size", type=float, default=None, help="MovingAI: metres per map cell (default 1)")
    g.add_argument("--resolution", type=int, default=None,
                   help="heat grid side, 16..512 (families: H x H, default 64; MovingAI: the largest odd number "
                        "of grid cells per map cell that fits this side, default 160, at least 3 where 3 fit 512)")
    r = p.add_mutually_exclusive_group()
    r.add_argument("--robot-radius", type=float, default=None, help="robot radius r in units (d_safe = 2r); default 0.05")
    r.add_argument("--robot-radius-m", type=float, default=None, help="robot radius in metres")
    r.add_argument("--robot-radius-cells", type=float, default=None,
                   help="MovingAI: robot radius in map cells (default 0.25 on MovingAI maps)")


def _config(args) -> PlannerConfig:
    cfg = PlannerConfig()
    if args.robot_radius is not None:
        cfg = cfg.with_robot_radius(args.robot_radius)
    if getattr(args, "coordination", None):
        cfg = cfg.with_coordination(args.coordination)
    try:
        return cfg.validate()
    except ConfigError as e:
        raise UsageError(str(e)) from None


def _scene_config(args, cfg: PlannerConfig, scene) -> PlannerConfig:
    """The settings for this scene: the radius in metres or map cells converted to units; on a
    MovingAI map the heat margin, step lengths and eps follow its cell (grid_map_config)."""
    from lhd.scenes.user import grid_map_config, read_movingai_map
    radius = cfg.robot.radius
    if args.robot_radius_m is not None:
        radius = args.robot_radius_m / scene.metres_per_unit
    if getattr(args, "movingai", None):
        map_shape = read_movingai_map(args.movingai).shape
        cells = 0.25 if args.robot_radius is None and args.robot_radius_m is None else None
        cells = args.robot_radius_cells if args.robot_radius_cells is not None else cells
        if cells is not None:
            radius = cells * 2.0 / max(map_shape)
        try:
            return grid_map_config(cfg, map_shape, radius)
        except ConfigError as e:
            raise UsageError(str(e)) from None
    if args.robot_radius_cells is not None:
        raise UsageError("--robot-radius-cells needs a grid map (--movingai); give --robot-radius-m or --robot-radius")
    try:
        return cfg.with_robot_radius(radius).validate()
    except ConfigError as e:
        raise UsageError(str(e)) from None


def _load_scene(args, robots_for_case: int | None = None):
    """(scene, case problem or None)."""
    from lhd.scenes.families import UnknownMapError, check_family
    from lhd.scenes.scene import Scene, SceneError, benchmark_scene
    from lhd.geometry.grid import GRID_LIMIT
    from lhd.scenes.user import movingai_scene, scene_from_files
    sources = [bool(args.family), bool(args.scene), bool(args.mask or args.image), bool(args.movingai)]
    if sum(sources) > 1:
        raise UsageError("give one scene: --family, --scene, --image/--mask/--goals or --movingai")
    if args.seed < 0:
        raise UsageError(f"--seed must be >= 0, got {args.seed}")
    if args.goals and not (args.mask or args.image):
        raise UsageError("--goals applies to --image/--mask (a family, scene or MovingAI map has its own)")
    if args.cell_size is not None and not args.movingai:
        raise UsageError("--cell-size applies to --movingai (a picture's metres: --extent)")
    if args.resolution is not None and (args.scene or args.mask or args.image):
        raise UsageError("--resolution applies to --family and --movingai (a picture is brought to the network's "
                         "working grid; a saved scene keeps its grid)")
    try:
        if args.scene:
            return Scene.load(args.scene), None
        extent, crop = _numbers(args.extent, "--extent", 2, float), _numbers(args.crop, "--crop", 4, int)
        if (extent or crop) and not args.image:
            raise UsageError(f"{'--extent' if extent else '--crop'} applies to --image")
        if args.mask or args.image:
            if not args.mask:                          # the image alone: only the learned field plans on it
                from lhd.scenes.picture import picture_scene
                from lhd.scenes.user import read_goals, read_image
                objects = read_goals(args.goals) if args.goals else ()
                return picture_scene(read_image(args.image), extent, crop, objects, Path(args.image).stem), None
            return scene_from_files(args.image, args.mask, args.goals, crop, extent), None
        res = (160 if args.movingai else 64) if args.resolution is None else args.resolution
        if not 16 <= res <= GRID_LIMIT:
            raise UsageError(f"--resolution must be between 16 and {GRID_LIMIT}, got {res}")
        if args.movingai:
            return movingai_scene(args.movingai, cell_size_m=1.0 if args.cell_size is None else args.cell_size,
                                  target_side=res), None
        family = args.family or "room"
        check_family(family)
        if robots_for_case is not None:
            from lhd.planning.problems import sample_case
            prob = sample_case(family, args.variant, robots_for_case, args.seed, res)
            return prob.scene, prob
        return benchmark_scene(family, args.variant, res), None
    except (UnknownMapError, SceneError) as e:
        raise UsageError(str(e)) from None


def _problem(args, cfg: PlannerConfig) -> Problem:
    import numpy as np
    from lhd.planning.interface import Problem, Task
    from lhd.scenes.instructions import instruction
    from lhd.scenes.scene import SceneError, sample_free_points
    starts = [_xy(s, "--starts") for s in args.starts] if args.starts else None
    if args.robots is not None and args.robots <= 0:
        raise UsageError(f"the number of robots must be positive, got {args.robots}")
    if args.scen and (starts is not None or args.instructions or args.goals_xy):
        raise UsageError("--scen gives the robots' starts and goals: drop --starts, --instructions and --goals-xy")
    explicit = starts is not None or args.instructions or args.goals_xy or args.scen
    n_case = None if explicit or args.scene or args.mask or args.image or args.movingai else (args.robots or 9)
    scene, case = _load_scene(args, n_case)
    if case is not None:
        return case
    rng = np.random.default_rng(args.seed)
    if args.scen:
        if not args.movingai:
            raise UsageError("--scen needs --movingai")
        from lhd.scenes.user import read_movingai_map, read_movingai_scen
        n = args.robots or 9
        try:
            s, g = read_movingai_scen(args.scen, read_movingai_map(args.movingai).shape, n)
        except SceneError as e:
            raise UsageError(str(e)) from None
        return Problem.from_goals(scene, s, g)
    if args.goals_xy:
        tasks = tuple(Task(goal=_xy(g, "--goals-xy")) for g in args.goals_xy)
    elif args.instructions:
        tasks = tuple(Task(instruction=i) for i in args.instructions)
    else:
        if not scene.objects:
            raise UsageError("this scene has no goal objects: give --instructions TEXT ... (or, with a "
                             "mask, --goals-xy X,Y ...), one per robot")
        n = args.robots or (len(starts) if starts else min(9, len(scene.objects)))
        kinds = [o.kind for o in scene.objects]
        tasks = tuple(Task(instruction=instruction(kinds[i % len(kinds)], rng)) for i in range(n))
    n = len(tasks)
    if args.robots is not None and args.robots != n and (args.instructions or args.goals_xy):
        raise UsageError(f"--robots {args.robots} but {n} instructions/goals were given")
    if starts is None and not scene.has_geometry:
        raise UsageError("planning from an image alone needs the robots' positions: give --starts X,Y ... "
                         "(one per instruction)")
    if starts is None:
        try:
            ws = scene.workspace
            starts = sample_free_points(scene.boxes, n, rng, clearance=max(0.16, 2 * cfg.robot.radius),
                                        separation=max(0.15, 1.5 * cfg.robot.safe_distance), extent=0.9,
                                        half=(ws.half_width, ws.half_height))
        except SceneError as e:
            raise UsageError(f"cannot place {n} random starts: {e}") from None
    if len(starts) != n:
        raise UsageError(f"{len(starts)} starts for {n} robots: give one --starts X,Y per instruction/goal")
    return Problem(scene, np.asarray(starts, dtype=float), tasks)


def _summary(plan) -> str:
    from lhd.evaluation.metrics import path_lengths
    rows = [f"{'robot':>5}  {'instruction':<34} {'ok':<3} {'length m':>8}  reason"]
    for r, length in zip(plan.robots, path_lengths(plan.positions(), plan.workspace.metres_per_unit)):
        rows.append(f"{r.robot:>5}  {r.instruction[:34]:<34} {'yes' if r.success else 'NO':<3} {length:8.2f}  "
                    f"{'; '.join(r.reasons)}")
    t = plan.timings
    rows.append(f"team success: {plan.success}   planning time {t['total']:.3f} s "
                f"(fields {t['fields']:.3f}, sampling {t['sampling']:.3f}, validation {t['validation']:.3f})")
    note = validation_note(plan)
    if note:
        rows.append(f"note: {note}")
    return "\n".join(rows)


def validation_note(plan) -> str:
    """What the plan's validation could not check, in words ('' when everything was checked)."""
    checked = plan.info.get("validated", ["obstacles", "goals"])
    if "obstacles" not in checked:
        return "an image only: obstacles and goals not validated (an obstacle mask and goal positions check them)"
    if "goals" not in checked:
        return "the goal positions are unknown: arrivals not validated (goal positions check them)"
    return ""


FIELDS = ("learned", "oracle")
# The learned field is the default: the shipped checkpoint meets the targets of the held-out
# benchmark (team success >= 0.95 and within 0.03 of the oracle at 3, 6 and 9 robots; README, Benchmarks).
DEFAULT_FIELD = "learned"
VIEWS_HELP = "learned field: test-time views of the image (1, 2, 4 or 8 symmetries, averaged; default 1)"


def make_provider(field: str, cfg: PlannerConfig, checkpoint: str | None = None, device: str = "auto",
                  views: int | None = None):
    """The field provider named on the command line (errors as UsageError)."""
    if field not in FIELDS:
        raise UsageError(f"unknown field {field!r}; available: {', '.join(FIELDS)}")
    if field == "oracle":
        if checkpoint or views is not None:
            raise UsageError(f"{'--checkpoint' if checkpoint else '--views'} applies to --field learned")
        from lhd.heat.oracle import OracleFieldProvider
        return OracleFieldProvider(cfg.heat, cfg.robot)
    from lhd.model.checkpoint import CheckpointError
    from lhd.planning.interface import ProblemError
    from lhd.planning.learned import LearnedFieldProvider
    from lhd.text.encoders import EncoderError
    from lhd.device import resolve_device
    try:
        kw = {} if views is None else {"views": views}
        return LearnedFieldProvider(checkpoint, device=str(resolve_device(device)), **kw)
    except (CheckpointError, EncoderError, ProblemError, ValueError) as e:
        raise UsageError(str(e)) from None


def choose_field(field: str | None, checkpoint: str | None, scene, tasks, default: str = DEFAULT_FIELD) -> str:
    """The field given, else: oracle for goal coordinates (the network follows instructions), learned
    for an image alone or with a checkpoint, `default` otherwise."""
    goals = any(t.goal is not None for t in tasks)
    if goals and not scene.has_geometry:
        raise UsageError("goal positions need the obstacles: add --mask MASK.png (an image alone is planned "
                         "from --instructions only, by the learned field)")
    if field is not None:
        return field
    if goals:
        return "oracle"
    if not scene.has_geometry or checkpoint:
        return "learned"
    return default


def provider_for(field: str, cfg: PlannerConfig, checkpoint: str | None = None, device: str = "auto",
                 views: int | None = None, providers: dict | None = None):
    """make_provider's provider, kept in (and taken from) `providers` when given: loaded once, warm after."""
    key = (field, checkpoint, device, views, cfg.heat, cfg.robot)
    if providers is not None and key in providers:
        return providers[key]
    provider = make_provider(field, cfg, checkpoint, device, views)
    if providers is not None:
        providers[key] = provider
    return provider


def plan_problem(problem: Problem, cfg: PlannerConfig, field: str | None = None, checkpoint: str | None = None,
                 device: str = "auto", views: int | None = None, seed: int = 0, providers: dict | None = None):
    """The one planning call of `lhd plan`, `lhd demo` and `lhd app`: the field as choose_field picks
    it, its provider (make_provider; kept in `providers`, when given, so that a warm one is reused),
    HeatDiffusionPlanner(provider, cfg).plan(problem, seed). Returns (plan, planner); bad input
    raises UsageError (one line)."""
    from lhd.planning.heat_planner import HeatDiffusionPlanner
    from lhd.planning.interface import ProblemError
    field = choose_field(field, checkpoint, problem.scene, problem.tasks)
    provider = provider_for(field, cfg, checkpoint, device, views, providers)
    try:
        planner = HeatDiffusionPlanner(provider, config=cfg)
        return planner.plan(problem, seed=seed), planner
    except (ProblemError, ConfigError) as e:
        raise UsageError(str(e)) from None


def _check_outputs(folder: str | None = None, files: tuple | list = ()) -> None:
    """Refuse, before any work, an output folder that is a file and an output file that is a folder
    (UsageError naming the option's path)."""
    if folder and Path(folder).exists() and not Path(folder).is_dir():
        raise UsageError(f"--out {folder} is a file, not a folder")
    for f in files:
        if f and Path(f).is_dir():
            raise UsageError(f"{f} is a folder, not a file to write")


def cmd_plan(args) -> int:
    from lhd.export import PLAN_FILES, write_plan_files
    _check_outputs(args.out, [args.csv])
    cfg = _config(args)
    problem = _problem(args, cfg)
    cfg = _scene_config(args, cfg, problem.scene)
    plan, planner = plan_problem(problem, cfg, args.field, args.checkpoint, args.device, args.views, args.seed)
    from lhd.scenes.picture import picture_note
    note = picture_note(problem.scene)
    if note:
        plan.info["picture"] = note
    deblurred = getattr(planner.provider, "last_deblur_px", 0.0)      # LearnedFieldProvider.sharpest
    if deblurred:
        plan.info["deblurred_px"] = deblurred
    kinds = ("json", "png") if args.no_gif else PLAN_FILES
    paths = write_plan_files(problem, plan, args.out, cfg.robot.radius, kinds, csv=args.csv)
    if note:
        print(note["text"])
    if deblurred:
        print(f"the picture looked blurred: the network read it deconvolved by {deblurred:g} px")
    print(_summary(plan))
    print("wrote " + ", ".join(str(p) for p in paths.values()))
    return EXIT_TEAM_FAILED if (args.strict and not plan.success) else 0


def draw_score_fields(provider, scene, task: Task, levels, path):
    """The score field of one task at `levels` (None: four spread levels) drawn to `path` (PNG), as
    `lhd fields` and the app draw it; returns the ScoreFields. Bad input raises UsageError."""
    from lhd.planning.interface import ProblemError
    from lhd.visualisation.plots import plot_fields
    try:
        f = provider.fields(scene, [task])
    except ProblemError as e:
        raise UsageError(str(e)) from None
    L = len(f.sigma)
    levels = levels or sorted({0, L // 4, L // 2, L - 1})
    if any(not 0 <= lv < L for lv in levels):
        raise UsageError(f"levels must be in 0..{L - 1}")
    blocked = f.insulated if f.insulated is not None else f.obstacles
    grounding = None
    if f.goal_logits is not None:         # a learned field: where its grounding head put the object
        k = int(f.target_of_robot[0])
        grounding = (f.goal_logits[k], f.goal_regions[k] if f.goal_regions is not None else f.goal_logits[k] > 0)
    plot_fields(scene, f.sigma, f.score[:, 0], levels, path, blocked, title=f"{task.label} ({provider.name} field)",
                grounding=grounding)
    return f


def cmd_fields(args) -> int:
    import io
    import numpy as np
    from lhd.io import atomic_write_bytes
    from lhd.planning.interface import Problem, Task
    from lhd.planning.validation import check_point_goals
    _check_outputs(files=[args.out, args.npz])
    cfg = _config(args)
    scene, _ = _load_scene(args)
    cfg = _scene_config(args, cfg, scene)
    if args.goal_xy:
        task = Task(goal=_xy(args.goal_xy, "--goal-xy"))
        check_point_goals(Problem(scene, np.zeros((1, 2)), (task,)), cfg.robot)   # in the workspace, off obstacles
    else:
        task = Task(instruction=args.instruction or "go to the apple")
    # fields draws the exact heat field unless told otherwise: its arrays (insulators, reachable cells)
    # are the oracle's
    provider = make_provider(choose_field(args.field, args.checkpoint, scene, [task], default="oracle"), cfg,
                             args.checkpoint, "auto", args.views)
    f = draw_score_fields(provider, scene, task, args.levels, args.out)
    score = f.score[:, 0]
    blocked = f.insulated if f.insulated is not None else f.obstacles
    if args.npz:
        buf = io.BytesIO()
        extra = {"reachable": f.reachable[0]} if f.reachable is not None else {"predicted_obstacles": f.obstacles}
        np.savez_compressed(buf, sigma=f.sigma, score=score, mask=scene.mask, inflated=blocked,
                            sources=f.sources[0], extent=np.array(scene.workspace.extent),
                            metres_per_unit=scene.metres_per_unit, origin_m=np.array(scene.origin_m), **extra)
        atomic_write_bytes(args.npz, buf.getvalue())
    print(f"wrote {args.out}" + (f" and {args.npz}" if args.npz else ""))
    return 0


def cmd_demo(args) -> int:
    from lhd.planning.interface import Problem
    from lhd.scenes.scene import Scene
    d = json.loads(DEMO_FILE.read_text())
    scene = Scene.from_dict(d["scene"])
    problem = Problem.from_instructions(scene, d["starts"], d["instructions"])
    plan, planner = plan_problem(problem, PlannerConfig(), args.field, args.checkpoint, "auto", args.views, seed=0)
    from lhd.export import write_plan_files
    out = Path(args.out)
    write_plan_files(problem, plan, out, planner.config.robot.radius)
    print(f"lhd demo: {problem.num_robots} robots on '{scene.name}' with instructions, {planner.provider.name} field")
    print(_summary(plan))
    print(f"files: {(out / 'plan.png').resolve()}, {(out / 'plan.gif').resolve()}, {(out / 'plan.json').resolve()}")
    return 0


def _train_config(args):
    from lhd.config import TrainConfig
    d: dict = {}
    if getattr(args, "config", None):
        try:
            d = json.loads(Path(args.config).read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise UsageError(f"cannot read training config {args.config}: {e}") from None
    cfg = TrainConfig.from_dict(d)
    if getattr(args, "seed", None) is not None:
        cfg = replace(cfg, seed=args.seed)
    if getattr(args, "init", None):
        cfg = replace(cfg, init_from=args.init)
    return cfg.validate()


def cmd_data(args) -> int:
    from lhd.training.data import DataError, generate
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    cfg = _train_config(args)
    try:
        generate(cfg, args.data_dir, workers=args.workers)
    except DataError as e:
        raise UsageError(str(e)) from None
    return 0


def cmd_train(args) -> int:
    from lhd.model.checkpoint import CheckpointError, load_checkpoint
    from lhd.training.data import DataError
    from lhd.training.loop import train
    if args.resume:
        if args.out and Path(args.out) != Path(args.resume):
            raise UsageError("--resume DIR continues in DIR; give --out only to repeat the same directory")
        try:
            cfg = load_checkpoint(args.resume).config
        except CheckpointError as e:
            raise UsageError(str(e)) from None
        if args.config:
            cfg = _train_config(args)
        out = args.resume
    else:
        if not args.out:
            raise UsageError("--out DIR is required (or --resume DIR)")
        cfg = _train_config(args)
        out = args.out
    try:
        with stop_on_sigterm():                        # a job scheduler's stop: the same as Ctrl-C
            train(cfg, out, resume=bool(args.resume), device=args.device, data_dir=args.data_dir)
    except KeyboardInterrupt:
        print(f"lhd train: interrupted; resume with: lhd train --resume {out}", file=sys.stderr)
        return 130
    except (DataError, CheckpointError, ValueError) as e:
        raise UsageError(str(e)) from None
    return 0


def _add_plan_parser(sub) -> None:
    pp = sub.add_parser("plan", help="plan trajectories for a team of robots")
    _add_scene_args(pp)
    pp.add_argument("--robots", type=int, default=None, help="number of robots (default 9 for a family or --scen; otherwise "
                                                             "the number of --starts, or min(9, the scene's objects))")
    pp.add_argument("--coordination", choices=COORDINATION_METHODS, default=None,
                    help=f"how the team is coordinated: langevin (the paper's annealed Langevin sampler with its "
                         f"barrier) or prioritised (space-time search on each robot's field; docs/coordination.md); "
                         f"default {CoordinationConfig().method}")
    pp.add_argument("--starts", nargs="+", metavar="X,Y", help="start positions in units")
    pp.add_argument("--instructions", nargs="+", metavar="TEXT",
                    help=f"one instruction per robot, naming one of the known objects: {KNOWN_OBJECTS} "
                         "(synonyms and plurals work)")
    pp.add_argument("--goals-xy", nargs="+", metavar="X,Y", help="goal positions instead of instructions")
    pp.add_argument("--scen", help="MovingAI .scen: starts and goals of the first --robots agents")
    pp.add_argument("--field", default=None, help=f"score field: learned (the network, from the image and "
                    f"instructions alone) or oracle (exact heat from the mask and goal positions); default "
                    f"{DEFAULT_FIELD}; learned for an image alone or with --checkpoint, oracle for goal coordinates")
    pp.add_argument("--checkpoint", help="network checkpoint directory for --field learned, or a packaged one's name: "
                    "minilm-64-robust (the default; camera pictures too), minilm-64 (the default until 2026-12-24), "
                    "minilm-64-noaug (trained without photometric augmentation: Table IV's w/o Aug. row), "
                    "minilm-64-object (the robust one with an object head: look-alikes in an object's colour; "
                    "use it with --views 4)")
    pp.add_argument("--device", default="auto", help="auto | cpu | cuda (the network's device)")
    pp.add_argument("--views", type=int, default=None, help=VIEWS_HELP)
    pp.add_argument("--seed", type=int, default=0)
    pp.add_argument("--out", default="lhd-plan", help="output directory")
    pp.add_argument("--strict", action="store_true", help="exit with status 3 if the team fails")
    pp.add_argument("--no-gif", action="store_true", help="skip the animation")
    pp.add_argument("--csv", metavar="FILE", help="also write the trajectories as CSV: robot,t,x,y (s, metres)")
    pp.set_defaults(func=cmd_plan)


def _add_fields_parser(sub) -> None:
    pf = sub.add_parser("fields", help="draw the score field of one instruction")
    _add_scene_args(pf)
    pf.add_argument("--instruction", help="instruction (default 'go to the apple')")
    pf.add_argument("--goal-xy", metavar="X,Y", help="a goal position instead of an instruction")
    pf.add_argument("--levels", type=int, nargs="+", help="levels to draw (default four spread levels)")
    pf.add_argument("--out", default="fields.png")
    pf.add_argument("--field", default=None, help="oracle or learned (default oracle; learned with --checkpoint "
                    "or an image alone, oracle for --goal-xy)")
    pf.add_argument("--checkpoint", help="network checkpoint for --field learned")
    pf.add_argument("--views", type=int, default=None, help=VIEWS_HELP)
    pf.add_argument("--npz", help="also save sigma, score, mask, inflated, sources, extent, "
                                         "metres_per_unit, origin_m and reachable (oracle) or predicted_obstacles "
                                         "(learned)")
    pf.set_defaults(func=cmd_fields, seed=0)


def _add_training_parsers(sub) -> None:
    pt = sub.add_parser("train", help="train the score network (denoising score matching on exact heat fields)")
    pt.add_argument("--config", help="training config JSON (lhd.config.TrainConfig; missing keys take defaults)")
    pt.add_argument("--out", help="run directory: checkpoints, history.jsonl")
    pt.add_argument("--resume", metavar="DIR", help="continue the run in DIR from its last checkpoint")
    pt.add_argument("--seed", type=int, default=None, help="overrides the config's seed")
    pt.add_argument("--init", metavar="CHECKPOINT", default=None,
                    help="start from this checkpoint's weights (fine-tuning; overrides the config's init_from)")
    pt.add_argument("--device", default="auto", help="auto | cpu | cuda")
    pt.add_argument("--data-dir", help="overrides the config's data_dir")
    pt.set_defaults(func=cmd_train)

    pg = sub.add_parser("data", help="generate (or complete) the training data set of a config")
    pg.add_argument("--config", help="training config JSON")
    pg.add_argument("--seed", type=int, default=None)
    pg.add_argument("--data-dir", help="overrides the config's data_dir")
    pg.add_argument("--workers", type=int, default=None, help="processes (default: the config's data.workers)")
    pg.set_defaults(func=cmd_data)


def _add_demo_parser(sub) -> None:
    pd = sub.add_parser("demo", help="plan for 9 robots on the shipped scene")
    pd.add_argument("--out", default="lhd-demo")
    pd.add_argument("--field", default=None, help=f"learned or oracle (default {DEFAULT_FIELD}; learned with --checkpoint)")
    pd.add_argument("--checkpoint", help="network checkpoint for --field learned")
    pd.add_argument("--views", type=int, default=None, help=VIEWS_HELP)
    pd.set_defaults(func=cmd_demo)


def cmd_app(args) -> int:
    try:
        import gradio  # noqa: F401
    except ImportError:
        raise UsageError("lhd app needs gradio: pip install 'lhd[app]' (or pip install gradio)") from None
    if not 0 < args.port < 65536:
        raise UsageError(f"--port must be in 1..65535, got {args.port}")
    import socket
    with socket.socket() as probe:                       # before loading anything: is the address free?
        try:
            probe.bind((args.host, args.port))
        except OSError as e:
            raise UsageError(f"cannot serve on {args.host}:{args.port}: {e.strerror or e}") from None
    from lhd.app.page import serve
    from lhd.app.service import AppError
    print(f"lhd app: loading the planner, then serving on http://{args.host}:{args.port} (Ctrl-C stops)", flush=True)
    try:
        serve(args.host, args.port, args.checkpoint)
    except AppError as e:                                # e.g. a --checkpoint that does not load
        raise UsageError(str(e)) from None
    except KeyboardInterrupt:
        return 0
    return 0


def _add_app_parser(sub) -> None:
    pa = sub.add_parser("app", help="the planning page in the browser (local, offline)")
    pa.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1: this machine only)")
    pa.add_argument("--port", type=int, default=7860, help="port (default 7860)")
    pa.add_argument("--checkpoint", help="network checkpoint for the learned field (default: the shipped one)")
    pa.set_defaults(func=cmd_app)


def build_parser() -> argparse.ArgumentParser:
    """The `lhd` parser: subcommands plan, fields, train, data, demo (in that order)."""
    p = argparse.ArgumentParser(prog="lhd", description="Language-conditioned heat-diffusion multi-robot planner")
    sub = p.add_subparsers(dest="command", required=True)
    _add_plan_parser(sub)
    _add_fields_parser(sub)
    _add_training_parsers(sub)
    _add_demo_parser(sub)
    _add_app_parser(sub)
    from lhd.cli.bench import add_bench_parser
    add_bench_parser(sub)
    from lhd.cli.baselines import add_baselines_parser
    add_baselines_parser(sub)
    return p


INFERENCE_COMMANDS = ("plan", "demo", "fields", "app")     # the network only infers (not train, data, bench)
ONE_SHOT_COMMANDS = ("plan", "demo", "fields")              # a process that plans once and exits
_XY_TOKEN = re.compile(r"^-\d*\.?\d+(e-?\d+)?,")


def command_settings(command: str) -> None:
    """The process settings of `command`, made before numpy and torch load (a value the user set in
    the environment stays); main() gives the collector back after the command.

    Inference commands: OpenMP threads that sleep instead of spinning while they wait (on a machine
    whose cores are busy, spinning threads made the network's first pass 1-2.4 s instead of
    0.12-0.19 s). One-shot commands (plan, demo, fields) also: one OpenBLAS thread (numpy's and
    scipy's thread pools cost 0.2 s of wall time at import on this 2-core machine under load, and
    made the oracle's fields of a 256-cell shelf 14-15 s instead of 7-8.5 s; the results are the
    same), and no cyclic collection (importing torch, scipy and matplotlib makes some 220,000
    long-lived objects, and the collector's passes over them took 0.2-0.3 s; a process that exits
    after one plan frees its garbage at exit). docs/benchmarks.md, Cold start."""
    import gc
    if command in INFERENCE_COMMANDS:
        os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
    if command in ONE_SHOT_COMMANDS:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        gc.disable()


def _run_command(args) -> int:
    """args.func(args), its bad input as one line on stderr and exit status 2."""
    from lhd.planning.interface import ProblemError     # numpy and scipy load here
    try:
        return args.func(args)
    except UsageError as e:
        print(f"lhd: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (ProblemError, ConfigError) as e:
        print(f"lhd: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as e:
        print(f"lhd: error: {e.strerror or e}: {e.filename or ''}".rstrip(": "), file=sys.stderr)
        return EXIT_BAD_INPUT


def main(argv: list[str] | None = None) -> int:
    import gc
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    # "-0.5,0.2" would read as an option to argparse; a leading space keeps it a value
    argv = [" " + a if _XY_TOKEN.match(a) else a for a in argv]
    args = parser.parse_args(argv)
    collecting = gc.isenabled()
    command_settings(args.command)
    try:
        return _run_command(args)
    finally:
        if collecting:
            gc.enable()


def _exit_without_teardown(code: int) -> None:
    """Exit with `code` as the interpreter does, less its teardown: stdout and stderr flushed, the
    atexit handlers run (logging, weakref finalizers such as temporary directories, torch's), then
    os._exit. Freeing the modules and objects of torch, scipy and matplotlib one by one took 0.1 s
    here (docs/benchmarks.md, Cold start); the operating system frees the memory at once."""
    import atexit
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):              # a closed pipe (lhd plan ... | head): nothing to add
            pass
    atexit._run_exitfuncs()
    os._exit(code)


def run() -> None:
    """The `lhd` console script: main(), then exit without the collector walking every object torch
    and matplotlib made (gc.freeze: the interpreter's teardown took 0.5-0.7 s of a 4 s plan here)
    and, when no other thread is left to wait for (lhd app's server threads), without the rest of
    the teardown."""
    code = main()
    import gc
    import threading
    gc.freeze()
    if threading.active_count() == 1:
        _exit_without_teardown(code)
    sys.exit(code)


if __name__ == "__main__":
    run()
