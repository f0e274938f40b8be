import json

import numpy as np
import pytest

from PIL import Image

from lhd.scenes.families import FAMILIES, NUM_VARIANTS, UnknownMapError, random_boxes, variant_boxes
from lhd.geometry.distance import distance_to_boxes, segment_box_distance, segment_distance_to_boxes
from lhd.geometry.grid import cell_centres, grid_to_world, world_to_grid
from lhd.scenes.geometry import Box, boxes_array, mask_to_boxes, rasterise_boxes
from lhd.scenes.instructions import (HELD_OUT_PARAPHRASES, TEMPLATES, WIDER_TEMPLATES, InstructionError, instruction,
                                     parse_instruction)
from lhd.scenes.objects import CATALOGUE
from lhd.scenes.render import STYLES, render
from lhd.scenes.scene import Scene, SceneError, benchmark_scene, random_scene
from lhd.scenes.user import scene_from_files



def test_grid_orientation_row0_is_top_col0_is_left():
    c = cell_centres((4, 8))
    assert c[0, 0, 0] < c[0, -1, 0]          # x grows with the column
    assert c[0, 0, 1] > c[-1, 0, 1]          # y shrinks with the row
    assert c[0, 0] == pytest.approx([-1 + 0.125, 0.5 - 0.125])   # square cells: a 4 x 8 grid is [-1, 1] x [-0.5, 0.5]
    assert c[:, 0, 1] == pytest.approx([0.375, 0.125, -0.125, -0.375])
    p = np.array([[0.3, -0.7], [-0.99, 0.99]])
    np.testing.assert_allclose(grid_to_world(world_to_grid(p, (16, 32)), (16, 32)), p)


def test_box_distance_and_rasterisation():
    b = boxes_array([Box(0, 0, 0.4, 0.2)])
    assert distance_to_boxes(np.array([0.5, 0.0]), b) == pytest.approx(0.3)
    assert distance_to_boxes(np.array([0.5, 0.4]), b) == pytest.approx(np.hypot(0.3, 0.3))
    assert distance_to_boxes(np.array([0.0, 0.0]), b) == 0
    m = rasterise_boxes([Box(0, 0, 0.5, 0.5)], (8, 8))
    assert m.sum() == 4 and m[3:5, 3:5].all()


def test_segment_box_distance_is_exact():
    rng = np.random.default_rng(0)
    bounds = boxes_array([Box(0.1, -0.2, 0.3, 0.4), Box(-0.5, 0.5, 0.2, 0.2)])
    p0 = rng.uniform(-1, 1, (200, 2))
    p1 = p0 + rng.normal(0, 0.3, (200, 2))
    exact = segment_distance_to_boxes(p0, p1, bounds)
    t = np.linspace(0, 1, 2001)[:, None, None]
    dense = distance_to_boxes(p0[None] + t * (p1 - p0)[None], bounds).min(axis=0)
    np.testing.assert_allclose(exact, dense, atol=2e-3)
    assert np.all(exact <= dense + 1e-12)


def test_the_plain_python_segment_box_distance_matches_the_vectorised_one():
    """segment_box_distance (one segment, one box, floats) against segment_distance_to_boxes on random
    segments, segments of zero length and segments along a box's edge lines (the parallel cases)."""
    rng = np.random.default_rng(5)
    box = (0.1, -0.2, 0.3, 0.4)
    p0 = rng.uniform(-0.6, 0.8, (300, 2))
    p1 = p0 + rng.normal(0, 0.3, (300, 2))
    p1[:20] = p0[:20]                                              # points
    p1[20:40, 0] = p0[20:40, 0] = rng.choice([0.1, 0.3, 0.35], 20)  # vertical, on or beside the edges
    p1[40:60, 1] = p0[40:60, 1] = rng.choice([-0.2, 0.4, -0.25], 20)
    vectorised = segment_distance_to_boxes(p0, p1, np.array([box]))
    plain = [segment_box_distance(*a, *b, box) for a, b in zip(p0.tolist(), p1.tolist())]
    np.testing.assert_allclose(plain, vectorised, atol=1e-12)
    assert (vectorised == 0).sum() > 30 and (vectorised > 0).sum() > 150


def test_segment_distance_among_many_boxes_is_exact_one_short_segment_at_a_time():
    """A grid map's cells as boxes (the boxes near the segment alone take the full computation)."""
    rng = np.random.default_rng(2)
    cells = np.argwhere(rng.random((32, 32)) < 0.2)
    bounds = np.concatenate([cells * 0.0625 - 1, cells * 0.0625 - 1 + 0.0625], axis=1)
    t = np.linspace(0, 1, 2001)[:, None]
    for _ in range(50):
        p0 = rng.uniform(-1, 1, 2)
        p1 = p0 + rng.normal(0, 0.15, 2)
        exact = segment_distance_to_boxes(p0[None], p1[None], bounds)[0]
        dense = distance_to_boxes(p0 + t * (p1 - p0), bounds).min()
        assert dense - 2e-3 <= exact <= dense + 1e-12


def test_mask_to_boxes_reproduces_the_mask():
    rng = np.random.default_rng(1)
    m = rng.random((20, 20)) < 0.3
    assert np.array_equal(rasterise_boxes(mask_to_boxes(m), m.shape), m)


@pytest.mark.parametrize("family", [f for f in FAMILIES if f != "empty"])
def test_families_have_twelve_distinct_variants(family):
    masks = [rasterise_boxes(variant_boxes(family, v), (64, 64)) for v in range(NUM_VARIANTS)]
    assert len({m.tobytes() for m in masks}) == NUM_VARIANTS
    assert all(0.02 < m.mean() < 0.4 for m in masks)
    with pytest.raises(UnknownMapError):
        variant_boxes(family, NUM_VARIANTS)


def test_family_geometry_follows_the_benchmark():
    drop = variant_boxes("drop_region", 5)           # (a, s) = (0.4, 0.35)
    assert sorted((b.cx, b.cy) for b in drop) == sorted((x, y) for x in (-0.4, 0.4) for y in (-0.4, 0.4))
    conv = variant_boxes("conveyor", 0)
    assert [(b.cy, b.h) for b in conv] == [(0.0, 0.1), (0.35, 0.1), (-0.35, 0.1)]
    assert len(variant_boxes("shelf", 0)) == 12


def test_random_layouts_are_seeded():
    a = random_boxes("room", np.random.default_rng(3))
    b = random_boxes("room", np.random.default_rng(3))
    c = random_boxes("room", np.random.default_rng(4))
    assert a == b and a != c
    with pytest.raises(UnknownMapError, match="unknown map family"):
        random_boxes("castle", np.random.default_rng(0))


def test_catalogue_and_instructions():
    assert len(CATALOGUE) >= 9
    icons = {(k.shape, k.colour) for k in CATALOGUE}
    assert len(icons) == len(CATALOGUE)
    for k in CATALOGUE:
        for t in range(len(TEMPLATES)):
            assert parse_instruction(instruction(k.name, template=t)) == k.name
        for p in HELD_OUT_PARAPHRASES:
            assert parse_instruction(p.format(obj=k.name)) == k.name
    assert parse_instruction("Head over to the APPLES please") == "apple"
    with pytest.raises(InstructionError, match="names no known object"):
        parse_instruction("go to the spaceship")
    with pytest.raises(InstructionError, match="several"):
        parse_instruction("go to the apple or the pear")
    assert not set(HELD_OUT_PARAPHRASES) & set(TEMPLATES)


def test_rendered_image_shows_objects_and_obstacles():
    scene = benchmark_scene("room", 2)
    img = scene.image
    assert img.shape == (64, 64, 3) and img.dtype == np.uint8
    floor = img[~scene.mask].reshape(-1, 3).mean(0)
    wall = img[scene.mask].reshape(-1, 3).mean(0)
    assert np.abs(floor - wall).sum() > 100
    for obj in scene.objects:
        r, c = np.round(world_to_grid(np.array(obj.position), scene.shape)).astype(int)
        colour = next(k.colour for k in CATALOGUE if k.name == obj.kind)
        window = img[r - 2:r + 3, c - 2:c + 3].reshape(-1, 3).astype(int)
        assert (np.abs(window - colour).sum(axis=1) < 30).sum() >= 3, obj.kind
    styles = {s: render(scene.boxes, scene.objects, (64, 64), seed=1, style=s).mean() for s in STYLES}
    assert styles["dark"] < styles["default"] < styles["light"]
    assert benchmark_scene("room", 2, resolution=128).image.shape == (128, 128, 3)


def test_scene_json_round_trip(tmp_path):
    s = benchmark_scene("shelf", 4)
    s.save(tmp_path / "s.json")
    t = Scene.load(tmp_path / "s.json")
    assert t.boxes == s.boxes and t.objects == s.objects and np.array_equal(t.image, s.image)
    assert np.array_equal(t.mask, s.mask) and t.fingerprint == s.fingerprint
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(SceneError, match="cannot read scene"):
        Scene.load(tmp_path / "bad.json")
    (tmp_path / "other.json").write_text(json.dumps({"format": "x"}))
    with pytest.raises(SceneError, match="not an lhd scene"):
        Scene.load(tmp_path / "other.json")


def test_random_scene_generator():
    rng = np.random.default_rng(0)
    s = random_scene("conveyor", rng, num_objects=5)
    assert len(s.objects) == 5 and len(set(s.kinds)) == 5
    assert np.all(s.clearance(np.array([o.position for o in s.objects])) > 0.09)


def test_user_scene_from_png_files(tmp_path):
    mask = np.zeros((64, 64), dtype=np.uint8) + 255
    mask[20:40, 30:34] = 0
    Image.fromarray(mask).save(tmp_path / "mask.png")
    Image.fromarray(np.full((64, 64, 3), 200, np.uint8)).save(tmp_path / "img.png")
    (tmp_path / "goals.json").write_text(json.dumps([{"kind": "apple", "x": 0.5, "y": 0.5}]))
    s = scene_from_files(tmp_path / "img.png", tmp_path / "mask.png", tmp_path / "goals.json")
    assert np.array_equal(s.mask, mask < 128) and s.objects[0].kind == "apple"
    Image.fromarray(np.zeros((32, 32, 3), np.uint8)).save(tmp_path / "small.png")
    with pytest.raises(SceneError, match="same size"):
        scene_from_files(tmp_path / "small.png", tmp_path / "mask.png")
    (tmp_path / "junk.png").write_bytes(b"not a png")
    with pytest.raises(SceneError, match="cannot read"):
        scene_from_files(tmp_path / "junk.png", tmp_path / "mask.png")


def test_symmetry_inverse_undoes_every_symmetry_of_the_square():
    from lhd.scenes.geometry import symmetry, symmetry_inverse
    rng = np.random.default_rng(0)
    image, obstacles = rng.random((8, 8, 3)), rng.random((8, 8)) > 0.5
    field, weights = rng.normal(size=(2, 8, 8, 2)), rng.random((2, 8, 8))
    for k in range(8):
        moved = symmetry(k, image, obstacles, field, weights)
        assert k == 0 or not np.array_equal(moved[2], field)
        for a, b in zip(symmetry_inverse(k, *moved), (image, obstacles, field, weights)):
            np.testing.assert_array_equal(a, b)


def test_wider_training_wordings_share_no_word_with_the_held_out_paraphrases():
    words = lambda t: set(t.replace("{obj}", " ").replace(":", " ").split()) - {"the", "to"}
    held = set().union(*(words(p) for p in HELD_OUT_PARAPHRASES))
    for t in WIDER_TEMPLATES:
        assert not words(t) & held, t
        assert t not in TEMPLATES
        assert parse_instruction(t.format(obj="mug")) == "mug"
