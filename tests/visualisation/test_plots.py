import numpy as np
from PIL import Image

from lhd.heat.oracle import OracleFieldProvider
from lhd.planning.heat_planner import HeatDiffusionPlanner
from lhd.planning.interface import Task
from lhd.planning.problems import sample_case
from lhd.visualisation.plots import animate_plan, plot_fields, plot_plan


def test_plan_png_gif_and_field_figure(tmp_path):
    problem = sample_case("conveyor", 1, 3, 0)
    plan = HeatDiffusionPlanner().plan(problem)
    plot_plan(problem.scene, plan, tmp_path / "p.png")
    animate_plan(problem.scene, plan, tmp_path / "p.gif", frames=8)
    with Image.open(tmp_path / "p.png") as im:
        assert im.size[0] > 300 and np.array(im).std() > 10
    with Image.open(tmp_path / "p.gif") as im:
        assert im.n_frames >= 8
    f = OracleFieldProvider().fields(problem.scene, [Task(instruction="go to the " + problem.scene.objects[0].kind)])
    plot_fields(problem.scene, f.sigma, f.score[:, 0], [0, 10, 19], tmp_path / "f.png", f.insulated)
    with Image.open(tmp_path / "f.png") as im:
        assert im.size[0] > im.size[1] * 2
