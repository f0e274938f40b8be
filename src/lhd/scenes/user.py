"""User scenes: a PNG image + PNG obstacle mask + goals JSON, and MovingAI .map/.scen files."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from lhd.scenes.geometry import grid_to_world, mask_to_boxes
from lhd.scenes.objects import KINDS, ObjectInstance
from lhd.scenes.render import render
from lhd.scenes.scene import Scene, SceneError


def read_image(path: str | Path) -> np.ndarray:
    """(H, W, 3) uint8 RGB from an image file."""
    try:
        with Image.open(path) as im:
            return np.array(im.convert("RGB"))
    except (OSError, UnidentifiedImageError) as e:
        raise SceneError(f"cannot read image {path}: {e}") from e


def read_mask(path: str | Path) -> np.ndarray:
    """(H, W) bool obstacle mask from a PNG: dark pixels (< 128) are obstacles."""
    try:
        with Image.open(path) as im:
            g = np.array(im.convert("L"))
    except (OSError, UnidentifiedImageError) as e:
        raise SceneError(f"cannot read mask {path}: {e}") from e
    return g < 128


def read_goals(path: str | Path) -> tuple[ObjectInstance, ...]:
    """Goals JSON: [{"kind": "apple", "x": 0.5, "y": -0.2}, ...] in units (or {"objects": [...]})."""
    try:
        d = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise SceneError(f"cannot read goals file {path}: {e}") from e
    items = d.get("objects", d) if isinstance(d, dict) else d
    out = []
    try:
        for o in items:
            k = str(o["kind"]).lower()
            if k not in KINDS:
                raise SceneError(f"goals file {path}: unknown object kind {k!r}; known: {', '.join(KINDS)}")
            x, y = float(o["x"]), float(o["y"])
            if not (-1 <= x <= 1 and -1 <= y <= 1):
                raise SceneError(f"goals file {path}: {k} at ({x}, {y}) is outside the workspace [-1, 1]^2")
            out.append(ObjectInstance(k, x, y))
    except (KeyError, TypeError, ValueError) as e:
        if isinstance(e, SceneError):
            raise
        raise SceneError(f"goals file {path}: each goal needs kind, x and y ({e})") from e
    return tuple(out)


def scene_from_files(image: str | Path | None, mask: str | Path, goals: str | Path | None = None) -> Scene:
    """A scene from the user's image (optional), obstacle mask and goals."""
    m = read_mask(mask)
    objects = read_goals(goals) if goals else ()
    boxes = tuple(mask_to_boxes(m))
    if image is not None:
        img = read_image(image)
        if img.shape[:2] != m.shape:
            raise SceneError(f"image {image} is {img.shape[1]}x{img.shape[0]} but mask {mask} is "
                             f"{m.shape[1]}x{m.shape[0]}; they must have the same size")
    else:
        img = render(boxes, objects, m.shape)
    return Scene(Path(mask).stem, m.shape, boxes, objects, img)


def read_movingai_map(path: str | Path) -> np.ndarray:
    """(H, W) bool obstacles of a MovingAI .map file ('.', 'G', 'S' passable; '@', 'O', 'T', 'W' not)."""
    try:
        lines = Path(path).read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise SceneError(f"cannot read map {path}: {e}") from e
    try:
        head = {}
        i = 0
        while lines[i].strip().lower() != "map":
            key, *val = lines[i].split()
            head[key.lower()] = val[0] if val else ""
            i += 1
        h, w = int(head["height"]), int(head["width"])
        rows = [r.rstrip("\n") for r in lines[i + 1:i + 1 + h]]
    except (IndexError, KeyError, ValueError) as e:
        raise SceneError(f"{path} is not a MovingAI map (needs type/height/width/map header)") from e
    if len(rows) != h or any(len(r) < w for r in rows):
        raise SceneError(f"{path}: expected {h} rows of {w} cells")
    return np.array([[c not in ".GS" for c in r[:w]] for r in rows], dtype=bool)


def movingai_scene(path: str | Path, resolution: int | None = None) -> Scene:
    """Scene of a MovingAI map; the map fills [-1, 1]^2; `resolution` sets a finer heat grid."""
    m = read_movingai_map(path)
    h, w = m.shape
    if h != w:
        pad = max(h, w)
        full = np.ones((pad, pad), dtype=bool)
        full[:h, :w] = m
        m = full
    boxes = tuple(mask_to_boxes(m))
    n = resolution or m.shape[0]
    return Scene(Path(path).stem, (n, n), boxes, (), render(boxes, (), (n, n)))


def read_movingai_scen(path: str | Path, map_shape: tuple[int, int], count: int) -> tuple[np.ndarray, np.ndarray]:
    """Starts and goals (count, 2) in units of the first `count` agents of a .scen file
    (cell centres of the map grid; columns are x, rows are y from the top)."""
    try:
        lines = Path(path).read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise SceneError(f"cannot read scenario {path}: {e}") from e
    rows = [ln.split("\t") if "\t" in ln else ln.split() for ln in lines if ln.strip() and not ln.startswith("version")]
    if len(rows) < count:
        raise SceneError(f"{path} has {len(rows)} agents, {count} requested")
    try:
        sx, sy, gx, gy = (np.array([float(r[k]) for r in rows[:count]]) for k in (4, 5, 6, 7))
    except (IndexError, ValueError) as e:
        raise SceneError(f"{path} is not a MovingAI scenario: {e}") from e
    side = max(map_shape)
    starts = grid_to_world(np.stack([sy, sx], -1), (side, side))
    goals = grid_to_world(np.stack([gy, gx], -1), (side, side))
    return starts, goals
