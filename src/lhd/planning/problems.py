"""Random benchmark cases: starts and goals sampled as in the prior work's protocol.

Uniform in [-EXTENT, EXTENT]^2 (0.9: the prior work's 0.95 would put a robot body
against the border, inside the heat margin), obstacle clearance > 0.16, starts pairwise > 0.15
apart, goals pairwise > 0.15 apart. Room maps: each robot's goal lies in a
quadrant adjacent to its start's (the SMD protocol), so it must use a door.
Goals are goal objects of distinct kinds (instructions "go to the <kind>"); past
the catalogue size, goals are given as coordinates.
"""
from __future__ import annotations

import zlib

import numpy as np

from lhd.planning.interface import Problem, Task
from lhd.scenes.families import variant_boxes, variant_params
from lhd.scenes.instructions import instruction
from lhd.scenes.objects import CATALOGUE, ObjectInstance
from lhd.scenes.scene import make_scene, sample_free_points

CLEARANCE, SEPARATION, EXTENT = 0.16, 0.15, 0.9


def _quadrant(p, centre):
    return int(p[0] > centre[0]) + 2 * int(p[1] > centre[1])


def sample_case(family: str, variant: int, num_robots: int, case: int, resolution: int = 64,
                seed: int = 0) -> Problem:
    """Case `case` of (family, variant) with `num_robots` robots; deterministic."""
    rng = np.random.default_rng([seed, zlib.crc32(family.encode()), variant, num_robots, case])
    boxes = variant_boxes(family, variant)
    starts = sample_free_points(boxes, num_robots, rng, CLEARANCE, SEPARATION, EXTENT)
    goals = []
    centre = variant_params(family, variant)[:2] if family == "room" else None
    for i in range(num_robots):
        region = None
        if centre is not None:
            qs = _quadrant(starts[i], centre)
            adjacent = {qs ^ 1, qs ^ 2}
            region = (lambda p, adj=adjacent: _quadrant(p, centre) in adj)
        g = sample_free_points(boxes, 1, rng, CLEARANCE, SEPARATION, EXTENT, avoid=np.array(goals).reshape(-1, 2),
                               region=region)
        goals.append(g[0])
    goals = np.array(goals)
    if num_robots <= len(CATALOGUE):
        kinds = [CATALOGUE[k].name for k in rng.permutation(len(CATALOGUE))[:num_robots]]
        objs = tuple(ObjectInstance(k, float(g[0]), float(g[1])) for k, g in zip(kinds, goals))
        scene = make_scene(boxes, (resolution, resolution), objs, f"{family}-{variant}", seed=case)
        tasks = tuple(Task(instruction=instruction(k, rng)) for k in kinds)
    else:
        scene = make_scene(boxes, (resolution, resolution), (), f"{family}-{variant}", seed=case)
        tasks = tuple(Task(goal=(float(g[0]), float(g[1]))) for g in goals)
    return Problem(scene, starts, tasks)
