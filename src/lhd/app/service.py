"""What the planning page does, without the page: scenes from the benchmark or an upload (checked),
robots placed by clicks, and planning through the command line's own call (lhd.cli.main.plan_problem)
with the providers loaded once and kept warm. Every bad input raises AppError (one line for the page).

Positions: the page shows the scene's image scaled to DISPLAY_SIDE pixels on its longer side;
clicks arrive in those pixels and become workspace units (`display_to_units`).
"""
from __future__ import annotations

import collections
import os
import shutil
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, UnidentifiedImageError

from lhd import config as lhd_config
from lhd.cli.main import UsageError, draw_score_fields, plan_problem, provider_for
from lhd.config import ConfigError, PlannerConfig
from lhd.export import write_plan_files
from lhd.planning.interface import Plan, Problem, ProblemError, Task
from lhd.scenes.scene import Scene, SceneError

MAX_UPLOAD_BYTES = 20 * 2 ** 20         # 20 MiB per file
MAX_UPLOAD_PIXELS = 4096 * 4096         # decoded size limit (a decompression bomb is refused unread)
UPLOAD_FORMATS = ("PNG", "JPEG")
DISPLAY_SIDE = 512                      # pixels of the clickable picture's longer side
KEPT_RESULTS = 100                      # plan directories kept on disk (the oldest removed first)
FIELDS = ("learned", "oracle")
VIEWS = lhd_config.VIEWS
# the planner's coordination methods, when it has them (lhd.config.COORDINATION_METHODS)
COORDINATIONS: tuple[str, ...] = tuple(getattr(lhd_config, "COORDINATION_METHODS", ()))


class AppError(ValueError):
    """Bad input on the page: shown as one line, the app keeps serving."""


# -- scenes ------------------------------------------------------------------------------------
def check_upload(path: str | Path, what: str = "picture") -> None:
    """Refuse a file over MAX_UPLOAD_BYTES, not a PNG/JPEG, or over MAX_UPLOAD_PIXELS, reading only
    its header (nothing is decoded here)."""
    path = Path(path)
    size = path.stat().st_size
    if size > MAX_UPLOAD_BYTES:
        raise AppError(f"the {what} is {size / 2 ** 20:.0f} MB; the limit is {MAX_UPLOAD_BYTES // 2 ** 20} MB")
    side = int(MAX_UPLOAD_PIXELS ** 0.5)
    try:
        with Image.open(path) as im:
            fmt, (w, h) = im.format, im.size
    except Image.DecompressionBombError:
        raise AppError(f"the {what} {path.name!r} has far more pixels than the limit of {side}x{side} "
                       "(a decompression bomb?)") from None
    except (UnidentifiedImageError, OSError, ValueError):
        raise AppError(f"the {what} {path.name!r} is not a PNG or JPEG image") from None
    if fmt not in UPLOAD_FORMATS:
        raise AppError(f"the {what} {path.name!r} is {fmt}; give a PNG or JPEG image")
    if w * h > MAX_UPLOAD_PIXELS:
        raise AppError(f"the {what} is {w}x{h} pixels; the limit is {side}x{side}")


def benchmark(family: str, variant: int, style: str = "default") -> Scene:
    """A shipped benchmark scene (lhd.scenes.scene.benchmark_scene)."""
    from lhd.scenes.families import UnknownMapError, check_family
    from lhd.scenes.scene import benchmark_scene
    try:
        check_family(family)
        return benchmark_scene(family, int(variant), style=style)
    except (UnknownMapError, SceneError, ValueError) as e:
        raise AppError(str(e)) from None


def uploaded(image: str | Path, mask: str | Path | None = None) -> Scene:
    """The user's picture, with its obstacle mask when given (else a picture alone: the learned field),
    read as `lhd plan --image [--mask]` reads it (lhd.scenes.picture.picture_scene, scene_from_files)."""
    from lhd.scenes.picture import picture_scene
    from lhd.scenes.user import read_image, scene_from_files
    check_upload(image, "picture")
    if mask is not None:
        check_upload(mask, "mask")
    try:
        if mask is None:
            return picture_scene(read_image(image), name=Path(image).stem)
        return scene_from_files(image, mask, None)
    except (SceneError, ValueError) as e:
        raise AppError(str(e)) from None


def fields_for(scene: Scene) -> tuple[str, ...]:
    """The fields that can plan on the scene: the oracle needs the obstacle geometry (a mask)."""
    return FIELDS if scene.has_geometry else ("learned",)


# -- the clickable picture ----------------------------------------------------------------------
def display_shape(scene: Scene) -> tuple[int, int]:
    """(height, width) pixels of the shown picture: the longer side DISPLAY_SIDE."""
    h, w = scene.shape
    k = DISPLAY_SIDE / max(h, w)
    return max(1, round(h * k)), max(1, round(w * k))


def display_to_units(scene: Scene, px: float, py: float) -> tuple[float, float]:
    """A click at pixel (px, py) of the shown picture (origin top left) -> workspace units."""
    h, w = display_shape(scene)
    xmin, xmax, ymin, ymax = scene.workspace.extent
    return xmin + (px + 0.5) / w * (xmax - xmin), ymax - (py + 0.5) / h * (ymax - ymin)


def units_to_display(scene: Scene, xy) -> np.ndarray:
    """(N, 2) workspace units -> (N, 2) pixels of the shown picture."""
    h, w = display_shape(scene)
    xmin, xmax, ymin, ymax = scene.workspace.extent
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    return np.column_stack([(xy[:, 0] - xmin) / (xmax - xmin) * w - 0.5, (ymax - xy[:, 1]) / (ymax - ymin) * h - 0.5])


def marker_pixels(scene: Scene, radius: float) -> float:
    """Radius in pixels of a robot's marker: its disc of `radius` units, at least 9 pixels."""
    return max(9.0, radius / (scene.workspace.extent[1] - scene.workspace.extent[0]) * display_shape(scene)[1])


def click(scene: Scene, starts: list, px: float, py: float, radius: float) -> list:
    """Starts after a click: a click on a marker removes that robot, elsewhere adds one there."""
    starts = [tuple(s) for s in starts]
    if starts:
        d = np.linalg.norm(units_to_display(scene, starts) - [px, py], axis=1)
        k = int(np.argmin(d))
        if d[k] <= marker_pixels(scene, radius):
            return starts[:k] + starts[k + 1:]
    return starts + [display_to_units(scene, px, py)]


def picture(scene: Scene, starts, radius: float) -> np.ndarray:
    """(H, W, 3) uint8: the scene's image at display_shape with each robot's numbered marker, in the
    colours of plan.png (lhd.visualisation.plots.robot_colours)."""
    from lhd.visualisation.plots import _bold_font, _text_colour, robot_colours
    h, w = display_shape(scene)
    im = Image.fromarray(scene.image).resize((w, h), Image.Resampling.NEAREST)
    draw = ImageDraw.Draw(im)
    rad = marker_pixels(scene, radius)
    font = _bold_font(int(1.1 * rad))
    for i, ((x, y), c) in enumerate(zip(units_to_display(scene, starts), robot_colours(len(starts)))):
        draw.ellipse((x - rad, y - rad, x + rad, y + rad), fill=tuple(int(255 * v) for v in c[:3]),
                     outline=(0, 0, 0), width=2)
        draw.text((x, y), str(i), fill=(0, 0, 0) if _text_colour(c) == "k" else (255, 255, 255), font=font,
                  anchor="mm")
    return np.asarray(im)


def parse_instructions(text: str, robots: int) -> list[str]:
    """One instruction per non-empty line, line k for robot k; as many as robots."""
    lines = [ln.strip() for ln in (text or "").splitlines() if ln.strip()]
    if robots == 0:
        raise AppError("no robots yet: click on the picture to place each robot")
    if len(lines) != robots:
        raise AppError(f"{robots} robot{'s' * (robots != 1)} but {len(lines)} instruction"
                       f"{'s' * (len(lines) != 1)}: write one line per robot (line 1 for robot 0)")
    return lines


# -- planning -------------------------------------------------------------------------------------
@dataclass
class Result:
    """One plan of one page session: its files live in `out` (removed with the next plan)."""
    problem: Problem
    plan: Plan
    out: Path
    provider: object                            # the field provider that planned it (warm, shared)
    radius: float                               # units, the robots' discs
    paths: dict = field(default_factory=dict)

    def rows(self) -> list[list]:
        """The summary table: robot, instruction, success, length (m), status, reason."""
        from lhd.evaluation.metrics import path_lengths
        lengths = path_lengths(self.plan.positions(), self.plan.workspace.metres_per_unit)
        return [[r.robot, r.instruction, "yes" if r.success else "no", round(float(m), 2),
                 "" if r.status is None else r.status.value, "; ".join(r.reasons)]
                for r, m in zip(self.plan.robots, lengths)]


ROW_HEADERS = ["robot", "instruction", "success", "length m", "status", "reason"]


class PlanningService:
    """The planner of the page: providers loaded once and kept warm (the learned network, the oracle's
    heat solves), one plan at a time (the network's caches and matplotlib are not thread-safe);
    each plan's files in its own directory under `root`."""

    def __init__(self, checkpoint: str | None = None, device: str = "auto", root: str | Path | None = None):
        self.checkpoint, self.device = checkpoint, device
        self.providers: dict = {}
        self.lock = threading.Lock()
        self.root = Path(root or tempfile.mkdtemp(prefix="lhd-app-"))
        self.root.mkdir(parents=True, exist_ok=True)
        self.kept: collections.deque[Path] = collections.deque()

    def config(self, coordination: str | None = None) -> PlannerConfig:
        cfg = PlannerConfig()
        if coordination and COORDINATIONS:
            if coordination not in COORDINATIONS:
                raise AppError(f"unknown coordination {coordination!r}; choose one of {', '.join(COORDINATIONS)}")
            cfg = cfg.with_coordination(coordination)
        return cfg

    def _provider_args(self, field_name: str, views: int) -> dict:
        learned = field_name == "learned"
        return {"checkpoint": self.checkpoint if learned else None, "device": self.device,
                "views": int(views) if learned and int(views) != 1 else None}

    def warm_up(self) -> None:
        """Load the learned network and plan the demo scene once (first-call costs paid at start)."""
        import json
        from lhd.cli.main import DEMO_FILE
        d = json.loads(DEMO_FILE.read_text())
        scene = Scene.from_dict(d["scene"])
        self.plan(scene, d["starts"][:3], d["instructions"][:3], "learned", 1, 0)

    def plan(self, scene: Scene, starts, instructions, field_name: str = "learned", views: int = 1, seed: int = 0,
             coordination: str | None = None, previous: Result | None = None) -> Result:
        """Plan with lhd.cli.main.plan_problem and write plan.json and plan.gif (the page shows the
        animation first); finish() writes plan.png and plan.csv. `previous`'s files are removed."""
        if field_name not in fields_for(scene):
            raise AppError("the oracle field needs an obstacle mask: upload one, or choose the learned field"
                           if field_name == "oracle" else f"unknown field {field_name!r}")
        if int(views) not in VIEWS:
            raise AppError(f"views must be one of {', '.join(map(str, VIEWS))}")
        if len(starts) == 0:
            raise AppError("no robots yet: click on the picture to place each robot")
        if len(instructions) != len(starts):
            raise AppError(f"{len(starts)} robots but {len(instructions)} instructions")
        cfg = self.config(coordination)
        problem = Problem(scene, np.asarray(starts, dtype=float).reshape(-1, 2),
                          tuple(Task(instruction=str(i)) for i in instructions))
        args = self._provider_args(field_name, views)
        with self.lock:
            try:
                plan, planner = plan_problem(problem, cfg, field_name, seed=int(seed), providers=self.providers,
                                             **args)
            except (UsageError, ProblemError, ConfigError) as e:
                raise AppError(str(e)) from None
            if previous is not None:
                shutil.rmtree(previous.out, ignore_errors=True)
            out = Path(tempfile.mkdtemp(dir=self.root, prefix="plan-"))
            self.kept.append(out)
            while len(self.kept) > KEPT_RESULTS:
                shutil.rmtree(self.kept.popleft(), ignore_errors=True)
            result = Result(problem, plan, out, planner.provider, cfg.robot.radius)
            result.paths = write_plan_files(problem, plan, out, cfg.robot.radius, ("json", "gif"))
        return result

    def finish(self, result: Result) -> dict:
        """Write plan.png and plan.csv beside the result's plan.json; returns all its paths."""
        with self.lock:
            result.paths.update(write_plan_files(result.problem, result.plan, result.out, result.radius, ("png",),
                                                 csv=result.out / "plan.csv"))
        return result.paths

    def field_figure(self, result: Result, robot: int, level: int) -> Path:
        """The score field of robot `robot`'s instruction at `level`, drawn as `lhd fields` draws it."""
        if not 0 <= int(robot) < result.problem.num_robots:
            raise AppError(f"robot {robot} is not in the plan (0..{result.problem.num_robots - 1})")
        with self.lock:
            path = result.out / f"field-{int(robot)}-{int(level)}.png"
            try:
                draw_score_fields(result.provider, result.problem.scene, result.problem.tasks[int(robot)], [int(level)], path)
            except UsageError as e:
                raise AppError(str(e)) from None
        return path

    def objects(self, scene: Scene) -> list[str]:
        """The objects a robot can be sent to: the scene's, else those the learned field's grounding head
        finds in the picture (a goal map with at least one cell)."""
        if scene.objects:
            return sorted(scene.kinds)
        from lhd.scenes.objects import KINDS
        kinds = list(KINDS)
        with self.lock:
            provider = provider_for("learned", PlannerConfig(), self.checkpoint, self.device, None, self.providers)
            try:
                _, _, goals = provider.predict(scene.image, [f"go to the {k}" for k in kinds])
            except ProblemError as e:
                raise AppError(str(e)) from None
        return [k for k, g in zip(kinds, goals) if g.any()]


def environment() -> None:
    """Offline: no analytics, no hub, before gradio is imported."""
    os.environ["GRADIO_ANALYTICS_ENABLED"] = "False"
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("GRADIO_TEMP_DIR", str(Path(tempfile.gettempdir()) / "lhd-app-uploads"))
