"""The MovingAI .map/.scen readers on small files the tests write (tests/scenes/movingai_files.py)."""
import numpy as np
import pytest
from scipy import ndimage

from lhd.scenes.geometry import rasterise_boxes
from lhd.scenes.scene import SceneError
from lhd.scenes.user import movingai_scene, read_movingai_map, read_movingai_scen
from tests.scenes.movingai_files import (ROOM_12, ROOM_12_AGENTS, ROOM_12_DOORS, WIDE_18x6, WIDE_AGENTS, map_text,
                                         room_files, wide_files)


def centre(row: float, col: float, side: int, height: int | None = None) -> np.ndarray:
    """Workspace position (x, y) of map cell (row, col) of a map `side` cells wide (and `height`
    high, default square): square cells of 2 / side units, the map centred on the origin."""
    height = side if height is None else height
    return np.array([-1 + (col + 0.5) * 2 / side, height / side - (row + 0.5) * 2 / side])


def test_room_map_cells_and_one_cell_doors_stay_open(tmp_path):
    path, _ = room_files(tmp_path)
    m = read_movingai_map(path)
    assert m.shape == (12, 12)
    assert np.array_equal(m, np.array([[c in "@T" for c in r] for r in ROOM_12]))   # 'G', 'S' passable
    s = movingai_scene(path, 5)
    assert s.shape == (60, 60) and movingai_scene(path).shape == (12 * 13, 12 * 13)   # odd cells per cell
    with pytest.raises(SceneError, match="odd whole number"):
        movingai_scene(path, 4)
    assert np.array_equal(rasterise_boxes(s.boxes, (12, 12)), m)
    # each door is a whole cell wide: its centre is half a cell (1/12 unit) from the walls beside it
    for row, col in ROOM_12_DOORS:
        assert s.clearance(centre(row, col, 12)[None])[0] == pytest.approx(1 / 12)
    # and the four rooms are one free region on the fine grid (4-connected)
    _, regions = ndimage.label(~s.mask)
    assert regions == 1


def test_room_scenario_gives_cell_centres_of_the_first_agents(tmp_path):
    path, scen = room_files(tmp_path)
    starts, goals = read_movingai_scen(scen, read_movingai_map(path).shape, 2)
    assert starts.shape == goals.shape == (2, 2)
    for k in range(2):
        sx, sy, gx, gy = ROOM_12_AGENTS[k]
        np.testing.assert_allclose(starts[k], centre(sy, sx, 12))
        np.testing.assert_allclose(goals[k], centre(gy, gx, 12))
    with pytest.raises(SceneError, match="has 3 agents, 4 requested"):
        read_movingai_scen(scen, (12, 12), 4)


def test_non_square_map_is_taken_as_it_is(tmp_path):
    path, scen = wide_files(tmp_path)
    m = read_movingai_map(path)
    assert m.shape == (6, 18)                              # rows = height, columns = width
    assert m[1, 8] and not m[3, 8] and not m[1, 1]         # the 'T' wall, its door, a hall cell
    s = movingai_scene(path, 3, cell_size_m=0.5)
    assert s.shape == (18, 54)                             # no padding: 3 grid cells per map cell
    assert np.array_equal(rasterise_boxes(s.boxes, (6, 18)), m)
    ws = s.workspace                                        # [-1, 1] x [-1/3, 1/3] units, 9 m x 3 m
    assert (ws.half_width, ws.half_height) == (1.0, pytest.approx(1 / 3))
    assert ws.size_m == pytest.approx((9.0, 3.0))
    np.testing.assert_allclose(ws.to_metres([[-1, -1 / 3], [1, 1 / 3]]), [[0, 0], [9, 3]], atol=1e-12)
    # cells are squares of 2/18 units
    starts, goals = read_movingai_scen(scen, m.shape, 2)
    sx, sy, gx, gy = WIDE_AGENTS[0]
    np.testing.assert_allclose(starts[0], centre(sy, sx, 18, 6))
    np.testing.assert_allclose(goals[0], centre(gy, gx, 18, 6))
    assert s.clearance(starts)[0] > 0 and s.clearance(goals).min() > 0
    big = tmp_path / "big.map"
    big.write_text(map_text(["." * 600] * 2))
    with pytest.raises(SceneError, match="larger than the heat grid's limit of 512"):
        movingai_scene(big)


def test_comments_blank_lines_case_and_odd_whitespace_are_accepted(tmp_path):
    header = "# written by hand\r\nTYPE   octile\r\n\r\nheight\t6 \r\nwidth 18\r\n# the grid:\r\nMap\r\n"
    text = header + "\r\n".join(r + "  " for r in WIDE_18x6) + "\r\n\r\n\r\n"
    (tmp_path / "odd.map").write_bytes(text.encode())
    assert np.array_equal(read_movingai_map(tmp_path / "odd.map"), read_movingai_map(wide_files(tmp_path)[0]))
    scen = "version 1\n\n# bucket map w h sx sy gx gy len\n0 odd.map 18 6 2 2 15 3 13.4\n"
    (tmp_path / "odd.scen").write_text(scen)
    starts, goals = read_movingai_scen(tmp_path / "odd.scen", (6, 18), 1)
    np.testing.assert_allclose(goals[0], centre(3, 15, 18, 6))


OK_HEAD = ("type octile", "height 6", "width 18", "map")


def header(*skip: str, **replace: str) -> str:
    """The WIDE_18x6 header without the lines in `skip`, with `key=line` replacements."""
    return "".join(replace.get(line.split()[0], line) + "\n" for line in OK_HEAD if line.split()[0] not in skip)


@pytest.mark.parametrize("text,needle", [
    (map_text(WIDE_18x6, header("type")), "the header has no 'type' line"),
    (map_text(WIDE_18x6, header("height")), "the header has no 'height' line"),
    (map_text(WIDE_18x6, header("height", "width")), "no 'height' or 'width' line"),
    (map_text(WIDE_18x6, header("map")), "line 4 is a map row but no 'map' line came before it"),
    ("type octile\nheight 6\nwidth 18\n", "no 'map' line ends the header"),
    ("", "no 'map' line ends the header"),
    (map_text(WIDE_18x6, header(height="height six")), "height must be a positive whole number, got 'six'"),
    (map_text(WIDE_18x6, header(width="width 0")), "width must be a positive whole number, got '0'"),
    (map_text(WIDE_18x6, header(type="type octile extra")), "header line 1 'type octile extra' is not understood"),
    (map_text(WIDE_18x6[:5], header()), "the map has 5 rows, its header says height 6"),
    (map_text(WIDE_18x6, header(height="height 5")), "the map has 6 rows, its header says height 5"),
    (map_text(WIDE_18x6[:2] + (WIDE_18x6[2][:-1],) + WIDE_18x6[3:], header()),
     "map row 2 has 17 cells, its header says width 18"),
    (map_text(WIDE_18x6, header(width="width 19")), "map row 0 has 18 cells, its header says width 19"),
    (map_text(("@x" + WIDE_18x6[0][2:],) + WIDE_18x6[1:]), "map row 0 has unknown cell(s) 'x'"),
])
def test_bad_map_files_raise_one_clear_line(tmp_path, text, needle):
    (tmp_path / "bad.map").write_text(text)
    with pytest.raises(SceneError) as e:
        read_movingai_map(tmp_path / "bad.map")
    msg = str(e.value)
    assert needle in msg and str(tmp_path / "bad.map") in msg and "\n" not in msg
    assert isinstance(e.value, ValueError)


@pytest.mark.parametrize("row,needle", [
    ("0\tw.map\t18\t6\t2\t2\t15", "line 2 is not a MovingAI scenario row"),
    ("0\tw.map\t18\t6\ttwo\t2\t15\t3\t13.4", "line 2 is not a MovingAI scenario row"),
    ("0\tw.map\t32\t32\t2\t2\t15\t3\t13.4", "line 2 is for a 32x32 map, the map is 18x6"),
    ("0\tw.map\t18\t6\t2\t6\t15\t3\t13.4", "line 2: a start or goal cell lies outside the 18x6 map"),
    ("0\tw.map\t18\t6\t2\t2\t18\t3\t13.4", "outside the 18x6 map"),
])
def test_bad_scenario_rows_raise_one_clear_line(tmp_path, row, needle):
    (tmp_path / "bad.scen").write_text(f"version 1\n{row}\n")
    with pytest.raises(SceneError, match=needle):
        read_movingai_scen(tmp_path / "bad.scen", (6, 18), 1)


def test_missing_files_say_which(tmp_path):
    with pytest.raises(SceneError, match="cannot read map"):
        read_movingai_map(tmp_path / "none.map")
    with pytest.raises(SceneError, match="cannot read scenario"):
        read_movingai_scen(tmp_path / "none.scen", (6, 18), 1)
    (tmp_path / "bin.map").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(SceneError, match="cannot read map"):
        read_movingai_map(tmp_path / "bin.map")
