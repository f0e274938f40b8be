"""Natural-language instructions: templates, paraphrases and parsing to an object kind."""
from __future__ import annotations

import re

import numpy as np

from lhd.scenes.objects import CATALOGUE

TEMPLATES: tuple[str, ...] = (
    "go to the {obj}",
    "head over to the {obj}",
    "move to the {obj}",
    "navigate to the {obj}",
    "drive to the {obj}",
    "reach the {obj}",
    "go find the {obj}",
    "get to the {obj}",
    "travel to the {obj}",
    "approach the {obj}",
)

# Never produced by the templates: held out to test generalisation to new wording.
HELD_OUT_PARAPHRASES: tuple[str, ...] = (
    "could you make your way over to the {obj}",
    "your destination is the {obj}",
    "please park next to the {obj}",
    "the {obj} is where you should end up",
)

# More wordings for training only (TrainConfig.instructions = "wide"): verbs of stopping and places
# beside an object, where TEMPLATES are all verbs of motion. The benchmark draws from TEMPLATES alone,
# and none of these shares a word with HELD_OUT_PARAPHRASES other than "the", "to" and the object's
# (a test checks it), so the held-out sentences stay a test of new wording.
WIDER_TEMPLATES: tuple[str, ...] = (
    "stop beside the {obj}",
    "wait by the {obj}",
    "pull in close to the {obj}",
    "come to rest near the {obj}",
    "finish at the {obj}",
    "steer towards the {obj}",
    "halt alongside the {obj}",
    "proceed to the {obj}",
    "target: the {obj}",
    "the goal for this robot: the {obj}",
)


class InstructionError(ValueError):
    """An instruction that names no known object, or several."""


def instruction(obj: str, rng: np.random.Generator | None = None, template: int | None = None) -> str:
    """An instruction for object kind `obj`, from a random (or the given) template."""
    if template is None:
        template = 0 if rng is None else int(rng.integers(len(TEMPLATES)))
    return TEMPLATES[template].format(obj=obj)


def _patterns() -> list[tuple[str, re.Pattern]]:
    out = []
    for k in CATALOGUE:
        names = sorted({k.name, *k.synonyms}, key=len, reverse=True)
        out.append((k.name, re.compile(r"\b(" + "|".join(re.escape(n) for n in names) + r")\b")))
    return out


_PATTERNS = _patterns()


def parse_instruction(text: str) -> str:
    """The object kind an instruction names ("head over to the apple" -> "apple")."""
    t = text.lower()
    found = {name for name, pat in _PATTERNS if pat.search(t)}
    if not found:
        raise InstructionError(f"instruction {text!r} names no known object "
                               f"(known: {', '.join(k.name for k in CATALOGUE)})")
    if len(found) > 1:
        raise InstructionError(f"instruction {text!r} names several objects: {', '.join(sorted(found))}")
    return found.pop()
