"""The recorded reference plans (tests/planning/reference_plans.py) are planned again, unchanged."""
import numpy as np
import pytest

from tests.planning.reference_plans import CASES, FIXTURE, WAYPOINT_TOL, field_print, plan_case, planners, record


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
    same_fields = CASES[k][0] != "learned" or np.array_equal(field_print(current_planners, CASES[k]),
                                                              reference[f"{k}/field_print"])
    for name, value in got.items():
        want = reference[f"{k}/{name}"]
        assert value.shape == want.shape, (name, value.shape, want.shape)
        if same_fields or name != "waypoints":
            np.testing.assert_array_equal(value, want, err_msg=f"case {CASES[k]}: {name}")
        else:                # this CPU's network output differs in the last bits (reference_plans docstring)
            np.testing.assert_allclose(value, want, atol=WAYPOINT_TOL, rtol=0, err_msg=f"case {CASES[k]}: {name}")
