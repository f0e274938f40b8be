"""Sealed pockets: a closed ring of walls around one instance of an object (the paper's
reachability test, and training examples where one of two identical objects is unreachable)."""
from __future__ import annotations

import numpy as np

from lhd.scenes.geometry import Box
from lhd.scenes.objects import ObjectInstance
from lhd.scenes.scene import place_objects, sample_free_points

POCKET_HALF = (0.17, 0.22)       # half side of the ring's outer square (units)
POCKET_WALL = (0.05, 0.07)       # wall thickness (units); half - wall > inflation keeps the inside free


def pocket_walls(centre, half: float, wall: float) -> list[Box]:
    """Four boxes forming a closed square ring, outer half side `half`, around `centre` (units)."""
    cx, cy = map(float, centre)
    side = 2 * half
    return [Box(cx, cy + half - wall / 2, side, wall), Box(cx, cy - half + wall / 2, side, wall),
            Box(cx - half + wall / 2, cy, wall, side - 2 * wall), Box(cx + half - wall / 2, cy, wall, side - 2 * wall)]


def outside_pocket(centre, half: float, margin: float = 0.06):
    """Predicate on points (2,): outside the ring's outer square grown by `margin`."""
    c = np.asarray(centre, dtype=float)
    return lambda p: bool(np.max(np.abs(np.asarray(p) - c)) > half + margin)


def sealed_layout(boxes, sealed_kind: str, other_kinds: list[str], rng: np.random.Generator,
                  extent: float = 0.8) -> tuple[list[Box], tuple[ObjectInstance, ...]]:
    """Boxes + a walled pocket with one `sealed_kind` inside it, and `sealed_kind` once more plus
    `other_kinds` placed outside the pocket. Returns (boxes with the ring, objects)."""
    half = float(rng.uniform(*POCKET_HALF))
    wall = float(rng.uniform(*POCKET_WALL))
    centre = sample_free_points(boxes, 1, rng, clearance=half * 1.45, separation=0.0, extent=extent)[0]
    ring = list(boxes) + pocket_walls(centre, half, wall)
    kinds = [sealed_kind] + list(other_kinds)
    pts = sample_free_points(ring, len(kinds), rng, clearance=0.16, separation=0.2, extent=0.9,
                             region=outside_pocket(centre, half))
    inside = ObjectInstance(sealed_kind, float(centre[0]), float(centre[1]))
    return ring, (inside,) + place_objects(ring, kinds, rng, positions=pts)
