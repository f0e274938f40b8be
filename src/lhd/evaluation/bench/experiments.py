"""Benchmark cases: which problems each experiment plans, with which methods.

A Case names everything its row needs (experiment, method, family, variant, case index, robots,
seed) and builds its Problem deterministically, so any process, shard or machine plans the same
problem for the same key.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from lhd.scenes.families import NUM_VARIANTS

FAMILIES = ("drop_region", "conveyor", "room", "shelf")
TABLE2_ROBOTS = (3, 6, 9)
TABLE3_ROBOTS = (15, 20, 25, 30)
SHARED_KINDS = 9
SHIFTS = ("default", "light", "dark", "texture", "clutter")
QUICK_CUTOFF = 8.0        # seconds per case with --quick


@dataclass(frozen=True)
class Case:
    experiment: str
    method: str
    family: str
    variant: int
    case: int
    robots: int
    style: str = "default"          # the image's rendering (table4's visual shifts)

    @property
    def key(self) -> str:
        tail = "" if self.style == "default" else f"|{self.style}"
        return f"{self.experiment}|{self.method}|{self.family}|{self.variant}|{self.robots}|{self.case}{tail}"

    @property
    def seed(self) -> int:
        return self.case

    def problem(self):
        if self.experiment == "table3":
            return shared_instruction_case(self.family, self.variant, self.robots, self.case)
        if self.experiment == "table4":
            return shifted_case(self.family, self.variant, self.robots, self.style)
        if self.experiment == "reachability":
            from lhd.planning.problems import reachability_case
            return reachability_case(self.family, self.robots, self.case)
        from lhd.planning.problems import sample_case
        return sample_case(self.family, self.variant, self.robots, self.case)

    def facts(self, problem) -> dict:
        """What a row records of its problem beyond the key: for reachability, whether the apple
        nearest robot 0's start (the one every baseline is given) is the sealed one."""
        if self.experiment != "reachability":
            return {}
        from lhd.baselines.goals import true_goals
        sealed = np.asarray(problem.scene.objects[0].position)
        return {"sealed_nearest": bool(np.allclose(true_goals(problem)[0], sealed))}

    def meta(self) -> dict:
        return {**asdict(self), "seed": self.seed}

    @property
    def problem_key(self) -> tuple:
        return (self.experiment, self.family, self.variant, self.case, self.robots, self.style)


def table2_cases(methods, families=FAMILIES, robots=TABLE2_ROBOTS, variants: int = NUM_VARIANTS,
                 cases: int = 10) -> list[Case]:
    """The paper's Table II: families x robots x variants x cases, every method on the same problems.
    Ordered problem by problem (all methods of one problem together), so shards stay balanced."""
    return [Case("table2", m, f, v, c, n) for f in families for n in robots for v in range(variants)
            for c in range(cases) for m in methods]


def shared_instruction_case(family: str, variant: int, num_robots: int, case: int, kinds: int = SHARED_KINDS):
    """Table III's problem: `num_robots` robots over `kinds` shared instructions (robot i: kind i % kinds),
    each robot's goal an instance of its kind placed as the prior work places goals (so a kind has as
    many instances as robots). validate_plan's shared-goal rule judges the robots of one kind together
    (each within the packing radius R(k) of a reachable instance)."""
    import zlib
    from lhd.planning.interface import Problem, Task
    from lhd.planning.problems import CLEARANCE, EXTENT, SEPARATION
    from lhd.scenes.families import variant_boxes
    from lhd.scenes.instructions import instruction
    from lhd.scenes.objects import CATALOGUE, ObjectInstance
    from lhd.scenes.scene import make_scene, sample_free_points
    rng = np.random.default_rng([3, zlib.crc32(family.encode()), variant, num_robots, case])
    boxes = variant_boxes(family, variant)
    starts = sample_free_points(boxes, num_robots, rng, CLEARANCE, SEPARATION, EXTENT)
    goals = sample_free_points(boxes, num_robots, rng, CLEARANCE, SEPARATION, EXTENT)
    names = [CATALOGUE[k].name for k in rng.permutation(len(CATALOGUE))[:kinds]]
    texts = {k: instruction(k, rng) for k in names}
    objs = tuple(ObjectInstance(names[i % kinds], float(g[0]), float(g[1])) for i, g in enumerate(goals))
    scene = make_scene(boxes, (64, 64), objs, f"{family}-{variant}-shared{kinds}", seed=case)
    return Problem(scene, starts, tuple(Task(instruction=texts[names[i % kinds]]) for i in range(num_robots)))


def table3_cases(methods, families=FAMILIES, robots=TABLE3_ROBOTS, variants: int = NUM_VARIANTS,
                 cases: int = 10) -> list[Case]:
    """The paper's Table III: 15-30 robots over 9 shared instructions, per family."""
    return [Case("table3", m, f, v, c, n) for f in families for n in robots for v in range(variants)
            for c in range(cases) for m in methods]


def ablation_cases(methods, families=("drop_region",), robots=(6,), variants: int = NUM_VARIANTS,
                   cases: int = 10) -> list[Case]:
    """The paper's ablation (6 robots, Drop-Region) plus one row per sampler heuristic switched off."""
    return [Case("ablation", m, f, v, c, n) for f in families for n in robots for v in range(variants)
            for c in range(cases) for m in methods]


def reachability_cases(methods, families=FAMILIES, robots=TABLE2_ROBOTS, variants: int = NUM_VARIANTS,
                       cases: int = 50) -> list[Case]:
    """The paper's reachability chart: `cases` trials per team size, trial t on family t % len(families),
    variant t % 12, one of two apples sealed (lhd.planning.problems.reachability_case); `variants`
    is unused (each trial picks its own)."""
    return [Case("reachability", m, families[t % len(families)], t % NUM_VARIANTS, t, n) for n in robots
            for t in range(cases) for m in methods]


def shifted_case(family: str, layout: int, num_robots: int, style: str):
    """Table IV's problem: unseen random layout `layout` of `family` (lhd.planning.problems.unseen_case),
    its image rendered in `style` (the geometry, objects and starts unchanged)."""
    from dataclasses import replace
    from lhd.planning.interface import Problem
    from lhd.planning.problems import unseen_case
    from lhd.scenes.render import render
    base = unseen_case(family, layout, num_robots)
    sc = base.scene
    image = render(sc.boxes, sc.objects, sc.shape, seed=100_000 + layout, style=style)
    return Problem(replace(sc, image=image), base.starts, base.tasks)


def table4_cases(methods, families=FAMILIES, robots=TABLE2_ROBOTS, variants: int = 50, cases: int = 1,
                 styles=SHIFTS) -> list[Case]:
    """The paper's Table IV: `variants` unseen random layouts (layout i on family i % 4 of `families`) in
    every rendering style, at each team size; one method per checkpoint (lhd-learned@PATH)."""
    return [Case("table4", m, families[i % len(families)], i, 0, n, st) for n in robots for i in range(variants)
            for st in styles for m in methods]


def parse_shard(text: str) -> tuple[int, int]:
    """'I/N' (1 <= I <= N) -> (I, N); ValueError with the rule otherwise."""
    try:
        i, n = (int(x) for x in str(text).split("/"))
    except ValueError:
        raise ValueError(f"--shard must be I/N with whole numbers, got {text!r}") from None
    if not 1 <= i <= n:
        raise ValueError(f"--shard I/N needs 1 <= I <= N, got {text!r}")
    return i, n


def shard(cases: list[Case], i: int, n: int) -> list[Case]:
    """Slice I of N (1-based): every N-th problem starting at the I-th, all methods of a problem together."""
    problems: dict = {}
    for c in cases:
        problems.setdefault(c.problem_key, []).append(c)
    return [c for k, group in enumerate(problems.values()) if k % n == i - 1 for c in group]
