"""The recorded reference plans (tests/planning/reference_plans.py) are planned again, unchanged."""
import numpy as np
import pytest

from tests.planning.reference_plans import CASES, FIXTURE, plan_case, planners, record


@pytest.fixture(scope="module")
def reference():
    return dict(np.load(FIXTURE))


@pytest.fixture(scope="module")
def current_planners():
    return planners()


@pytest.mark.slow
@pytest.mark.parametrize("k", range(len(CASES)), ids=["-".join(map(str, c)) for c in CASES])
def test_reference_plan_is_planned_again_identically(k, reference, current_planners):
    got = record(plan_case(current_planners, CASES[k]))
    for name, value in got.items():
        want = reference[f"{k}/{name}"]
        assert value.shape == want.shape, (name, value.shape, want.shape)
        np.testing.assert_array_equal(value, want, err_msg=f"case {CASES[k]}: {name}")
