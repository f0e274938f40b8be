"""A scene: obstacle primitives, occupancy mask, goal objects and the rendered image."""
from __future__ import annotations

import base64
import hashlib
import io
import json
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np
from PIL import Image

from lhd.config import METRES_PER_UNIT
from lhd.io import atomic_write_text
from lhd.scenes.families import random_boxes, variant_boxes
from lhd.geometry.clearance import BoxClearance
from lhd.geometry.distance import border_distance, distance_to_boxes
from lhd.geometry.grid import Workspace, half_extent
from lhd.scenes.geometry import Box, boxes_array, rasterise_boxes
from lhd.scenes.objects import CATALOGUE, ObjectInstance
from lhd.scenes.render import render

SCENE_FORMAT = "lhd-scene/1"


class SceneError(ValueError):
    """A scene that cannot be built or read."""


@dataclass(frozen=True, eq=False)
class Scene:
    """shape (H, W) of the grid and image; boxes in units; image (H, W, 3) uint8.

    The grid has square cells and covers [-a, a] x [-b, b] units, its longer side [-1, 1]
    (lhd.geometry.grid); `workspace` gives that rectangle and its metres (metres_per_unit,
    origin_m: where the workspace centre lies in metres; default the paper's 18 m square).
    has_geometry False: an image only (no obstacle mask known; boxes are empty). Only
    the learned field plans on it, and the plan cannot be checked against obstacles.
    """
    name: str
    shape: tuple[int, int]
    boxes: tuple[Box, ...]
    objects: tuple[ObjectInstance, ...]
    image: np.ndarray = field(repr=False)
    has_geometry: bool = True
    metres_per_unit: float = METRES_PER_UNIT
    origin_m: tuple[float, float] = (0.0, 0.0)

    @cached_property
    def workspace(self) -> Workspace:
        return Workspace.of_grid(self.shape, self.metres_per_unit, self.origin_m)

    @cached_property
    def mask(self) -> np.ndarray:
        """(H, W) bool: real obstacles (cell centre inside a box)."""
        return rasterise_boxes(self.boxes, self.shape)

    @cached_property
    def bounds(self) -> np.ndarray:
        """(B, 4) obstacle bounds (xmin, ymin, xmax, ymax)."""
        return boxes_array(self.boxes)

    @cached_property
    def fingerprint(self) -> str:
        """Hash of the geometry (resolution and obstacles), the key of cached fields."""
        h = hashlib.sha1(np.asarray(self.shape, dtype=np.int64).tobytes())
        h.update(np.round(self.bounds, 9).tobytes())
        return h.hexdigest()[:16]

    @cached_property
    def exact_clearance(self) -> BoxClearance:
        """The exact Clearance (lhd.geometry.clearance) of the scene's boxes and the border."""
        return BoxClearance(self.bounds, half_extent(self.shape))

    def clearance(self, p: np.ndarray) -> np.ndarray:
        """Distance (units) from points (..., 2) to the nearest obstacle or the workspace border."""
        return self.exact_clearance.point(p)

    def instances(self, kind: str) -> list[ObjectInstance]:
        return [o for o in self.objects if o.kind == kind]

    @property
    def kinds(self) -> list[str]:
        return sorted({o.kind for o in self.objects})

    # -- JSON ------------------------------------------------------------------------
    def to_dict(self) -> dict:
        buf = io.BytesIO()
        Image.fromarray(self.image).save(buf, format="PNG")
        return {"format": SCENE_FORMAT, "name": self.name, "height": self.shape[0], "width": self.shape[1],
                "boxes": [[b.cx, b.cy, b.w, b.h] for b in self.boxes],
                "objects": [{"kind": o.kind, "x": o.x, "y": o.y} for o in self.objects],
                "has_geometry": self.has_geometry, "metres_per_unit": self.metres_per_unit,
                "origin_m": list(self.origin_m),
                "image_png": base64.b64encode(buf.getvalue()).decode("ascii")}

    @classmethod
    def from_dict(cls, d: dict) -> "Scene":
        if not isinstance(d, dict):
            raise SceneError(f"not an lhd scene (a JSON {type(d).__name__}, expected an object)")
        if d.get("format") != SCENE_FORMAT:
            raise SceneError(f"not an lhd scene (format {d.get('format')!r}, expected {SCENE_FORMAT!r})")
        try:
            shape = (int(d["height"]), int(d["width"]))
            boxes = tuple(Box(*map(float, b)) for b in d["boxes"])
            objects = tuple(ObjectInstance(str(o["kind"]), float(o["x"]), float(o["y"])) for o in d["objects"])
            image = np.array(Image.open(io.BytesIO(base64.b64decode(d["image_png"]))).convert("RGB"))
            metres = float(d.get("metres_per_unit", METRES_PER_UNIT))
            origin = tuple(float(v) for v in d.get("origin_m", (0.0, 0.0)))
        except (KeyError, TypeError, ValueError, OSError) as e:
            raise SceneError(f"malformed scene: {e}") from e
        if image.shape[:2] != shape:
            raise SceneError(f"scene image is {image.shape[1]}x{image.shape[0]}, grid is {shape[1]}x{shape[0]}")
        if not (np.isfinite(metres) and metres > 0) or len(origin) != 2 or not np.isfinite(origin).all():
            raise SceneError("malformed scene: metres_per_unit must be a positive number and origin_m two numbers")
        return cls(str(d.get("name", "scene")), shape, boxes, objects, image, bool(d.get("has_geometry", True)),
                   metres, origin)

    def save(self, path: str | Path) -> None:
        atomic_write_text(path, json.dumps(self.to_dict()))

    @classmethod
    def load(cls, path: str | Path) -> "Scene":
        try:
            d = json.loads(Path(path).read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise SceneError(f"cannot read scene file {path}: {e}") from e
        return cls.from_dict(d)


def image_scene(image: np.ndarray, objects=(), name: str = "image") -> Scene:
    """A scene known only from its image (H, W, 3) uint8 (and optionally the goal objects)."""
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise SceneError(f"expected an RGB image (H, W, 3) uint8, got {image.shape} {image.dtype}")
    return Scene(name, image.shape[:2], (), tuple(objects), image, has_geometry=False)


def sample_free_points(boxes, n: int, rng: np.random.Generator, clearance: float = 0.16,
                       separation: float = 0.15, extent: float = 0.95, avoid: np.ndarray | None = None,
                       region=None, max_tries: int = 20000, half: tuple[float, float] | None = None) -> np.ndarray:
    """n points uniform in [-extent, extent]^2 (or, given the workspace's half extents `half` = (a, b),
    in [-extent a, extent a] x [-extent b, extent b], clear of its border by `clearance` too) with
    obstacle clearance > `clearance` and pairwise distance > `separation` (also from `avoid` points);
    region(p) -> bool filters."""
    bounds = boxes_array(boxes)
    pts: list[np.ndarray] = []
    others = np.zeros((0, 2)) if avoid is None else np.asarray(avoid, dtype=float).reshape(-1, 2)
    for _ in range(max_tries):
        if len(pts) == n:
            break
        p = rng.uniform(-extent, extent, size=2) if half is None else rng.uniform(-extent * np.array(half),
                                                                                  extent * np.array(half))
        if distance_to_boxes(p, bounds) <= clearance or (half is not None and border_distance(p, half) <= clearance):
            continue
        if region is not None and not region(p):
            continue
        allp = np.vstack([others] + [np.array(pts).reshape(-1, 2)])
        if len(allp) and np.min(np.linalg.norm(allp - p, axis=1)) <= separation:
            continue
        pts.append(p)
    if len(pts) < n:
        raise SceneError(f"could not place {n} points with clearance {clearance} and separation {separation}")
    return np.array(pts).reshape(n, 2)


def place_objects(boxes, kinds: list[str], rng: np.random.Generator, positions: np.ndarray | None = None,
                  clearance: float = 0.16) -> tuple[ObjectInstance, ...]:
    if positions is None:
        positions = sample_free_points(boxes, len(kinds), rng, clearance=clearance, separation=0.2, extent=0.9)
    return tuple(ObjectInstance(k, float(p[0]), float(p[1])) for k, p in zip(kinds, positions))


def make_scene(boxes, shape=(64, 64), objects=(), name="scene", seed=0, style="default") -> Scene:
    boxes = tuple(boxes)
    objects = tuple(objects)
    return Scene(name, tuple(shape), boxes, objects, render(boxes, objects, tuple(shape), seed=seed, style=style))


def benchmark_scene(family: str, variant: int = 0, resolution: int = 64, seed: int = 0,
                    num_objects: int = 9, style: str = "default") -> Scene:
    """Variant `variant` of `family` with `num_objects` distinct objects placed from `seed`."""
    boxes = variant_boxes(family, variant)
    rng = np.random.default_rng([seed, variant, 17])
    kinds = [k.name for k in CATALOGUE[:num_objects]]
    objs = place_objects(boxes, kinds, rng)
    return make_scene(boxes, (resolution, resolution), objs, f"{family}-{variant}", seed=seed + 1000 * variant,
                      style=style)


def random_scene(family: str, rng: np.random.Generator, resolution: int = 64, num_objects: int = 4,
                 style: str = "default") -> Scene:
    """A random layout of `family` with random object kinds (for training data)."""
    boxes = random_boxes(family, rng)
    idx = rng.choice(len(CATALOGUE), size=num_objects, replace=False)
    objs = place_objects(boxes, [CATALOGUE[i].name for i in idx], rng)
    return make_scene(boxes, (resolution, resolution), objs, f"{family}-random", seed=int(rng.integers(1 << 31)),
                      style=style)
