"""The paper's four map families (Drop-Region, Conveyor, Room, Shelf) and Empty.

Each family has NUM_VARIANTS fixed benchmark variants (different obstacle sizes
and positions, geometry from the prior work's benchmark) and a seeded generator
of unlimited random layouts of the same character. Boxes are in units.
"""
from __future__ import annotations

import itertools
from typing import Callable

import numpy as np

from lhd.scenes.geometry import Box

NUM_VARIANTS = 12
FAMILIES = ("drop_region", "conveyor", "room", "shelf", "empty")


class UnknownMapError(ValueError):
    pass


# -- Drop-Region: four square boxes at (+-a, +-a) --------------------------------------
def drop_region(a: float, s: float) -> list[Box]:
    return [Box(sx * a, sy * a, s, s) for sx in (-1, 1) for sy in (-1, 1)]


_DROP = list(itertools.product((0.35, 0.4, 0.45), (0.3, 0.35, 0.4, 0.45)))


# -- Conveyor: a centre belt and two long belts above and below -------------------------
def conveyor(w0: float, y1: float, w1: float, th: float = 0.1) -> list[Box]:
    return [Box(0.0, 0.0, w0, th), Box(0.0, y1, w1, th), Box(0.0, -y1, w1, th)]


_CONVEYOR = list(itertools.product((0.7, 0.8, 0.9), (0.35, 0.4), (1.0, 1.2)))


# -- Room: a "+" of walls with one door in each arm --------------------------------------
def room(ox: float, oy: float, doors: tuple[float, float, float, float], th: float = 0.125,
         door: float = 0.28) -> list[Box]:
    """Walls crossing at (ox, oy); doors[k] = distance of the door centre from the border
    for the arms (up, down, left, right)."""
    up, down, left, right = doors
    boxes = []

    def span(lo: float, hi: float, centre: float) -> list[tuple[float, float]]:
        a, b = centre - door / 2, centre + door / 2
        return [(lo, a), (b, hi)]

    for (lo, hi) in span(oy, 1.0, 1.0 - up) + span(-1.0, oy, -1.0 + down):
        if hi > lo:
            boxes.append(Box(ox, (lo + hi) / 2, th, hi - lo))
    for (lo, hi) in span(-1.0, ox, -1.0 + left) + span(ox, 1.0, 1.0 - right):
        if hi > lo:
            boxes.append(Box((lo + hi) / 2, oy, hi - lo, th))
    return boxes


_ROOM = [(ox, oy, d) for (ox, oy) in ((0.0, 0.0), (-0.125, 0.0), (0.125, -0.125))
         for d in ((0.25, 0.25, 0.25, 0.25), (0.4, 0.25, 0.25, 0.4), (0.25, 0.4, 0.4, 0.25),
                   (0.4, 0.4, 0.4, 0.4))]


# -- Shelf: two columns of six blocks with an aisle between them -------------------------
def shelf(x1: float, x2: float, opening: str, width: float = 0.2, block: float = 0.25) -> list[Box]:
    y0 = {"bottom": -0.5, "both": -0.75, "top": -1.0}[opening]
    return [Box(x, y0 + (k + 0.5) * block, width, block) for x in (x1, x2) for k in range(6)]


_SHELF_ALL = list(itertools.product((-0.5, -0.4, -0.3), (0.3, 0.4, 0.5), ("bottom", "both", "top")))
_SHELF = [_SHELF_ALL[int(i)] for i in np.linspace(0, len(_SHELF_ALL) - 1, NUM_VARIANTS).round()]


def variant_boxes(family: str, variant: int) -> list[Box]:
    """Obstacles of benchmark variant `variant` (0..11) of `family`."""
    check_family(family)
    if not 0 <= variant < NUM_VARIANTS:                         # empty too: its variant seeds the objects
        raise UnknownMapError(f"variant must be in 0..{NUM_VARIANTS - 1}, got {variant}")
    if family == "drop_region":
        return drop_region(*_DROP[variant])
    if family == "conveyor":
        return conveyor(*_CONVEYOR[variant])
    if family == "room":
        ox, oy, d = _ROOM[variant]
        return room(ox, oy, d)
    if family == "shelf":
        return shelf(*_SHELF[variant])
    return []


def variant_params(family: str, variant: int):
    check_family(family)
    return {"drop_region": _DROP, "conveyor": _CONVEYOR, "room": _ROOM, "shelf": _SHELF}.get(
        family, [()] * NUM_VARIANTS)[variant]


_PARAM_NAMES = {"drop_region": ("a", "s"), "conveyor": ("w0", "y1", "w1"), "room": ("ox", "oy", "doors"),
                "shelf": ("x1", "x2", "opening")}


def variant_label(family: str, variant: int) -> str:
    """The fixed variant's layout parameters, named as in its generator: 'w0 0.7, y1 0.35, w1 1.2'
    (units of the [-1, 1] map); '' for a family without fixed variants (or a map that is no family)."""
    names = _PARAM_NAMES.get(family)
    if names is None:
        return ""
    return ", ".join(f"{k} {_fmt(v)}" for k, v in zip(names, variant_params(family, variant)))


def _fmt(value) -> str:
    if isinstance(value, tuple):
        return "(" + " ".join(_fmt(v) for v in value) + ")"
    return f"{value:g}" if isinstance(value, float) else str(value)


def check_family(family: str) -> None:
    if family not in FAMILIES:
        raise UnknownMapError(f"unknown map family {family!r}; choose one of: {', '.join(FAMILIES)}")


# -- random layouts -----------------------------------------------------------------------
def _random_drop(rng) -> list[Box]:
    a, s = rng.uniform(0.3, 0.5), rng.uniform(0.25, 0.45)
    boxes = [Box(sx * a + rng.normal(0, 0.03), sy * a + rng.normal(0, 0.03), s * rng.uniform(0.85, 1.15),
                 s * rng.uniform(0.85, 1.15)) for sx in (-1, 1) for sy in (-1, 1)]
    return boxes


def _random_conveyor(rng) -> list[Box]:
    th = rng.uniform(0.08, 0.14)
    y1 = rng.uniform(0.33, 0.5)
    return [Box(rng.uniform(-0.15, 0.15), rng.uniform(-0.05, 0.05), rng.uniform(0.5, 1.0), th),
            Box(rng.uniform(-0.2, 0.2), y1, rng.uniform(0.8, 1.3), th),
            Box(rng.uniform(-0.2, 0.2), -y1, rng.uniform(0.8, 1.3), th)]


def _random_room(rng) -> list[Box]:
    return room(rng.uniform(-0.25, 0.25), rng.uniform(-0.25, 0.25), tuple(rng.uniform(0.22, 0.6, size=4)),
                th=rng.uniform(0.1, 0.18), door=rng.uniform(0.27, 0.36))


def _random_shelf(rng) -> list[Box]:
    x1, x2 = rng.uniform(-0.6, -0.25), rng.uniform(0.25, 0.6)
    width, block = rng.uniform(0.15, 0.25), rng.uniform(0.2, 0.27)
    boxes = []
    for x in (x1, x2):
        y0 = {"bottom": 1.0 - 6 * block, "both": -3 * block, "top": -1.0}[rng.choice(["bottom", "both", "top"])]
        boxes += [Box(x, y0 + (k + 0.5) * block, width, block) for k in range(6)]
    return boxes


RANDOM_LAYOUTS: dict[str, Callable[[np.random.Generator], list[Box]]] = {
    "drop_region": _random_drop, "conveyor": _random_conveyor, "room": _random_room,
    "shelf": _random_shelf, "empty": lambda rng: [],
}


def random_boxes(family: str, rng: np.random.Generator) -> list[Box]:
    """A random layout with the character of `family` (for training data)."""
    check_family(family)
    return RANDOM_LAYOUTS[family](rng)
