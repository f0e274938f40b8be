from pathlib import Path
from dataclasses import replace
import numpy as np
import pytest

from lhd.geometry.grid import nearest_free_cell
from lhd.heat.oracle import OracleFieldProvider
from lhd.planning.validation import component_at
from lhd.scenes.geometry import symmetry
from lhd.training.batches import photometric, sample_positions, training_instructions
from lhd.training.data import DataError, generate, load_split, make_layout, shard_path, siblings
from lhd.scenes.instructions import HELD_OUT_PARAPHRASES, parse_instruction
from lhd.scenes.objects import CATALOGUE
from tests.conftest import tiny_train_config


def test_generation_is_deterministic_resumable_and_checked(tmp_path, capsys):
    cfg = tiny_train_config(tmp_path)
    generate(cfg, log=print)
    a = load_split(cfg, "train")
    assert a["image"].shape[1:] == (32, 32, 3) and a["field"].shape[1:] == (6, 32, 32, 2)
    assert a["weights"].shape[1:] == (6, 32, 32)
    np.testing.assert_allclose(a["weights"].astype(float).sum(axis=(2, 3)), 1.0, atol=1e-2)
    assert np.abs(a["field"].astype(float)).max() <= cfg.model.field_cap + 1e-2
    # resume: an existing shard is kept, a deleted one is made again, identically
    p0, p1 = shard_path(tmp_path / "data", "train", 0), shard_path(tmp_path / "data", "train", 1)
    before = p0.stat().st_mtime_ns
    data1 = p1.read_bytes()
    p1.unlink()
    generate(cfg, log=print)
    assert p0.stat().st_mtime_ns == before and p1.read_bytes() == data1
    assert "generating 1 of" in capsys.readouterr().out
    # other settings in the same dir: refused
    from dataclasses import replace
    with pytest.raises(DataError, match="other settings"):
        generate(replace(cfg, seed=1))
    p1.write_bytes(b"garbage")
    with pytest.raises(DataError, match="corrupt"):
        load_split(cfg, "train")


def test_layout_streams_differ_and_sealed_duplicates_are_unreachable(tmp_path):
    from dataclasses import replace
    cfg = tiny_train_config(tmp_path)
    dc = replace(cfg.data, resolution=64, duplicate_prob=1.0, sealed_prob=1.0)
    train0 = make_layout(dc, 0, "train", 0)
    val0 = make_layout(dc, 0, "val", 0)
    assert train0.scene.boxes != val0.scene.boxes
    provider = OracleFieldProvider()
    for i in range(3):
        lay = make_layout(dc, 0, "train", i)
        kind = lay.kinds[0]
        inst = lay.scene.instances(kind)
        assert lay.sealed and len(inst) == 2
        # each instance alone: the heat of the sealed one reaches only its pocket
        _, _, reach = provider.solve_heat(lay.scene, [np.array([inst[0].position]), np.array([inst[1].position])])
        near = nearest_free_cell(provider.insulated(lay.scene))
        assert not component_at(reach[0], near, np.array([inst[1].position]))[0]
        assert reach[0].sum() < 0.2 * reach[1].sum()


def test_symmetries_match_the_heat_field_of_the_transformed_scene():
    from lhd.scenes.geometry import Box
    from lhd.scenes.objects import ObjectInstance
    from lhd.scenes.scene import make_scene
    import json
    from pathlib import Path
    from lhd.config import TrainConfig
    # the shipped data's heat settings: 3 split steps per level keep the splitting error (which
    # depends on the axis order, so on the transpose) well under the tolerance
    shipped = json.loads((Path(__file__).resolve().parents[2] / "configs" / "shipped.json").read_text())
    provider = OracleFieldProvider(TrainConfig.from_dict(shipped).heat)
    boxes, g = [Box(0.3, 0.2, 0.2, 0.5), Box(-0.4, -0.3, 0.5, 0.1)], (0.5, -0.4)

    def t(k, p):
        x, y = p
        x = -x if k & 1 else x
        y = -y if k & 2 else y
        return (-y, -x) if k & 4 else (x, y)

    def tb(k, b):
        cx, cy = t(k, (b.cx, b.cy))
        return Box(cx, cy, *((b.h, b.w) if k & 4 else (b.w, b.h)))

    s0 = make_scene(boxes, (64, 64), [ObjectInstance("apple", *g)])
    u, f, _ = provider.solve_heat(s0, [np.array([g])])
    for k in (1, 2, 5, 7):
        s1 = make_scene([tb(k, b) for b in boxes], (64, 64), [ObjectInstance("apple", *t(k, g))])
        u1, f1, _ = provider.solve_heat(s1, [np.array([t(k, g)])])
        _, ob, ff, ww = symmetry(k, s0.image, s0.mask, f[:, 0], u[:, 0])
        free = ~provider.insulated(s1)
        np.testing.assert_array_equal(ob, s1.mask)
        np.testing.assert_allclose(ww, u1[:, 0], atol=1e-3 * u1.max())
        rel = np.abs(ff - f1[:, 0])[:, free] / (np.abs(f1[:, 0][:, free]) + 1e-3)
        assert np.median(rel) < 1e-3


def test_positions_follow_the_heat_and_the_uniform_share():
    rng = np.random.default_rng(0)
    w = np.zeros((1, 2, 16, 16))
    w[0, 0, 4, 12] = 1.0                         # all heat in one cell
    w[0, 1] = 1.0 / 256
    pos = sample_positions(w, 400, 0.25, rng)
    assert pos.shape == (1, 2, 400, 2)
    cell_x, cell_y = -1 + (12 + 0.5) / 8, 1 - (4 + 0.5) / 8
    inside = (np.abs(pos[0, 0, :, 0] - cell_x) <= 1 / 16) & (np.abs(pos[0, 0, :, 1] - cell_y) <= 1 / 16)
    assert inside[100:].all() and inside[:100].mean() < 0.2     # first 25% uniform, the rest from u_t
    assert np.abs(pos[0, 1].mean(axis=0)).max() < 0.1


def test_distractor_positions_follow_the_other_objects_heat():
    rng = np.random.default_rng(1)
    w = np.zeros((2, 1, 16, 16))
    w[:, 0, 4, 12] = 1.0                         # the instructed object's heat: one cell
    d = np.zeros_like(w)
    d[:, 0, 10, 2] = 1.0                         # another object's heat: another cell
    pos = sample_positions(w, 40, 0.25, rng, d, 0.25)
    col = np.floor((pos[..., 0] + 1) * 8).astype(int)
    row = np.floor((1 - pos[..., 1]) * 8).astype(int)
    at_other = (row == 10) & (col == 2)
    at_goal = (row == 4) & (col == 12)
    assert at_other[..., 10:20].all() and at_goal[..., 20:].all()   # uniform 0:10, distractor 10:20, u_t 20:
    assert not at_other[..., 20:].any()
    # without distractor weights (or share 0) the stream is the plain one
    a = sample_positions(w, 40, 0.25, np.random.default_rng(2))
    b = sample_positions(w, 40, 0.25, np.random.default_rng(2), d, 0.0)
    np.testing.assert_array_equal(a, b)


def test_siblings_pair_examples_of_the_same_layout():
    layout = np.array([3, 5, 3, 7, 5, 5])
    sib = siblings(layout)
    assert sib[3] == -1                                      # layout 7 has one example
    for i, j in enumerate(sib):
        if j >= 0:
            assert j != i and layout[j] == layout[i]
    assert sorted(sib[[1, 4, 5]]) == [1, 4, 5]                # a cycle through the group


def test_photometric_augmentation_and_instructions():
    rng = np.random.default_rng(0)
    img = np.random.default_rng(1).integers(0, 255, (8, 16, 16, 3), dtype=np.uint8)
    out = photometric(img, rng)
    assert out.dtype == np.float32 and out.min() >= 0 and out.max() <= 1
    assert not np.allclose(out, img / 255.0)
    texts, kinds = training_instructions()
    assert len(texts) == len(kinds) >= 120
    held = {p.format(obj="apple") for p in HELD_OUT_PARAPHRASES}
    assert not held & set(texts)                                  # paraphrases never trained on
    assert all(parse_instruction(t) for t in texts[:20])
    wide, wide_kinds = training_instructions(wide=True)             # TrainConfig.instructions = "wide"
    assert len(wide) == 2 * len(texts) and set(texts) < set(wide) and not held & set(wide)
    assert all(CATALOGUE[k].name == parse_instruction(t) for t, k in zip(wide, wide_kinds))


def test_icon_footprints_are_stored_with_the_images(tmp_path):
    from lhd.scenes.objects import CATALOGUE
    from lhd.training.data import build_shard
    cfg = tiny_train_config(tmp_path)
    shard = build_shard(cfg, "train", 0)
    colours = {k.colour for k in CATALOGUE}
    for image, icons in zip(shard["image"], shard["icons"]):
        assert (icons == 1).any() and (icons == 2).any()
        assert {tuple(p) for p in image[icons == 1]} <= colours          # icon pixels: an object's colour


def test_robust_augmentation_keeps_shapes_and_range_and_clutter_stays_small():
    from lhd.scenes.render import icon_footprint
    from lhd.training.batches import camera_augment, clutter_shape, scene_augment
    layout = make_layout(tiny_train_config(Path(".")).data, 0, "train", 0)
    sc = layout.scene
    icons = icon_footprint(sc.objects, sc.shape)
    outs = []
    for s in range(20):
        rng = np.random.default_rng(s)
        x = scene_augment(sc.image, sc.mask, icons, rng)
        assert x.shape == sc.image.shape and x.min() >= 0 and x.max() <= 255
        y = camera_augment(x[None], rng)
        assert y.shape == (1,) + sc.image.shape and y.dtype == np.float32 and 0 <= y.min() and y.max() <= 1
        outs.append(y)
    assert np.std([o.mean() for o in outs]) > 0.01                         # it does vary
    np.testing.assert_array_equal(scene_augment(sc.image, sc.mask, icons, np.random.default_rng(3)),
                                  scene_augment(sc.image, sc.mask, icons, np.random.default_rng(3)))
    for s in range(200):                                                   # a distractor is a few pixels
        for kinds in (3, 4):
            m = clutter_shape((64, 64), np.random.default_rng(s), kinds)
            assert m.sum() <= 120
    discs = [clutter_shape((64, 64), np.random.default_rng(s), 4) for s in range(200)]
    assert any(3 <= m.sum() <= 40 and abs(np.ptp(np.nonzero(m)[0]) - np.ptp(np.nonzero(m)[1])) <= 2
               for m in discs)                                              # roundish, an icon's size


def test_lookalike_mask_marks_exactly_the_clutter_in_the_objects_colours():
    """scene_augment_marked: the same image as scene_augment, and the mask of its look-alikes: with every
    shape in an object's colour (no jitter) each marked pixel is one, on the floor; with none, no mark."""
    from lhd.scenes.render import icon_footprint
    from lhd.training.batches import OBJECT_COLOURS, AugmentLevel, scene_augment, scene_augment_marked
    sc = make_layout(tiny_train_config(Path(".")).data, 0, "train", 0).scene
    icons = icon_footprint(sc.objects, sc.shape)
    exact = AugmentLevel(clutter_p=1.0, light_p=0.0, exact_colour_p=1.0, lookalike_jitter=0.0)
    marked = 0
    for s in range(10):
        x, look = scene_augment_marked(sc.image, sc.mask, icons, np.random.default_rng(s), exact)
        np.testing.assert_array_equal(x, scene_augment(sc.image, sc.mask, icons, np.random.default_rng(s), exact))
        assert not (look & (sc.mask | (icons > 0))).any()
        colours = x[look]
        assert (np.abs(colours[:, None, :] - OBJECT_COLOURS[None]).max(-1).min(-1) < 0.5).all()
        marked += look.sum()
        none = replace(exact, exact_colour_p=0.0)
        assert not scene_augment_marked(sc.image, sc.mask, icons, np.random.default_rng(s), none)[1].any()
    assert marked >= 50
    mixed = replace(exact, exact_colour_p=0.5, clutter_max=30)    # overlapping shapes of both kinds
    for s in range(20):                                            # a pixel painted over keeps its last colour's mark
        x, look = scene_augment_marked(sc.image, sc.mask, icons, np.random.default_rng(s), mixed)
        assert (np.abs(x[look][:, None, :] - OBJECT_COLOURS[None]).max(-1).min(-1) < 0.5).all()


def test_batches_carry_the_lookalikes_turned_with_the_image(tmp_path, monkeypatch):
    """With lookalike_weight, a batch's "lookalikes" mask lies on the pixels painted in an object's colour
    in its (turned or mirrored) image; without it the batch has none."""
    from types import SimpleNamespace
    import lhd.training.loop as loop
    from lhd.training.batches import AUGMENT_LEVELS, OBJECT_COLOURS
    from lhd.training.data import build_shard
    cfg = replace(tiny_train_config(tmp_path), augment="camera-hard", lookalike_weight=10.0)
    data = build_shard(cfg, "train", 0)
    data["sibling"] = siblings(data["layout"])
    data["fine"] = data["image"].copy()
    monkeypatch.setitem(AUGMENT_LEVELS, "camera-hard", replace(AUGMENT_LEVELS["camera-hard"], clean_p=0.0,
                                                               lookalike_jitter=0.0, light_p=0.0, exact_colour_p=1.0))
    monkeypatch.setattr(loop, "camera_augment", lambda images, *a: images.astype(np.float32) / 255.0)
    z = np.zeros((1, 4, 8), np.float32)
    text = SimpleNamespace(tokens=z, mask=np.ones((1, 4), bool), pooled=z[:, 0])
    kinds = [np.zeros(1, int)] * 20
    b = loop.Batcher(cfg, data, text, kinds)
    seen = 0
    for s in range(12):
        batch = b(np.random.default_rng(s), np.array([0, 1]))
        look = batch["lookalikes"][:, 0].numpy() > 0
        pixels = (batch["image"].permute(0, 2, 3, 1).numpy() * 255.0)[look]
        assert (np.abs(pixels[:, None, :] - OBJECT_COLOURS[None]).max(-1).min(-1) < 1.0).all()
        seen += look.sum()
    assert seen >= 50
    assert "lookalikes" not in loop.Batcher(replace(cfg, lookalike_weight=0.0), data, text, kinds)(
        np.random.default_rng(0), np.array([0]))


def test_exact_colour_share_sets_how_many_clutter_shapes_look_like_objects():
    from lhd.scenes.render import icon_footprint
    from lhd.training.batches import OBJECT_COLOURS, AugmentLevel, scene_augment
    layout = make_layout(tiny_train_config(Path(".")).data, 0, "train", 0)
    sc = layout.scene
    icons = icon_footprint(sc.objects, sc.shape)
    floor = ~sc.mask & (icons == 0)

    def lookalike_share(p):                 # floor pixels within the +-10% jitter of an object's colour
        near = []
        for s in range(30):
            x = scene_augment(sc.image, sc.mask, icons, np.random.default_rng(s),
                              AugmentLevel(clutter_p=1.0, light_p=0.0, exact_colour_p=p))[floor]
            ratio = x[:, None, :] / np.maximum(OBJECT_COLOURS[None], 1.0)
            near.append((np.abs(ratio - 1) <= 0.101).all(-1).any(-1).mean())
        return float(np.mean(near))
    assert lookalike_share(1.0) > 3 * lookalike_share(0.0) > 0



def test_fine_picture_blends_walls_across_cells(tmp_path):
    """The fine picture: the same scene rendered finer and area-averaged onto its grid. Where the crisp
    render paints one colour per cell, wall edges come out as blends; the walls stay where they are."""
    from lhd.training.data import build_shard, fine_picture
    cfg = tiny_train_config(tmp_path)
    sc = make_layout(cfg.data, 0, "train", 0).scene
    fine = fine_picture(sc, np.random.default_rng(0))
    assert fine.shape == sc.image.shape and fine.dtype == np.uint8
    from lhd.scenes.render import rasterise_boxes
    h, w = sc.shape
    cover = rasterise_boxes(sc.boxes, (8 * h, 8 * w)).reshape(h, 8, w, 8).mean(axis=(1, 3))
    part = (cover > 0.3) & (cover < 0.7)                                     # cells a wall edge crosses
    assert part.sum() >= 10

    def blend(image):           # how far a partly covered cell is from both pure colours, 0-0.5
        lum = image.astype(float).mean(-1)
        floor, wall = np.median(lum[cover == 0]), np.median(lum[cover == 1])
        assert wall < floor - 40                                             # walls dark, where they are
        return (np.minimum(abs(lum - wall), abs(lum - floor)) / (floor - wall))[part].mean()
    assert blend(fine) > 0.25 and blend(sc.image) < 0.1, (blend(fine), blend(sc.image))   # 0.40 and 0.06
    shard = build_shard(cfg, "train", 0)
    assert shard["fine"].shape == shard["image"].shape and (shard["fine"] != shard["image"]).any()


def test_camera_augmentation_starts_from_the_fine_picture_half_the_time(tmp_path, monkeypatch):
    from dataclasses import replace
    from types import SimpleNamespace
    import lhd.training.loop as loop
    from lhd.training.data import build_shard
    cfg = tiny_train_config(tmp_path)
    data = build_shard(cfg, "train", 0)
    data["sibling"] = siblings(data["layout"])
    data["fine"] = np.zeros_like(data["image"])                              # a black fine picture shows through
    monkeypatch.setattr(loop, "scene_augment_marked",
                        lambda image, *a: (image.astype(np.float32), np.zeros(image.shape[:2], bool)))
    monkeypatch.setattr(loop, "camera_augment", lambda images, *a: images.astype(np.float32) / 255.0)
    z = np.zeros((1, 4, 8), np.float32)
    text = SimpleNamespace(tokens=z, mask=np.ones((1, 4), bool), pooled=z[:, 0])
    kinds = [np.zeros(1, int)] * 20
    black = {}
    for augment in ("camera", "strong"):
        b = loop.Batcher(replace(cfg, augment=augment), data, text, kinds)
        imgs = [b(np.random.default_rng(s), np.array([0]))["image"] for s in range(60)]
        black[augment] = np.mean([float(im.abs().max()) == 0.0 for im in imgs])
    assert 0.3 <= black["camera"] <= 0.7 and black["strong"] == 0.0, black
    del data["fine"]
    with pytest.raises(DataError, match="fine pictures"):
        loop.Batcher(replace(cfg, augment="camera"), data, text, kinds)


def test_camera_clean_leaves_a_quarter_of_the_images_as_rendered(tmp_path):
    """augment "camera-clean": about one image in four reaches the model as rendered (the symmetry applied,
    no scene or camera augmentation); "camera" leaves none so; "none" leaves every one so."""
    import torch
    from dataclasses import replace
    from types import SimpleNamespace
    import lhd.training.loop as loop
    from lhd.training.data import build_shard
    cfg = tiny_train_config(tmp_path)
    data = build_shard(cfg, "train", 0)
    data["sibling"] = siblings(data["layout"])
    data["fine"] = data["image"].copy()
    z = np.zeros((1, 4, 8), np.float32)
    text = SimpleNamespace(tokens=z, mask=np.ones((1, 4), bool), pooled=z[:, 0])
    kinds = [np.zeros(1, int)] * 20
    from lhd.scenes.geometry import symmetry
    views = [torch.from_numpy(symmetry(k, data["image"][0], data["obstacles"][0], data["field"][0], data["weights"][0])[0]
                              .astype(np.float32) / 255.0).permute(2, 0, 1) for k in range(8)]
    as_rendered = {}
    for augment in ("camera-clean", "camera", "none"):
        b = loop.Batcher(replace(cfg, augment=augment), data, text, kinds)
        imgs = [b(np.random.default_rng(s), np.array([0]))["image"][0] for s in range(80)]
        as_rendered[augment] = np.mean([any(torch.equal(im, v) for v in views) for im in imgs])
    assert 0.1 <= as_rendered["camera-clean"] <= 0.45 and as_rendered["camera"] == 0.0, as_rendered
    assert as_rendered["none"] == 1.0                   # "none": every image as rendered, turned


def test_camera_augment_keeps_sharp_pictures_free_of_blur_noise_and_jpeg():
    from lhd.training.batches import AugmentLevel, camera_augment
    images = np.full((6, 16, 16, 3), 120.0)
    images[:, 8, 8] = 255.0                                   # one bright pixel: blur or JPEG would spread it
    level = AugmentLevel(blur_p=1.0, noise_max=0.3)
    sharp = np.array([True, True, True, False, False, False])
    out = camera_augment(images, np.random.default_rng(0), level, sharp)
    for i in range(6):
        rest = np.delete(out[i].reshape(-1, 3), 8 * 16 + 8, axis=0)
        uniform = np.ptp(rest, axis=0).max() < 1e-6
        assert uniform == bool(sharp[i]), i                   # photometric changes keep a flat floor flat
    np.testing.assert_array_equal(camera_augment(images, np.random.default_rng(1), level),
                                  camera_augment(images, np.random.default_rng(1), level, np.zeros(6, bool)))


def test_camera_touch_lets_clutter_touch_an_icons_halo_and_camera_sharp_keeps_a_pixel_free():
    """AugmentLevel.clutter_gap: "camera-sharp" keeps a pixel free of clutter around every icon and halo;
    "camera-touch" (gap 0) paints look-alikes right against the halo, as a blob beside an object on a real
    floor; neither paints over an icon or its halo."""
    from scipy import ndimage
    from lhd.training.batches import AUGMENT_LEVELS, scene_augment_marked
    h = w = 32
    rr, cc = np.mgrid[0:h, 0:w]
    icons = np.zeros((h, w), np.uint8)
    for y, x in ((8, 8), (8, 24), (24, 8), (24, 24), (16, 16)):
        d = np.hypot(rr - y, cc - x)
        icons[(d <= 2.5) & (icons == 0)] = 2
        icons[d <= 1.6] = 1
    image = np.full((h, w, 3), 180, np.uint8)
    obstacles = np.zeros((h, w), bool)
    ring = ndimage.binary_dilation(icons > 0) & (icons == 0)
    touching = {}
    for augment in ("camera-sharp", "camera-touch"):
        level = AUGMENT_LEVELS[augment]
        hits = 0
        for seed in range(60):
            x, look = scene_augment_marked(image, obstacles, icons, np.random.default_rng(seed), level)
            assert not look[icons > 0].any()
            hits += bool(look[ring].any())
        touching[augment] = hits
    assert touching["camera-sharp"] == 0 and touching["camera-touch"] >= 10, touching
    assert AUGMENT_LEVELS["camera-touch"] == replace(AUGMENT_LEVELS["camera-sharp"], clutter_gap=0)


def test_deblur_sigma_picks_a_deconvolution_near_the_blur():
    """deblur_sigma: one of the planner's DEBLUR_SIGMAS not above the blur + 0.2 px, none for a light blur."""
    from lhd.scenes.picture import DEBLUR_SIGMAS
    from lhd.training.batches import deblur_sigma
    rng = np.random.default_rng(0)
    assert deblur_sigma(0.3, rng) == 0.0
    assert {deblur_sigma(0.5, rng) for _ in range(20)} == {0.6}
    assert {deblur_sigma(1.0, rng) for _ in range(60)} == set(DEBLUR_SIGMAS)


def test_camera_deblur_deconvolves_blurred_pictures_as_the_planner_does(monkeypatch):
    """"camera-deblur": a blurred picture is deconvolved (richardson_lucy, deblur_sigma) about half the time
    and an edge comes back sharper than the blur left it; a picture kept sharp is never deconvolved, and
    the other levels draw as before (deblur_p 0)."""
    from lhd.training import batches
    level = replace(batches.AUGMENT_LEVELS["camera-deblur"], noise_max=0.0)
    images = np.full((40, 16, 16, 3), 60.0)
    images[:, :, 8:] = 200.0                                 # one vertical edge
    calls = []
    real = batches.richardson_lucy
    monkeypatch.setattr(batches, "richardson_lucy", lambda im, s: calls.append(s) or real(im, s))
    sharp = np.zeros(40, bool)
    sharp[:10] = True
    batches.camera_augment(images, np.random.default_rng(0), level, sharp)
    assert 6 <= len(calls) <= 20 and set(calls) <= {0.6, 0.9}, calls   # 30 soft x blur_p 0.6 x deblur_p 0.5
    blurred = np.asarray(images[0] / 255.0, np.float32)
    from scipy import ndimage
    blurred = ndimage.gaussian_filter(blurred, (1.0, 1.0, 0))
    back = real((blurred * 255).round().astype(np.uint8), 0.9).astype(np.float32) / 255.0
    step = lambda x: x[8, 8, 0] - x[8, 7, 0]                 # noqa: E731  the jump across the edge
    assert step(back) > step(blurred) + 0.05
    calls.clear()
    batches.camera_augment(images, np.random.default_rng(0), level, np.ones(40, bool))
    batches.camera_augment(images, np.random.default_rng(0), batches.AUGMENT_LEVELS["camera-touch"])
    assert calls == []
    assert batches.AUGMENT_LEVELS["camera-deblur"] == replace(batches.AUGMENT_LEVELS["camera-touch"], blur_p=0.6,
                                                              deblur_p=0.5)
