import numpy as np
import pytest
import torch

from lhd.geometry.clearance import GridClearance
from lhd.planning.heat_planner import HeatDiffusionPlanner
from lhd.planning.interface import Problem, ProblemError, Task
from lhd.planning.learned import LearnedFieldProvider
from lhd.scenes.geometry import Box
from lhd.scenes.scene import image_scene, make_scene, benchmark_scene
from lhd.config import PlannerConfig, HeatConfig
from lhd.scenes.objects import ObjectInstance


@pytest.fixture(scope="module")
def provider(tiny_run):
    return LearnedFieldProvider(tiny_run[1], deblur=False)        # an untrained head is unsure of every picture


def _scene(res=32):
    return make_scene([Box(0.0, 0.0, 0.2, 1.0)], (res, res),
                      [ObjectInstance("apple", 0.6, 0.2), ObjectInstance("pear", -0.6, -0.5)])


def test_fields_once_per_image_and_distinct_instruction(provider, monkeypatch):
    scene = _scene()
    calls = {"encode": 0, "decode": []}
    enc, dec = provider.model.encode, provider.model.decode
    monkeypatch.setattr(provider.model, "encode", lambda *a: calls.__setitem__("encode", calls["encode"] + 1) or enc(*a))
    monkeypatch.setattr(provider.model, "decode", lambda f, t, *a: calls["decode"].append(len(t)) or dec(f, t, *a))
    tasks = [Task(instruction="go to the apple"), Task(instruction="go to the pear"), Task(instruction="go to the apple")]
    f = provider.fields(scene, tasks)
    assert f.score.shape == (6, 2, 32, 32, 2) and list(f.target_of_robot) == [0, 1, 0]
    assert f.reachable is None and f.obstacles.shape == (32, 32) and f.obstacles.dtype == bool
    assert f.goal_logits.shape == (2, 32, 32)                   # the goal map: their strong positive part, grown
    from scipy import ndimage
    for k in range(2):
        positive = f.goal_logits[k] > 0
        assert f.goal_regions[k].any() == positive.any()
        assert not (f.goal_regions[k] & ~ndimage.binary_dilation(positive, np.ones((3, 3)))).any()
        if positive.any():
            assert f.goal_regions[k].flat[np.argmax(f.goal_logits[k])]
    assert calls == {"encode": 1, "decode": [2]}                # one batch for both instructions
    provider.fields(scene, tasks[:1])
    assert calls["encode"] == 1                                  # image features cached
    np.testing.assert_allclose(f.sources[0], [[0.6, 0.2]])      # for validation only
    # one sigma schedule: the learned levels are the oracle's (and training's) to the bit
    from lhd.heat.oracle import OracleFieldProvider
    np.testing.assert_array_equal(provider.sigma, OracleFieldProvider(provider.config.heat).schedule.sigma)
    import torch
    from lhd.training.loop import noise_levels
    np.testing.assert_array_equal(noise_levels(provider.config, torch.device("cpu")).numpy(),
                                  provider.sigma.astype(np.float32))
    with pytest.raises(ProblemError, match="needs\n?.*--field oracle"):
        provider.fields(scene, [Task(goal=(0.5, 0.5))])


def test_plan_from_an_image_alone_reports_what_was_validated(provider, monkeypatch):
    scene = _scene()
    real = provider._image_features

    def seen_right(image):                     # the 4-step model cannot see walls yet: give it the true mask
        feats, _, _ = real(image)
        return feats, scene.mask, GridClearance(scene.mask)

    monkeypatch.setattr(provider, "_image_features", seen_right)
    cfg = PlannerConfig(heat=HeatConfig(num_levels=6))
    planner = HeatDiffusionPlanner(provider, cfg)
    only = image_scene(scene.image)
    prob = Problem.from_instructions(only, [[-0.6, 0.6], [0.6, -0.6]], ["go to the apple", "go to the pear"])
    plan = planner.plan(prob, seed=0)
    assert plan.info["validated"] == ["robot pairs"] and plan.info["field"] == "learned"
    assert all(r.goal is None for r in plan.robots)
    assert set(plan.timings) >= {"fields", "sampling", "validation", "fields_network"}
    full = planner.plan(Problem.from_instructions(scene, prob.starts, ["go to the apple", "go to the pear"]), seed=0)
    assert full.info["validated"] == ["robot pairs", "obstacles", "goals"]
    with pytest.raises(ProblemError, match="oracle field needs the obstacle geometry"):
        HeatDiffusionPlanner(config=cfg).plan(prob)
    with pytest.raises(ProblemError, match="names no known object"):
        planner.plan(Problem.from_instructions(only, [[-0.6, 0.6]], ["go to the moon"]))


def test_grid_clearance_matches_the_exact_clearance_within_a_cell():
    scene = benchmark_scene("room", 3)
    gc = GridClearance(scene.mask)
    p = np.random.default_rng(0).uniform(-0.95, 0.95, (500, 2))
    err = np.maximum(gc.point(p), 0.0) - scene.clearance(p)
    assert np.abs(err).max() < 2.0 / 64 * 1.01
    a, b = p[:-1], p[1:] * 0.0 + p[:-1] + 0.02
    assert np.all(gc.segment(a, b) <= np.minimum(gc.point(a), gc.point(b)) + 1e-12)
    # a margin comes off the obstacle distance, not off the (exact) border distance
    wide = GridClearance(scene.mask, margin=0.01)
    from lhd.geometry.distance import border_distance, distance_to_boxes
    from lhd.scenes.geometry import boxes_array
    to_boxes = distance_to_boxes(p, boxes_array(scene.boxes))
    inner = to_boxes < border_distance(p) - 0.05
    np.testing.assert_allclose(wide.point(p[inner]), gc.point(p[inner]) - 0.01, atol=1e-12)
    by_border = border_distance(p) < to_boxes - 0.05         # nearer the border than any obstacle
    assert by_border.any()
    np.testing.assert_array_equal(wide.point(p[by_border]), gc.point(p[by_border]))


def test_shield_lets_a_robot_leave_an_estimated_obstacle():
    from lhd.config import RobotConfig, SamplerConfig
    from lhd.planning.sampler import LangevinSampler, annealed_langevin
    mask = np.zeros((32, 32), dtype=bool)
    mask[14:18, 14:18] = True                                 # a small estimated block around the origin
    gc = GridClearance(mask)
    score = np.zeros((2, 1, 32, 32, 2))
    score[..., 0] = 50.0                                     # field pushes +x, out of the block
    sampler = LangevinSampler(score, np.array([0.1, 0.2]), np.array([0]), SamplerConfig(settle_steps=0, steps_per_level=8),
                              RobotConfig(), gc)
    res = annealed_langevin(sampler, np.array([[0.0, 0.0]]), np.random.default_rng(0))
    assert res.states[-1, 0, 0] > 0.2


def test_views_average_the_field_mapped_back_from_the_turned_image(tiny_run):
    """views=2: the mean of the prediction on the image and the prediction on the image turned by
    180 degrees, mapped back (flipped grids, negated vectors). A wrong map back would not match."""
    from lhd.scenes.geometry import symmetry
    one, two = LearnedFieldProvider(tiny_run[1], deblur=False), LearnedFieldProvider(tiny_run[1], views=2, deblur=False)
    image, texts = _scene().image, ["go to the apple", "go to the pear"]
    f1, _, _ = one.predict(image, texts)
    f_turned, _, _ = one.predict(symmetry(3, image, np.zeros((32, 32)), np.zeros((0, 1, 32, 32, 2)),
                                          np.zeros((32, 32)))[0], texts)
    back = -f_turned[:, :, ::-1, ::-1, :]                       # 180 degrees: both axes, both components
    f2, _, goals = two.predict(image, texts)
    np.testing.assert_allclose(f2, 0.5 * (f1 + back), rtol=1e-5, atol=1e-6)
    assert goals.shape == (2, 32, 32) and goals.dtype == bool
    assert not np.allclose(f1, back, atol=1e-3)                 # the tiny model is not symmetric by itself
    with pytest.raises(ProblemError, match="views must be 1, 2, 4 or 8"):
        LearnedFieldProvider(tiny_run[1], views=3)


def test_the_grounding_head_alone_gives_predicts_goal_map_and_logits(tiny_run):
    """ground(): the goal map and logits of predict_with_logits without the field decoded, with views
    and on a grid of another shape and aspect (a baseline's goal extraction)."""
    from lhd.scenes.picture import resample_image
    image, texts = _scene().image, ["go to the apple", "go to the pear", "go to the apple"]
    for views, shape in ((1, None), (4, (48, 40))):
        provider = LearnedFieldProvider(tiny_run[1], views=views, deblur=False)
        picture = image if shape is None else resample_image(image, shape)
        f, _, goals, logits = provider.predict_with_logits(picture, texts, shape)
        goals_only, logits_only = provider.ground(picture, texts, shape)
        np.testing.assert_array_equal(goals_only, goals)
        np.testing.assert_allclose(logits_only, logits, rtol=1e-6, atol=1e-6)
        assert f is not None and provider.predict_with_logits(image, texts, field=False)[0] is None


def test_the_network_reads_the_picture_with_its_light_flattened_unless_told_not_to(tiny_run):
    """flat_field (the default): the working-grid image has a lamp spot divided out before the encoder;
    flat_field=False reads it as it is. A tiny model's fields follow what it was given."""
    from lhd.geometry.grid import cell_centres
    from lhd.scenes.picture import flat_field, working_image
    sc = _scene()
    c = cell_centres(sc.shape)
    lamp = 0.45 + 0.9 * np.exp(-((c[..., 0] - 0.3) ** 2 + (c[..., 1] + 0.2) ** 2) / (2 * 0.35 ** 2))
    spotted = np.clip(sc.image * lamp[..., None], 0, 255).astype(np.uint8)
    flat = LearnedFieldProvider(tiny_run[1], deblur=False)             # (deblurring: test_shipped)
    raw = LearnedFieldProvider(tiny_run[1], flat_field=False, deblur=False)
    net = working_image(spotted, sc.shape, flat.working_side)
    assert np.array_equal(flat.network_image(spotted, sc.shape), flat_field(net))
    assert np.array_equal(raw.network_image(spotted, sc.shape), net)
    assert not np.array_equal(flat_field(net), net)
    texts = ["go to the apple"]
    assert not np.allclose(flat.predict(spotted, texts)[0], raw.predict(spotted, texts)[0])
    assert "flat_field=off" in raw.tag and "flat_field" not in flat.tag


def test_deblurring_reads_the_image_or_one_deconvolution_of_it_and_encodes_each_once(tiny_run, monkeypatch):
    """sharpest: the network reads the image as it is or its Richardson-Lucy deconvolution by one of
    DEBLUR_SIGMAS, whichever its obstacle head is most certain of (beyond DEBLUR_MARGIN); each candidate is
    encoded once, and the fields' own pass reuses the chosen one's features."""
    from lhd.planning.learned import DEBLUR_MARGIN, DEBLUR_SIGMAS, obstacle_entropy
    from lhd.scenes.picture import richardson_lucy
    provider = LearnedFieldProvider(tiny_run[1])
    image = _scene().image
    calls = []
    enc = provider.model.encode
    monkeypatch.setattr(provider.model, "encode", lambda *a: calls.append(1) or enc(*a))
    provider.fields(_scene(), [Task(instruction="go to the apple")])
    entropies = {s: obstacle_entropy(provider._obstacle_logits(richardson_lucy(image, s))) for s in (0.0, *DEBLUR_SIGMAS)}
    assert len(calls) == 1 + len(DEBLUR_SIGMAS)               # an untrained head is unsure: every candidate tried
    chosen = provider.last_deblur_px
    best = min(DEBLUR_SIGMAS, key=entropies.get)
    assert chosen == (best if entropies[best] < DEBLUR_MARGIN * entropies[0.0] else 0.0), (entropies, chosen)
    assert np.array_equal(provider.network_image(image, image.shape[:2]), richardson_lucy(image, chosen))
    assert obstacle_entropy(torch.full((4, 4), 30.0)) < 1e-9 and abs(obstacle_entropy(torch.zeros(4, 4)) - np.log(2)) < 1e-6


def test_strong_regions_drop_what_the_grounding_head_marks_weakly():
    """Per instruction, a region whose peak goal logit is under the floor's share of the strongest
    region's is dropped; equal instances are both kept; floor 0 keeps every region."""
    from lhd.planning.learned import strong_regions
    logits = np.full((3, 12, 12), -3.0)
    logits[0, 1:3, 1:3], logits[0, 8:10, 8:10] = 4.0, 1.0          # an instance and a weak look-alike
    logits[1, 1:3, 1:3], logits[1, 8:10, 8:10] = 3.0, 2.5          # two instances
    logits[2, 5:7, 5:7] = 0.2                                      # one weak region: the only one, kept
    out = strong_regions(logits, 0.5)
    assert out[0, 1, 1] and not out[0, 8, 8] and out[0].sum() == 4
    assert out[1].sum() == 8 and out[2].sum() == 4
    np.testing.assert_array_equal(strong_regions(logits, 0.0), logits > 0)
    with pytest.raises(ProblemError, match="region_floor"):
        LearnedFieldProvider(region_floor=1.5)


def test_cautious_obstacles_add_only_unsure_cells_beside_a_predicted_obstacle():
    """Hysteresis, one step: a cell over the weak logit joins the map only when 4-adjacent to a cell
    over 0; an unsure cell alone, one beside a wall only diagonally, one under the weak logit stay free."""
    from lhd.planning.learned import cautious_obstacles
    logits = np.full((8, 8), -6.0)
    logits[3:5, 3:5] = 5.0                        # a predicted wall
    logits[3, 5] = logits[2, 3] = -0.5            # unsure edge cells beside it: joined
    logits[4, 2] = -1.5                           # beside it, but under the weak logit: free
    logits[2, 2] = -0.3                           # touches it only at a corner: free
    logits[7, 7] = -0.2                           # unsure, far from any wall: free
    mask = cautious_obstacles(logits, -1.0)
    expected = logits > 0
    expected[3, 5] = expected[2, 3] = True
    np.testing.assert_array_equal(mask, expected)
    np.testing.assert_array_equal(cautious_obstacles(logits, 0.0), logits > 0)
    with pytest.raises(ProblemError, match="obstacle_weak"):
        LearnedFieldProvider(obstacle_weak=0.5)


def test_cells_the_cautious_map_adds_are_taken_whole_on_a_finer_scene_grid(tiny_run):
    """On a scene grid twice the working grid, each cell cautious_obstacles added on the working grid
    covers its 2 x 2 block; the cells the head reads over 0 are resampled from its logits as before."""
    from lhd.planning.learned import image_key, resample_grid
    provider = LearnedFieldProvider(tiny_run[1], deblur=False, obstacle_weak=-50.0)   # an untrained head: many unsure cells
    image = _scene(32).image
    net = provider.network_image(image, (64, 64))
    mask, _ = provider._grid_obstacles(net, (64, 64))
    coarse = provider._image_features(net)[1]
    logits = provider._images[image_key(net)][3].float()
    added = coarse & ~(logits > 0).numpy()
    assert added.sum() > 10
    rows, cols = np.nonzero(added)
    for dr in (0, 1):
        for dc in (0, 1):
            assert mask[2 * rows + dr, 2 * cols + dc].all()
    strong = (resample_grid(logits[None, None], (64, 64))[0, 0] > 0).numpy()
    elsewhere = ~np.kron(added, np.ones((2, 2), dtype=bool))
    np.testing.assert_array_equal(mask & elsewhere, strong & elsewhere)
    again, clearance = provider._grid_obstacles(net, (64, 64))            # once per image and grid
    assert again is mask and provider._grid_obstacles(net, (64, 64))[1] is clearance
