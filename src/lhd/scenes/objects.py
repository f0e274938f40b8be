"""Goal-object catalogue: kinds, synonyms and the icon each is drawn with."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ObjectKind:
    name: str
    colour: tuple[int, int, int]     # RGB of the icon
    shape: str                       # icon shape drawn by lhd.scenes.render
    synonyms: tuple[str, ...] = ()


CATALOGUE: tuple[ObjectKind, ...] = (
    ObjectKind("apple", (220, 30, 40), "disk", ("apples", "red apple")),
    ObjectKind("banana", (245, 215, 40), "crescent", ("bananas",)),
    ObjectKind("grape", (120, 40, 160), "cluster", ("grapes",)),
    ObjectKind("orange", (250, 140, 20), "ring", ("oranges", "tangerine")),
    ObjectKind("lemon", (235, 245, 90), "diamond", ("lemons",)),
    ObjectKind("pear", (150, 200, 60), "triangle", ("pears",)),
    ObjectKind("cherry", (150, 10, 40), "pair", ("cherries",)),
    ObjectKind("watermelon", (40, 150, 60), "square", ("watermelons", "melon")),
    ObjectKind("blueberry", (40, 70, 200), "cross", ("blueberries",)),
    ObjectKind("strawberry", (240, 60, 120), "star", ("strawberries",)),
    ObjectKind("mug", (240, 240, 240), "hollow", ("cup", "mugs", "coffee mug")),
    ObjectKind("box", (140, 90, 40), "frame", ("boxes", "crate", "parcel")),
)

KINDS: dict[str, ObjectKind] = {k.name: k for k in CATALOGUE}


def kind(name: str) -> ObjectKind:
    try:
        return KINDS[name]
    except KeyError:
        raise ValueError(f"unknown object kind {name!r}; known: {', '.join(KINDS)}") from None


@dataclass(frozen=True)
class ObjectInstance:
    """One goal object in a scene: its kind and centre (x, y) in units."""
    kind: str
    x: float
    y: float

    @property
    def position(self) -> tuple[float, float]:
        return (self.x, self.y)
