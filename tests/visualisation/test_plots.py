import numpy as np
import pytest
from PIL import Image

from lhd.heat.oracle import OracleFieldProvider
from lhd.planning.heat_planner import HeatDiffusionPlanner
from lhd.planning.interface import Task
from lhd.planning.problems import sample_case
from lhd.visualisation.plots import (GIF_FRAME_MS, GIF_HOLD_MS, animate_plan, plot_fields, plot_plan, robot_colours,
                                     scale_bar_metres)


def test_plan_png_gif_and_field_figure(tmp_path):
    problem = sample_case("conveyor", 1, 3, 0)
    plan = HeatDiffusionPlanner().plan(problem)
    plot_plan(problem.scene, plan, tmp_path / "p.png")
    animate_plan(problem.scene, plan, tmp_path / "p.gif", frames=8)
    with Image.open(tmp_path / "p.png") as im:
        assert im.size[0] > 300 and np.array(im).std() > 10
    with Image.open(tmp_path / "p.gif") as im:                  # a real delay per frame, read back
        assert im.n_frames == 8 and im.info["loop"] == 0
        delays = []
        for k in range(im.n_frames):
            im.seek(k)
            delays.append(im.info["duration"])
            if k in (0, im.n_frames - 1):
                frame = np.array(im.convert("RGB"), dtype=int)
                if k == 0:
                    first = frame
        assert delays == [GIF_FRAME_MS] * 7 + [GIF_HOLD_MS] and GIF_FRAME_MS > 0
        assert np.abs(frame - first).sum() > 0                   # the robots moved
    f = OracleFieldProvider().fields(problem.scene, [Task(instruction="go to the " + problem.scene.objects[0].kind)])
    plot_fields(problem.scene, f.sigma, f.score[:, 0], [0, 10, 19], tmp_path / "f.png", f.insulated)
    with Image.open(tmp_path / "f.png") as im:
        assert im.size[0] > im.size[1] * 2


@pytest.mark.parametrize("n", [3, 10, 30, 64])
def test_robot_colours_stay_distinct_for_many_robots(n):
    c = np.array(robot_colours(n))[:, :3]
    d = np.linalg.norm(c[:, None] - c[None], axis=-1) + 9 * np.eye(n)
    assert len(c) == n and d.min() >= 0.25


@pytest.mark.parametrize("width,bar", [(18.0, 2.0), (36.0, 5.0), (512.0, 100.0), (1.2, 0.2)])
def test_scale_bar_is_a_round_length_near_a_fifth_of_the_width(width, bar):
    assert scale_bar_metres(width) == pytest.approx(bar)


def test_plan_png_marks_a_failed_robot_in_red(tmp_path):
    """A robot that fails ends in a red X (the legend's 'failed'); a team that succeeds has none."""
    from dataclasses import replace
    problem = sample_case("room", 3, 2, 0)
    plan = HeatDiffusionPlanner().plan(problem)
    assert plan.success
    failed = replace(plan, robots=(replace(plan.robots[0], success=False), plan.robots[1]))

    def red(path):
        a = np.array(Image.open(path).convert("RGB"), dtype=int)
        return int(((a[..., 0] > 230) & (a[..., 1] < 30) & (a[..., 2] < 30)).sum())
    plot_plan(problem.scene, plan, tmp_path / "ok.png")
    plot_plan(problem.scene, failed, tmp_path / "failed.png")
    assert red(tmp_path / "failed.png") > red(tmp_path / "ok.png") + 20


def test_field_figure_draws_the_grounding_head_first_where_its_logits_are(tmp_path):
    problem = sample_case("conveyor", 1, 3, 0)
    f = OracleFieldProvider().fields(problem.scene, [Task(instruction="go to the " + problem.scene.objects[0].kind)])
    plot_fields(problem.scene, f.sigma, f.score[:, 0], [0], tmp_path / "plain.png", f.insulated)
    drawn = []
    for corner in ((slice(4, 16), slice(4, 16)), (slice(48, 60), slice(48, 60))):
        logits = np.full((64, 64), -8.0)
        logits[corner] = 6.0
        path = tmp_path / f"g{len(drawn)}.png"
        plot_fields(problem.scene, f.sigma, f.score[:, 0], [0], path, f.insulated, grounding=(logits, logits > 0))
        with Image.open(path) as im:
            drawn.append(np.array(im.convert("RGB"), dtype=int))
    with Image.open(tmp_path / "plain.png") as im:
        plain_width = im.size[0]
    a, b = drawn
    assert a.shape == b.shape and a.shape[1] > 1.6 * plain_width          # one panel more
    half = a.shape[1] // 2
    assert np.abs(a[:, :half] - b[:, :half]).sum() > 0                      # the grounding panel follows the logits
    np.testing.assert_array_equal(a[:, half + 10:], b[:, half + 10:])       # the field's panel does not
