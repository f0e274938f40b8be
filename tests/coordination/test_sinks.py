"""Goals of the learned field: its sinks on the grounding head's regions (field_sinks)."""
from dataclasses import replace

import numpy as np

from lhd.coordination.potential import field_sinks
from lhd.fields import ScoreFields
from lhd.geometry.grid import cell_centres, cell_size

SHAPE = (64, 64)                 # the learned field's grid
SIGMA = np.array([0.05, 0.2])


def fields_with_sink_at(sink: np.ndarray, region_centre: np.ndarray, region_radius: float) -> ScoreFields:
    """One target whose smallest level is the score of a Gaussian well at `sink` (every point flows
    there), its goal region a disc of cells around region_centre."""
    p = cell_centres(SHAPE)                                            # (H, W, 2)
    score = np.stack([-(p - sink) / s ** 2 for s in SIGMA])[:, None]   # (L, 1, H, W, 2)
    region = (np.linalg.norm(p - region_centre, axis=-1) <= region_radius)[None]
    return ScoreFields(SIGMA, score, np.zeros(1, int), (np.zeros((0, 2)),), None, None,
                       obstacles=np.zeros(SHAPE, bool), goal_regions=region)


def test_a_sink_on_the_marked_region_is_the_goal():
    sink = np.array([0.31, -0.22])
    got = field_sinks(fields_with_sink_at(sink, np.array([0.3, -0.2]), 0.12), 0, False, 0.005)
    assert got.shape == (1, 2) and np.linalg.norm(got[0] - sink) < 0.01


def test_a_field_that_runs_off_its_region_into_another_objects_well_keeps_the_region():
    """Table III's crowded scenes: the learned field for the apple flows from the apple's region into a
    neighbouring cherry's well 0.14 away, a cell off the region. The cherry is not a goal; the
    apple's region is."""
    apple, cherry = np.array([-0.5, 0.5]), np.array([-0.36, 0.5])
    got = field_sinks(fields_with_sink_at(cherry, apple, 0.12), 0, False, 0.005)
    assert got.shape == (1, 2)
    assert np.linalg.norm(got[0] - apple) < cell_size(SHAPE)[0]
    assert np.linalg.norm(got[0] - cherry) > 0.12


def test_a_small_region_a_cell_off_its_object_keeps_the_sink_beside_it():
    """A grounding region of a few cells may sit a cell off its object: the sink beside it is the goal."""
    box, region_centre = np.array([-0.83, 0.2]), np.array([-0.9, 0.2])
    got = field_sinks(fields_with_sink_at(box, region_centre, 0.05), 0, False, 0.005)
    assert got.shape == (1, 2) and np.linalg.norm(got[0] - box) < 0.01


def test_an_instruction_the_goal_map_has_no_region_for_takes_the_fields_sink():
    """A held-out wording ("please park next to the grape") the grounding head marks nowhere: the
    field's own sink is the goal, not none at all (a robot without a goal stands still)."""
    grape = np.array([0.44, 0.6])
    fields = fields_with_sink_at(grape, np.array([0.0, 0.0]), -1.0)          # an empty goal map
    assert not fields.goal_regions.any()
    got = field_sinks(fields, 0, False, 0.005)
    assert got.shape == (1, 2) and np.linalg.norm(got[0] - grape) < 0.01


def test_a_sink_where_another_kinds_instruction_is_surer_goes_to_that_kind():
    """Target 0 (the mug) has sinks on two objects; the grounding head says the second is target 1's
    (the lemon, another kind): that sink is dropped for the mug. Where the rival claims every sink,
    or is no rival (the same kind), the sinks stay."""
    from lhd.coordination.prioritised import unclaimed_sinks
    p = cell_centres(SHAPE)
    mug, lemon = np.array([-0.4, 0.3]), np.array([0.2, -0.1])
    bump = lambda c: 6.0 * np.exp(-np.linalg.norm(p - c, axis=-1) ** 2 / 0.01) - 3.0   # noqa: E731
    logits = np.stack([np.maximum(bump(mug), bump(lemon) - 2.0), bump(lemon)])       # (2, H, W)
    base = fields_with_sink_at(mug, mug, 0.1)
    fields = ScoreFields(base.sigma, np.repeat(base.score, 2, axis=1), np.array([0, 1]), base.sources * 2,
                         None, None, base.obstacles, None, logits)
    sinks = np.stack([mug, lemon])
    assert np.allclose(unclaimed_sinks(fields, 0, sinks, [1]), mug[None])
    assert np.allclose(unclaimed_sinks(fields, 0, sinks[1:], [1]), lemon[None])       # all claimed: kept
    assert np.allclose(unclaimed_sinks(fields, 0, sinks, []), sinks)                  # no rival kind
    assert np.allclose(unclaimed_sinks(replace(fields, goal_logits=None), 0, sinks, [1]), sinks)


def test_the_grounding_head_doubts_a_slot_off_its_object_more_than_one_on_it():
    """slot_doubt: 1 - sigmoid(own goal logit): near 0 on the object's bump, near 1 a ring slot away on
    the side where the logit has fallen off, 0 everywhere without logits."""
    from lhd.coordination.prioritised import slot_doubt
    p = cell_centres(SHAPE)
    apple = np.array([0.3, 0.3])
    logits = (6.0 * np.exp(-np.linalg.norm(p - apple, axis=-1) ** 2 / 0.01) - 3.0)[None]      # (1, H, W)
    fields = replace(fields_with_sink_at(apple, apple, 0.1), goal_logits=logits)
    slots = np.array([apple, apple + [0.03, 0.0], apple + [0.2, 0.0]])
    doubt = slot_doubt(fields, 0, slots)
    assert doubt[0] < 0.1 and doubt[0] <= doubt[1] < doubt[2] and doubt[2] > 0.9
    assert (slot_doubt(replace(fields, goal_logits=None), 0, slots) == 0).all()


def test_a_goal_region_without_a_sink_gives_its_centroid():
    """bare_region_centres: of two grounding regions, the one holding the field's sink gives nothing;
    the other (an instance whose field has no sink) gives its centroid."""
    from lhd.coordination.potential import bare_region_centres
    p = cell_centres(SHAPE)
    held, bare = np.array([-0.5, 0.4]), np.array([0.45, -0.3])
    fields = fields_with_sink_at(held, held, 0.08)
    regions = fields.goal_regions | (np.linalg.norm(p - bare, axis=-1) <= 0.08)[None]
    got = bare_region_centres(replace(fields, goal_regions=regions), 0, held[None])
    assert got.shape == (1, 2) and np.linalg.norm(got[0] - bare) < cell_size(SHAPE)[0]
    assert bare_region_centres(replace(fields, goal_regions=regions), 0, np.stack([held, bare])).shape == (0, 2)
