"""Benchmark cases: which problems each experiment plans, with which methods.

A Case names everything its row needs (experiment, method, family, variant, case index, robots,
seed) and builds its Problem deterministically, so any process, shard or machine plans the same
problem for the same key.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

from lhd.scenes.families import NUM_VARIANTS

FAMILIES = ("drop_region", "conveyor", "room", "shelf")
TABLE2_ROBOTS = (3, 6, 9)
QUICK = {"robots": (3, 6), "variants": 1, "cases": 1, "cutoff": 8.0,
         "methods": ("lhd-learned", "lhd-oracle", "eecbs", "ompl-rrtc", "ompl-prrt")}


@dataclass(frozen=True)
class Case:
    experiment: str
    method: str
    family: str
    variant: int
    case: int
    robots: int

    @property
    def key(self) -> str:
        return f"{self.experiment}|{self.method}|{self.family}|{self.variant}|{self.robots}|{self.case}"

    @property
    def seed(self) -> int:
        return self.case

    def problem(self):
        from lhd.planning.problems import sample_case
        return sample_case(self.family, self.variant, self.robots, self.case)

    def meta(self) -> dict:
        return {**asdict(self), "seed": self.seed}


def table2_cases(methods, families=FAMILIES, robots=TABLE2_ROBOTS, variants: int = NUM_VARIANTS,
                 cases: int = 10) -> list[Case]:
    """The paper's Table II: families x robots x variants x cases, every method on the same problems.
    Ordered problem by problem (all methods of one problem together), so shards stay balanced."""
    return [Case("table2", m, f, v, c, n) for f in families for n in robots for v in range(variants)
            for c in range(cases) for m in methods]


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
        problems.setdefault((c.experiment, c.family, c.variant, c.case, c.robots), []).append(c)
    return [c for k, group in enumerate(problems.values()) if k % n == i - 1 for c in group]
