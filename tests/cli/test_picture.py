"""Camera pictures of any size, aspect and mode: lhd.scenes.picture, the learned provider's resampling
and `lhd plan --image` with --extent / --crop."""
import json

import numpy as np
import pytest
from PIL import Image

from lhd.cli.main import main
from lhd.scenes.geometry import Box, rasterise_boxes
from lhd.scenes.objects import ObjectInstance
from lhd.scenes.picture import (picture_grid, picture_scene, read_picture, resample_image, working_image,
                                working_shape)
from lhd.scenes.render import render
from lhd.scenes.scene import SceneError

BOXES = (Box(0.0, 0.25, 0.08, 0.9), Box(-0.55, -0.2, 0.6, 0.08))          # a 3:2 workspace, y in +-2/3
OBJECTS = (ObjectInstance("apple", 0.7, 0.4), ObjectInstance("pear", -0.7, -0.45),
           ObjectInstance("banana", 0.5, -0.45))
STARTS = ["-0.6,0.45", "-0.2,-0.45", "0.75,-0.1"]
INSTRUCTIONS = ["go to the apple", "go to the banana", "go to the pear"]


def run(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def _rect_files(tmp_path):
    """A 300 x 200 RGBA picture of a 3:2 scene, its mask and goals."""
    img = render(BOXES, OBJECTS, (200, 300), seed=3)
    rgba = np.concatenate([img, np.full((200, 300, 1), 255, np.uint8)], -1)
    Image.fromarray(rgba, "RGBA").save(tmp_path / "rect.png")
    mask = rasterise_boxes(BOXES, (200, 300))
    Image.fromarray(np.where(mask, 0, 255).astype(np.uint8)).save(tmp_path / "mask.png")
    (tmp_path / "goals.json").write_text(json.dumps([{"kind": o.kind, "x": o.x, "y": o.y} for o in OBJECTS]))


@pytest.mark.slow
def test_a_non_square_rgba_picture_plans_end_to_end_with_the_shipped_network(tmp_path, capsys):
    _rect_files(tmp_path)
    base = ["plan", "--image", str(tmp_path / "rect.png"), "--no-gif", "--starts", *STARTS,
            "--instructions", *INSTRUCTIONS]
    code, out, err = run(base + ["--out", str(tmp_path / "a")], capsys)
    assert code == 0, err + out
    assert "picture 300x200 px -> grid 64x43 cells (aspect kept, not padded)" in out
    d = json.loads((tmp_path / "a" / "plan.json").read_text())
    assert d["info"]["picture"]["grid"] == [64, 43] and d["info"]["picture"]["pixels"] == [300, 200]
    wp = np.concatenate([np.array(r["waypoints"])[:, 1:] for r in d["robots"]])
    assert np.abs(wp[:, 0]).max() <= 1 and np.abs(wp[:, 1]).max() <= 2 / 3 + 1e-9       # inside the 3:2 rectangle
    with Image.open(tmp_path / "a" / "plan.png") as im:                     # drawn on the picture: 3:2 axes
        assert im.size[0] > 1.2 * im.size[1]
    code, out, err = run(base + ["--mask", str(tmp_path / "mask.png"), "--goals", str(tmp_path / "goals.json"),
                                 "--out", str(tmp_path / "b"), "--strict"], capsys)
    assert code == 0, err + out                                             # validated against the true mask
    d = json.loads((tmp_path / "b" / "plan.json").read_text())
    assert d["team_success"] and d["info"]["validated"] == ["robot pairs", "obstacles", "goals"]


@pytest.mark.parametrize("make, args, message", [
    (lambda: np.full((120, 160, 3), 200, np.uint8), [], "is uniform"),
    (lambda: np.random.default_rng(0).integers(0, 255, (6, 90, 3)).astype(np.uint8), [], "too small"),
    (lambda: np.random.default_rng(0).integers(0, 255, (20, 600, 3)).astype(np.uint8), [], "too narrow"),
    (lambda: np.random.default_rng(0).integers(0, 255, (64, 64, 3)).astype(np.uint8), ["--crop", "0,0,80,10"],
     "not a region"),
    (lambda: np.random.default_rng(0).integers(0, 255, (64, 64, 3)).astype(np.uint8), ["--extent", "18"],
     "not of the form W_M,H_M"),
    (lambda: np.random.default_rng(0).integers(0, 255, (64, 64, 3)).astype(np.uint8), ["--extent", "18,-2"],
     "two positive lengths"),
])
def test_bad_pictures_are_one_line_and_exit_2(tmp_path, capsys, make, args, message):
    Image.fromarray(make()).save(tmp_path / "p.png")
    code, _, err = run(["plan", "--image", str(tmp_path / "p.png"), "--starts", "0,0", "--instructions",
                        "go to the apple", "--out", str(tmp_path / "o"), *args], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and message in err, err


def test_extent_and_crop_need_an_image(tmp_path, capsys):
    code, _, err = run(["plan", "--family", "room", "--extent", "18,18", "--out", str(tmp_path)], capsys)
    assert code == 2 and "--extent applies to --image" in err


def test_read_picture_modes(tmp_path):
    g16 = (np.arange(40 * 30).reshape(30, 40) * 50).astype(np.uint16)
    Image.fromarray(g16).save(tmp_path / "g16.png")
    x = read_picture(tmp_path / "g16.png")
    assert x.shape == (30, 40, 3) and x.dtype == np.uint8 and x.max() > 200 and (x[..., 0] == x[..., 2]).all()
    rgba = np.zeros((10, 12, 4), np.uint8)
    rgba[..., 0] = 255
    rgba[:5, :, 3] = 255                                                   # top half opaque red, bottom clear
    Image.fromarray(rgba, "RGBA").save(tmp_path / "a.png")
    y = read_picture(tmp_path / "a.png")
    assert (y[:5] == [255, 0, 0]).all() and (y[5:] == 255).all()            # transparent -> white
    Image.fromarray(rgba[..., :3]).convert("L").save(tmp_path / "l.jpg", quality=95)
    assert read_picture(tmp_path / "l.jpg").shape == (10, 12, 3)
    (tmp_path / "bad.png").write_bytes(b"not a png")
    with pytest.raises(SceneError, match="cannot read image"):
        read_picture(tmp_path / "bad.png")


def test_working_shape_and_area_resampling():
    assert working_shape(300 / 220) == (48, 64) and working_shape(1920 / 1080) == (36, 64)
    assert working_shape(220 / 300) == (64, 48) and working_shape(1.0) == (64, 64)
    assert picture_grid(300 / 220) == (47, 64) and picture_grid(1920 / 1080) == (36, 64)
    # the working grid of a 47 x 64 grid: 48 rows centred on it, the half row beyond it the edge pixels
    pic = np.zeros((47, 64, 3), np.uint8)
    pic[:, :, 0] = np.arange(47)[:, None] * 5
    net = working_image(pic, (47, 64))
    assert net.shape == (48, 64, 3) and net[0, 0, 0] <= 3 and net[-1, 0, 0] >= 227
    rng = np.random.default_rng(0)
    big = rng.integers(0, 256, (1080, 1920, 3)).astype(np.uint8)
    small = resample_image(big, (36, 64))
    assert small.shape == (36, 64, 3)
    # area averaging: each cell the mean of its 30 x 30 pixels (no aliasing of the noise)
    np.testing.assert_allclose(small.astype(float), big.reshape(36, 30, 64, 30, 3).mean((1, 3)), atol=1.0)
    assert small.std() < 0.1 * big.std()
    sc = picture_scene(big, extent_m=(32, 18), crop=(0, 0, 1920, 1080))
    assert sc.shape == (36, 64) and sc.image.shape == big.shape and sc.metres_per_unit == 16
    assert np.allclose(sc.workspace.size_m, (32, 18.0))


def test_the_provider_reads_any_grid_through_its_working_grid(tiny_run):
    """A scene on a 2x finer grid with the 2x upscaled picture: the network sees the same working image,
    and its fields on the fine grid are the working grid's, resampled (block means close to them)."""
    from lhd.planning.learned import LearnedFieldProvider
    from lhd.scenes.scene import benchmark_scene
    _, ck = tiny_run
    provider = LearnedFieldProvider(ck, deblur=False)           # (an untrained head: every picture looks blurred)
    image = benchmark_scene("room", 3, resolution=32).image
    texts = ["go to the apple", "go to the pear"]
    f, obstacles, goals = provider.predict(image, texts)
    fine = np.repeat(np.repeat(image, 2, 0), 2, 1)
    np.testing.assert_array_equal(provider.network_image(fine, (64, 64)), image)
    f2, obstacles2, goals2 = provider.predict(fine, texts, (64, 64))
    assert f2.shape == (f.shape[0], 2, 64, 64, 2) and obstacles2.shape == (64, 64) and goals2.shape == (2, 64, 64)
    block = f2.reshape(f.shape[0], 2, 32, 2, 32, 2, 2).mean((3, 5))
    inner = (slice(None), slice(None), slice(1, -1), slice(1, -1))
    np.testing.assert_allclose(block[inner], f[inner], atol=0.25 * np.abs(f).max())
    assert (goals2[:, ::2, ::2] == goals).all()
    # a grid whose sides do not divide by 8 (the network pads its input and crops its output)
    f3, obstacles3, _ = provider.predict(resample_image(fine, (42, 64)), texts, (42, 64))
    assert f3.shape[2:4] == (42, 64) and obstacles3.shape == (42, 64) and np.isfinite(f3).all()


def test_a_blurred_picture_is_read_deconvolved_and_plan_json_says_so(tmp_path, capsys):
    """lhd plan --image on a camera-blurred render (1.2 px): the summary and plan.json name the
    deconvolution the network read; the sharp render of the same scene is read as it is."""
    from lhd.planning.problems import sample_case
    p = sample_case("room", 4, 3, 0)
    starts = [f"{x:.4f},{y:.4f}" for x, y in p.starts]
    for style in ("blur", "default"):
        Image.fromarray(render(p.scene.boxes, p.scene.objects, p.scene.shape, style=style)).save(tmp_path / f"{style}.png")
        code, out, err = run(["plan", "--image", str(tmp_path / f"{style}.png"), "--checkpoint", "minilm-64-robust",
                              "--no-gif", "--starts", *starts, "--instructions", *[t.instruction for t in p.tasks],
                              "--out", str(tmp_path / style)], capsys)
        assert code == 0, err + out
        info = json.loads((tmp_path / style / "plan.json").read_text())["info"]
        if style == "blur":
            assert "the picture looked blurred: the network read it deconvolved by 0.9 px" in out
            assert info["deblurred_px"] == 0.9
        else:
            assert "looked blurred" not in out and "deblurred_px" not in info
