"""User scenes: a PNG image + PNG obstacle mask + goals JSON, and MovingAI .map/.scen files."""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from lhd.config import METRES_PER_UNIT, PlannerConfig, RobotConfig
from lhd.geometry.grid import GRID_LIMIT, grid_to_world
from lhd.scenes.geometry import mask_to_boxes
from lhd.scenes.objects import KINDS, ObjectInstance
from lhd.scenes.render import render
from lhd.scenes.scene import Scene, SceneError


def read_image(path: str | Path) -> np.ndarray:
    """(H, W, 3) uint8 RGB from an image file (any mode: lhd.scenes.picture.read_picture)."""
    from lhd.scenes.picture import read_picture
    return read_picture(path)


def read_mask(path: str | Path) -> np.ndarray:
    """(H, W) bool obstacle mask from a PNG: dark pixels (< 128) are obstacles."""
    try:
        with Image.open(path) as im:
            g = np.array(im.convert("L"))
    except (OSError, UnidentifiedImageError, Image.DecompressionBombError) as e:    # the bomb: a huge picture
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


def scene_from_files(image: str | Path | None, mask: str | Path, goals: str | Path | None = None,
                     crop: tuple[int, int, int, int] | None = None,
                     extent_m: tuple[float, float] | None = None) -> Scene:
    """A scene from the user's image (optional), obstacle mask and goals; `crop` (x0, y0, x1, y1 pixels)
    cuts both to a region of interest, `extent_m` (width, height metres of the mask) sets the metres."""
    from lhd.scenes.picture import crop_picture, extent_lengths
    m = crop_picture(read_mask(mask), crop)
    objects = read_goals(goals) if goals else ()
    boxes = tuple(mask_to_boxes(m))
    if image is not None:
        img = read_image(image)
        full = read_mask(mask).shape
        if img.shape[:2] != full:
            raise SceneError(f"image {image} is {img.shape[1]}x{img.shape[0]} but mask {mask} is "
                             f"{full[1]}x{full[0]}; they must have the same size")
        img = crop_picture(img, crop)
    else:
        img = render(boxes, objects, m.shape)
    metres = METRES_PER_UNIT
    if extent_m is not None:
        wm, hm = extent_lengths(extent_m)
        if abs(np.log((wm / hm) / (m.shape[1] / m.shape[0]))) > 0.02:
            raise SceneError(f"--extent {wm:g},{hm:g} m does not have the mask's aspect {m.shape[1]}:{m.shape[0]} "
                             "(square cells; within 2%)")
        metres = max(wm, hm) / 2
    return Scene(Path(mask).stem, m.shape, boxes, objects, img, metres_per_unit=metres)


MOVINGAI_PASSABLE, MOVINGAI_BLOCKED = ".GS", "@OTW"   # MovingAI cells: ground, swamp / out of bounds, trees, water
_MAP_HEADER = "a MovingAI map starts with the lines 'type octile', 'height H', 'width W', 'map'"


def _movingai_header(path, lines: list[str]) -> tuple[int, int, int]:
    """(height, width, index of the first map row) of a .map file's lines; blank lines and lines
    starting with '#' before 'map' are skipped, keys are case-insensitive."""
    head: dict[str, str] = {}
    for i, line in enumerate(lines):
        words = line.split()
        if not words or words[0].startswith("#"):
            continue
        key = words[0].lower()
        if key == "map" and len(words) == 1:
            break
        if len(words) == 1 and not set(words[0]) - set(MOVINGAI_PASSABLE + MOVINGAI_BLOCKED):
            raise SceneError(f"{path}: line {i + 1} is a map row but no 'map' line came before it; {_MAP_HEADER}")
        if key not in ("type", "height", "width") or len(words) != 2:
            raise SceneError(f"{path}: header line {i + 1} {line.strip()!r} is not understood; {_MAP_HEADER}")
        head[key] = words[1]
    else:
        raise SceneError(f"{path}: no 'map' line ends the header; {_MAP_HEADER}")
    missing = [k for k in ("type", "height", "width") if k not in head]
    if missing:
        raise SceneError(f"{path}: the header has no {' or '.join(repr(k) for k in missing)} line; {_MAP_HEADER}")
    size = {k: int(head[k]) if head[k].isascii() and head[k].isdigit() else 0 for k in ("height", "width")}
    bad = [k for k, v in size.items() if v < 1]
    if bad:
        raise SceneError(f"{path}: {bad[0]} must be a positive whole number, got {head[bad[0]]!r}")
    return size["height"], size["width"], i + 1


def read_movingai_map(path: str | Path) -> np.ndarray:
    """(H, W) bool obstacles of a MovingAI .map file ('.', 'G', 'S' passable; '@', 'O', 'T', 'W' not).
    Trailing white space and blank lines after the map are ignored; anything else off the format
    raises SceneError with one line naming the problem."""
    try:
        lines = Path(path).read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise SceneError(f"cannot read map {path}: {e}") from e
    h, w, first = _movingai_header(path, lines)
    rows = [r.rstrip() for r in lines[first:]]
    while rows and not rows[-1]:
        rows.pop()
    if len(rows) != h:
        raise SceneError(f"{path}: the map has {len(rows)} rows, its header says height {h}")
    for y, r in enumerate(rows):
        if len(r) != w:
            raise SceneError(f"{path}: map row {y} has {len(r)} cells, its header says width {w}")
        odd = set(r) - set(MOVINGAI_PASSABLE + MOVINGAI_BLOCKED)
        if odd:
            raise SceneError(f"{path}: map row {y} has unknown cell(s) {''.join(sorted(odd))!r}; known: "
                             f"{MOVINGAI_PASSABLE} (free), {MOVINGAI_BLOCKED} (blocked)")
    return np.array([[c not in MOVINGAI_PASSABLE for c in r] for r in rows], dtype=bool)




def movingai_cells_per_cell(map_shape: tuple[int, int], cells_per_cell: int | None = None,
                            target_side: int = 160) -> int:
    """k, the heat-grid cells per map cell: odd, so that every map cell's centre is a grid cell's centre
    (the cell a robot of radius r < cell / 2 stands on stays free, and so does every one-cell passage:
    its centre line is a chain of grid-cell centres half a cell from the walls); by default the largest
    odd k with k * max(H, W) <= target_side, but at least 3 where that fits GRID_LIMIT (with one grid
    cell per map cell the field at a junction of one-cell aisles is too coarse: measured on
    warehouse-10-20-10-2-1, a robot ran into an aisle corner and stayed there), never above GRID_LIMIT."""
    side = max(map_shape)
    if side > GRID_LIMIT:
        raise SceneError(f"the map is {map_shape[1]}x{map_shape[0]} cells, larger than the heat grid's limit of "
                         f"{GRID_LIMIT} cells a side")
    if cells_per_cell is None:
        k = min(max(3 if 3 * side <= GRID_LIMIT else 1, target_side // side), GRID_LIMIT // side)
        return k if k % 2 else k - 1
    if cells_per_cell < 1 or cells_per_cell % 2 == 0:
        raise SceneError(f"grid cells per map cell must be an odd whole number >= 1, got {cells_per_cell}")
    if cells_per_cell * side > GRID_LIMIT:
        raise SceneError(f"{cells_per_cell} grid cells per map cell make a {cells_per_cell * side}-cell grid, "
                         f"above the limit of {GRID_LIMIT}")
    return cells_per_cell


def movingai_scene(path: str | Path, cells_per_cell: int | None = None, cell_size_m: float = 1.0,
                   target_side: int = 160) -> Scene:
    """Scene of a MovingAI map as it is (any size and aspect, no padding): square cells of cell_size_m
    metres, the longer side spanning [-1, 1] units; the heat grid has k = movingai_cells_per_cell(...)
    cells per map cell. Metres: x = column * cell_size_m from the left edge, y up from the bottom edge."""
    if not (np.isfinite(cell_size_m) and cell_size_m > 0):
        raise SceneError(f"the cell size must be positive metres, got {cell_size_m}")
    m = read_movingai_map(path)
    h, w = m.shape
    k = movingai_cells_per_cell(m.shape, cells_per_cell, target_side)
    boxes = tuple(mask_to_boxes(m))
    shape = (k * h, k * w)
    return Scene(Path(path).stem, shape, boxes, (), render(boxes, (), shape),
                 metres_per_unit=max(h, w) * cell_size_m / 2, origin_m=(w * cell_size_m / 2, h * cell_size_m / 2))


def grid_map_config(cfg: PlannerConfig, map_shape: tuple[int, int], radius: float) -> PlannerConfig:
    """The planner's settings on a grid map of map_shape cells for a robot of `radius` units.

    The heat margin adapts to the map's cell c (= 2 / max(H, W) units), not the grid to the margin (a
    finer grid costs heat-solve time and would still lose a passage once r + margin reaches c / 2): the
    insulators are inflated by r + margin with margin = min(0.03, 0.6 r) as on the paper's maps, but by
    at most max(r, 0.45 c) (RobotConfig.inflation_cap), so that every one-cell passage a robot of radius
    r < c / 2 fits through keeps its centre line free (with an odd number of grid cells per map cell,
    that line is a chain of grid-cell centres). The sampler's lengths follow the cell: a step is at most 0.3 c (the
    paper maps' 0.02 when c is larger), the noise cap and the barrier gain shrink with it (the gain
    also with d_safe, so that the push at d_margin stays about one step), the step counts grow by the
    same factor, and the goal tolerance eps is at most half a cell. The drift reads the smallest
    level's field at every step (anneal_field=False: by Varadhan's formula its direction is the
    geodesic one, and the implicit solver's tail reaches the whole free space), and the pursuit floor
    acts only in its far tail (tail_pursuit). Measured on room-32-32-4 (path / 8-connected shortest
    path, median of 10 single-robot agents): the paper's annealed drift 1.51 (robots walk to each
    level's mode, which walls displace from the goal, and orbit it), with tail_pursuit 1.26, with
    both 0.99; not the paper's Algorithm 1 (the schedule then sets only the noise)."""
    c = 2.0 / max(map_shape)
    robot = replace(cfg.robot, radius=radius, inflation_cap=0.45 * c)
    sm = cfg.sampler
    scale = min(1.0, 0.3 * c / sm.max_step)
    d_safe = robot.safe_distance
    sampler = replace(sm, max_step=sm.max_step * scale, noise_cap=sm.noise_cap * scale,
                      barrier_gain=sm.barrier_gain * scale * min(1.0, d_safe / RobotConfig().safe_distance),
                      steps_per_level=int(np.ceil(sm.steps_per_level / scale)),
                      settle_steps=int(np.ceil(sm.settle_steps / scale)), goal_eps=min(sm.goal_eps, 0.5 * c),
                      tail_pursuit=True, anneal_field=False)
    coordination = replace(cfg.coordination, cell=c)          # the map's own cells
    return replace(cfg, robot=robot, sampler=sampler, coordination=coordination).validate()


def read_movingai_scen(path: str | Path, map_shape: tuple[int, int], count: int) -> tuple[np.ndarray, np.ndarray]:
    """Starts and goals (count, 2) in units of the first `count` agents of a .scen file
    (cell centres of the map grid; columns are x, rows are y from the top). Rows are
    `bucket map width height start_x start_y goal_x goal_y optimal_length` (tab- or space-separated)
    after a `version` line; blank lines and lines starting with '#' are skipped."""
    try:
        lines = Path(path).read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise SceneError(f"cannot read scenario {path}: {e}") from e
    rows = [(n + 1, ln.split("\t") if "\t" in ln else ln.split()) for n, ln in enumerate(lines)
            if ln.strip() and not ln.lstrip().startswith(("#", "version"))]
    if len(rows) < count:
        raise SceneError(f"{path} has {len(rows)} agents, {count} requested")
    h, w = map_shape
    cells = np.zeros((count, 4))
    for k, (n, r) in enumerate(rows[:count]):
        try:
            size = (int(r[2]), int(r[3]))
            cells[k] = [int(float(r[j])) for j in (4, 5, 6, 7)]
        except (IndexError, ValueError, OverflowError):
            raise SceneError(f"{path}: line {n} is not a MovingAI scenario row (bucket, map, width, height, "
                             f"start x, start y, goal x, goal y, optimal length)") from None
        if size != (w, h):
            raise SceneError(f"{path}: line {n} is for a {size[0]}x{size[1]} map, the map is {w}x{h}")
        if not (cells[k, 0::2] < w).all() or not (cells[k, 1::2] < h).all() or (cells[k] < 0).any():
            raise SceneError(f"{path}: line {n}: a start or goal cell lies outside the {w}x{h} map")
    sx, sy, gx, gy = cells.T
    starts = grid_to_world(np.stack([sy, sx], -1), map_shape)
    goals = grid_to_world(np.stack([gy, gx], -1), map_shape)
    return starts, goals
