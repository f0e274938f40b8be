"""lhd.app.service: upload checks, clicks to starts, and planning through the CLI's own call."""
import json
import struct
import zlib

import jsonschema
import numpy as np
import pytest
from PIL import Image

from lhd.app.service import (MAX_UPLOAD_BYTES, AppError, PlanningService, benchmark, check_upload, click,
                             display_shape, display_to_units, fields_for, parse_instructions, picture, units_to_display,
                             uploaded)
from lhd.schemas import plan_schema

RADIUS = 0.05


def png_header_only(path, width, height):
    """A PNG that claims width x height (a decompression bomb's header) with almost no data."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 16))
                     + chunk(b"IEND", b""))
    return path


def test_uploads_are_refused_before_decoding(tmp_path):
    (tmp_path / "notes.png").write_text("not an image at all")
    with pytest.raises(AppError, match="is not a PNG or JPEG image"):
        check_upload(tmp_path / "notes.png")
    with pytest.raises(AppError, match="more pixels than the limit of 4096x4096"):
        check_upload(png_header_only(tmp_path / "bomb.png", 20000, 20000))
    with pytest.raises(AppError, match="5000x5000 pixels; the limit is 4096x4096"):
        check_upload(png_header_only(tmp_path / "large.png", 5000, 5000))
    big = tmp_path / "big.png"
    with open(big, "wb") as f:                                  # a sparse 50 MB file
        f.truncate(50 * 2 ** 20)
    with pytest.raises(AppError, match="is 50 MB; the limit is 20 MB"):
        check_upload(big)
    Image.fromarray(np.zeros((8, 8, 3), np.uint8)).save(tmp_path / "g.gif")
    with pytest.raises(AppError, match="is GIF; give a PNG or JPEG"):
        check_upload(tmp_path / "g.gif")
    assert MAX_UPLOAD_BYTES == 20 * 2 ** 20


def test_an_uploaded_picture_with_and_without_mask(tmp_path):
    room = benchmark("room", 3)
    Image.fromarray(np.where(room.mask, 0, 255).astype(np.uint8)).save(tmp_path / "mask.png")
    Image.fromarray(room.image).save(tmp_path / "img.jpg")
    only = uploaded(tmp_path / "img.jpg")
    assert not only.has_geometry and fields_for(only) == ("learned",)
    masked = uploaded(tmp_path / "img.jpg", tmp_path / "mask.png")
    assert masked.has_geometry and fields_for(masked) == ("learned", "oracle")
    Image.fromarray(np.full((32, 64), 255, np.uint8)).save(tmp_path / "half.png")
    assert np.array_equal(masked.mask, room.mask)
    with pytest.raises(AppError, match="same size"):
        uploaded(tmp_path / "img.jpg", tmp_path / "half.png")
    with pytest.raises(AppError, match="unknown"):
        benchmark("nowhere", 0)


def test_clicks_add_and_remove_numbered_robots():
    scene = benchmark("room", 3)
    h, w = display_shape(scene)
    assert max(h, w) == 512
    assert display_to_units(scene, -0.5, -0.5) == pytest.approx((-1.0, 1.0))       # the top-left corner
    starts = click(scene, [], 0.2 * w, 0.8 * h, RADIUS)
    starts = click(scene, starts, 0.8 * w, 0.2 * h, RADIUS)
    assert np.allclose(starts, [[-0.6, -0.6], [0.6, 0.6]], atol=0.01)
    np.testing.assert_allclose(units_to_display(scene, starts), [[0.2 * w, 0.8 * h], [0.8 * w, 0.2 * h]], atol=1e-6)
    before = picture(scene, starts, RADIUS)
    assert before.shape == (h, w, 3)
    after = click(scene, starts, 0.2 * w + 4, 0.8 * h - 3, RADIUS)                 # on robot 0's marker
    assert np.allclose(after, [[0.6, 0.6]], atol=0.01)
    assert np.abs(picture(scene, after, RADIUS).astype(int) - before).sum() > 0


def test_instructions_are_one_line_per_robot():
    assert parse_instructions("go to the apple\n\n  go to the pear \n", 2) == ["go to the apple", "go to the pear"]
    with pytest.raises(AppError, match="3 robots but 2 instructions"):
        parse_instructions("a\nb", 3)
    with pytest.raises(AppError, match="no robots yet"):
        parse_instructions("", 0)


@pytest.fixture(scope="module")
def service(tmp_path_factory):
    return PlanningService(root=tmp_path_factory.mktemp("app"))


def test_the_service_plans_as_the_cli_does_and_keeps_its_provider(service):
    from lhd.cli.main import plan_problem
    from lhd.config import PlannerConfig
    from lhd.planning.interface import Problem
    scene = benchmark("room", 3)
    starts, lines = [(-0.6, -0.6), (0.6, 0.6)], ["go to the apple", "head over to the pear"]
    first = service.plan(scene, starts, lines, "oracle", 1, 0)
    second = service.plan(scene, starts, lines, "oracle", 1, 0, previous=first)
    assert second.provider is first.provider and not first.out.exists()           # loaded once, kept warm
    assert list(service.providers.values()).count(first.provider) == 1
    cli, _ = plan_problem(Problem.from_instructions(scene, starts, lines), PlannerConfig(), "oracle", seed=0)
    np.testing.assert_array_equal(second.plan.positions(), cli.positions())       # the same call, the same plan
    paths = service.finish(second)
    assert set(paths) == {"json", "gif", "png", "csv"} and all(p.exists() for p in paths.values())
    jsonschema.validate(json.loads(paths["json"].read_text()), plan_schema())
    rows = second.rows()
    assert [r[0] for r in rows] == [0, 1] and rows[0][1] == "go to the apple" and rows[0][2] == "yes" and rows[0][3] > 0
    with Image.open(service.field_figure(second, 1, 10)) as im:
        assert im.size[0] > 100


@pytest.mark.parametrize("starts,lines,field,needle", [
    ([(0.0, 0.0)], ["go to the apple"], "oracle", "inside an obstacle"),          # the wall of the cross
    ([(0.5, 0.5), (0.51, 0.5)], ["go to the apple"] * 2, "oracle", "closer than d_safe"),
    ([(0.5, 0.5)], ["go to the moon"], "oracle", "moon"),
    ([(0.5, 0.5)], ["go to the apple"], "magic", "unknown field"),
    ([], [], "oracle", "no robots yet"),
])
def test_bad_plans_are_one_line_messages(service, starts, lines, field, needle):
    with pytest.raises(AppError, match=needle) as e:
        service.plan(benchmark("room", 3), starts, lines, field, 1, 0)
    assert "\n" not in str(e.value)


def test_the_oracle_needs_a_mask(service):
    from lhd.scenes.scene import image_scene
    scene = image_scene(np.full((64, 64, 3), 200, np.uint8))
    with pytest.raises(AppError, match="the oracle field needs an obstacle mask"):
        service.plan(scene, [(0.0, 0.0)], ["go to the apple"], "oracle", 1, 0)


def test_the_coordination_choice_reaches_the_planner(service):
    from lhd.app.service import COORDINATIONS
    if len(COORDINATIONS) < 2:
        pytest.skip("the planner has one coordination method")
    scene = benchmark("room", 3)
    for method in COORDINATIONS:
        r = service.plan(scene, [(-0.6, -0.6)], ["go to the apple"], "oracle", 1, 0, coordination=method)
        assert r.plan.info["config"]["coordination"]["method"] == method
    with pytest.raises(AppError, match="unknown coordination"):
        service.plan(scene, [(-0.6, -0.6)], ["go to the apple"], "oracle", 1, 0, coordination="telepathy")


@pytest.mark.slow
def test_the_objects_list_of_a_picture_alone_is_what_the_grounding_head_finds(service):
    """Room variant 3's image without its objects: the shipped network finds exactly the nine it shows."""
    from lhd.scenes.scene import image_scene
    room = benchmark("room", 3)
    assert service.objects(room) == sorted(room.kinds)                 # known objects: the scene's own
    assert sorted(service.objects(image_scene(room.image))) == sorted(room.kinds)
