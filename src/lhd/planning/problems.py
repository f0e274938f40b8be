"""Random benchmark cases: starts and goals sampled as in the prior work's protocol.

Uniform in [-EXTENT, EXTENT]^2 (0.9: the prior work's 0.95 would put a robot body
against the border, inside the heat margin), obstacle clearance > 0.16, starts pairwise > 0.15
apart, goals pairwise > 0.15 apart. Room maps: each robot's goal lies in a
quadrant adjacent to its start's (the SMD protocol), so it must use a door.
Goals are goal objects of distinct kinds (instructions "go to the <kind>"); past
the catalogue size, goals are given as coordinates.

reachability_case: the paper's reachability test (two identical objects, one sealed in a walled
pocket), used by `lhd bench reachability` and benchmarks/learned_planner.py.
"""
from __future__ import annotations

import zlib

import numpy as np

from lhd.planning.interface import Problem, Task
from lhd.scenes.families import NUM_VARIANTS, random_boxes, variant_boxes, variant_params
from lhd.scenes.instructions import instruction
from lhd.scenes.objects import CATALOGUE, ObjectInstance
from lhd.scenes.pockets import sealed_layout
from lhd.scenes.scene import make_scene, sample_free_points

CLEARANCE, SEPARATION, EXTENT = 0.16, 0.15, 0.9


def _quadrant(p, centre):
    return int(p[0] > centre[0]) + 2 * int(p[1] > centre[1])


def sample_case(family: str, variant: int, num_robots: int, case: int, resolution: int = 64,
                seed: int = 0) -> Problem:
    """Case `case` of (family, variant) with `num_robots` robots; deterministic."""
    boxes = variant_boxes(family, variant)                     # checks family and variant
    rng = np.random.default_rng([seed, zlib.crc32(family.encode()), variant, num_robots, case])
    centre = variant_params(family, variant)[:2] if family == "room" else None
    return case_on_boxes(boxes, num_robots, rng, resolution, f"{family}-{variant}", image_seed=case,
                         room_centre=centre)


def unseen_case(family: str, layout: int, num_robots: int, resolution: int = 64, seed: int = 0) -> Problem:
    """A case on unseen random layout `layout` of `family`: the generator's character, drawn from a
    seed stream ("unseen", 2) that the training data (streams 0 and 1) never uses."""
    rng = np.random.default_rng([seed, 2, zlib.crc32(family.encode()), layout])
    boxes = random_boxes(family, rng)
    return case_on_boxes(boxes, num_robots, np.random.default_rng([seed, 2, layout, num_robots]), resolution,
                         f"{family}-unseen-{layout}", image_seed=100_000 + layout)


def case_on_boxes(boxes, num_robots: int, rng: np.random.Generator, resolution: int, name: str,
                  image_seed: int = 0, room_centre=None) -> Problem:
    """Starts and goals on given boxes as in the prior work's protocol (module docstring)."""
    starts = sample_free_points(boxes, num_robots, rng, CLEARANCE, SEPARATION, EXTENT)
    goals = []
    for i in range(num_robots):
        region = None
        if room_centre is not None:
            qs = _quadrant(starts[i], room_centre)
            adjacent = {qs ^ 1, qs ^ 2}
            region = (lambda p, adj=adjacent: _quadrant(p, room_centre) in adj)
        g = sample_free_points(boxes, 1, rng, CLEARANCE, SEPARATION, EXTENT, avoid=np.array(goals).reshape(-1, 2),
                               region=region)
        goals.append(g[0])
    goals = np.array(goals)
    if num_robots <= len(CATALOGUE):
        kinds = [CATALOGUE[k].name for k in rng.permutation(len(CATALOGUE))[:num_robots]]
        objs = tuple(ObjectInstance(k, float(g[0]), float(g[1])) for k, g in zip(kinds, goals))
        scene = make_scene(boxes, (resolution, resolution), objs, name, seed=image_seed)
        tasks = tuple(Task(instruction=instruction(k, rng)) for k in kinds)
    else:
        scene = make_scene(boxes, (resolution, resolution), (), name, seed=image_seed)
        tasks = tuple(Task(goal=(float(g[0]), float(g[1]))) for g in goals)
    return Problem(scene, starts, tasks)


def reachability_case(family: str, n: int, trial: int) -> Problem:
    """Variant trial % 12 of `family` with a pocket holding one apple (scene.objects[0]), a second
    apple outside (objects[1]), and N - 1 other objects; robot 0: 'go to the apple', the others one
    distinct object each. A draw in which a robot's start is cut off from its goal (the pocket can
    close an aisle) is drawn again: the test is whether robots choose the reachable apple, on
    problems that have one."""
    from lhd.planning.validation import connected_robots
    rng = np.random.default_rng([7, zlib.crc32(family.encode()), n, trial])
    kinds = [k.name for k in CATALOGUE if k.name != "apple"]
    for _ in range(20):
        others = [kinds[i] for i in rng.permutation(len(kinds))[: n - 1]]
        boxes, objects = sealed_layout(variant_boxes(family, trial % NUM_VARIANTS), "apple", others, rng)
        scene = make_scene(boxes, (64, 64), objects, f"{family}-{trial % NUM_VARIANTS}-pocket", seed=trial)
        goals = np.array([o.position for o in objects[1:]])
        starts = sample_free_points(boxes, n, rng, CLEARANCE, SEPARATION, EXTENT, avoid=goals,
                                    region=lambda p: np.max(np.abs(p - objects[0].position)) > 0.3)
        tasks = [Task(instruction="go to the apple")] + [Task(instruction=f"go to the {k}") for k in others]
        problem = Problem(scene, starts, tuple(tasks))
        if connected_robots(problem).all():
            return problem
    raise RuntimeError(f"no connected reachability case for {family} trial {trial} in 20 draws")
