"""A fixed set of reference plans, recorded before the sampler was split into stages.

    python tests/planning/reference_plans.py      # re-record (only when a change of behaviour is intended)
    python tests/planning/reference_plans.py learned   # re-record only the learned field's cases (a new checkpoint)

tests/planning/test_reference_plans.py re-plans every case and asks for the same
waypoints, success and shield count: a refactor of the sampler, the planner or the
providers must not change what a plan is.

Recorded before the sampler became stages; every case was planned identically by the staged
sampler. The learned cases were then re-recorded once, when the learned provider took its
sigmas from HeatSchedule (exp(linspace(log)) instead of numpy's geomspace: 12 of 20 levels
differ by 1 ulp); their waypoints moved by at most 6.4e-14 units, success and shield holds
were unchanged.

The learned cases also record a print of the network's fields (field_print). A CPU whose float
reductions differ (another vector unit) gives fields a few ulp apart, and the Langevin dynamics carry
that into waypoints up to 0.07 units apart (seen on an AMD EPYC with AVX-512 against the machine
that recorded them). Where the print differs, the test asks for the same success, shield holds,
passes and steps, and waypoints within WAYPOINT_TOL; where it matches, for the same plan to the
bit. The learned cases were re-recorded on 2026-12-21 on that EPYC with their prints, and again
on 2026-12-22 when the print became a digest of all the fields (a sample of 512 values had missed
a difference of 4e-7 in the waypoints) and each instruction came to be encoded alone (text
encoder CACHE_VERSION 2), from an empty embedding cache and with torch on one thread, as every test
run has (tests/conftest.py): the thread count changes the network's float order too. Re-recorded on
2026-12-24 when the default checkpoint became the sixth robust fine-tune (both cases still succeed).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

FIXTURE = Path(__file__).resolve().parent.parent / "fixtures" / "reference_plans.npz"
# (field, family, variant, robots, case): distinct goals 3/6/9, a 30-robot team (no second pass,
# retreats and shield holds; one that fails), goals as coordinates beyond the catalogue, the learned field.
CASES = (("oracle", "drop_region", 0, 3, 2), ("oracle", "conveyor", 7, 9, 3), ("oracle", "room", 3, 9, 0),
         ("oracle", "shelf", 5, 6, 1), ("oracle", "room", 1, 30, 0), ("oracle", "shelf", 2, 30, 3), ("oracle", "shelf", 8, 12, 4),
         ("learned", "room", 3, 9, 0), ("learned", "shelf", 2, 6, 4))


def planners():
    from lhd.planning.heat_planner import HeatDiffusionPlanner
    from lhd.planning.learned import LearnedFieldProvider
    from lhd.config import PlannerConfig
    langevin = PlannerConfig().with_coordination("langevin")      # the plans recorded are the sampler's
    return {"oracle": HeatDiffusionPlanner(config=langevin), "learned": HeatDiffusionPlanner(LearnedFieldProvider(), langevin)}


def plan_case(planners_, case):
    from lhd.planning.problems import sample_case
    field, family, variant, robots, c = case
    problem = sample_case(family, variant, robots, c)
    return planners_[field].plan(problem, seed=c)


WAYPOINT_TOL = 0.1     # units: where the network's fields differ in the last bits (module docstring)


def field_print(planners_, case) -> np.ndarray:
    """(32,) uint8: the SHA-256 of every score field of the case, every instruction at every level (the
    learned provider's output: equal prints, the same fields to the bit)."""
    import hashlib
    from lhd.planning.problems import sample_case
    field, family, variant, robots, c = case
    problem = sample_case(family, variant, robots, c)
    score = np.ascontiguousarray(planners_[field].provider.fields(problem.scene, problem.tasks).score)
    return np.frombuffer(hashlib.sha256(score.tobytes()).digest(), dtype=np.uint8).copy()


def record(plan) -> dict[str, np.ndarray]:
    return {"waypoints": np.stack([r.waypoints for r in plan.robots]),
            "success": np.array([r.success for r in plan.robots]),
            "shield_holds": np.array(plan.info["shield_holds"]),
            "passes": np.array(plan.info["sampling_passes"])}


def main() -> None:
    import os
    import sys
    import tempfile
    os.environ.setdefault("LHD_CACHE_DIR", tempfile.mkdtemp())                   # an empty cache, as the tests have
    import torch
    torch.set_num_threads(1)                                                      # the tests' one thread (conftest)
    only = sys.argv[1] if len(sys.argv) > 1 else None          # a field: re-record its cases, keep the others
    ps = planners()
    out = dict(np.load(FIXTURE)) if only else {}
    for k, case in enumerate(CASES):
        if only and case[0] != only:
            continue
        for name, value in record(plan_case(ps, case)).items():
            out[f"{k}/{name}"] = value
        if case[0] == "learned":
            out[f"{k}/field_print"] = field_print(ps, case)
        print(case, "success", out[f"{k}/success"].mean(), "steps", out[f"{k}/waypoints"].shape[1])
    np.savez_compressed(FIXTURE, **out)
    print("wrote", FIXTURE, FIXTURE.stat().st_size, "bytes")


if __name__ == "__main__":
    main()
