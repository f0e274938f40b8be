"""The planning page in a real headless browser (Playwright + Debian's chromium): `lhd app` started
on a free port, robots placed by clicks, instructions typed, Plan clicked."""
import json
import shutil

import jsonschema
import pytest

pytestmark = pytest.mark.slow

playwright = pytest.importorskip("playwright")
if shutil.which("chromium") is None:
    pytest.skip("no chromium on PATH (.ci/run installs it: apt-get install -y chromium)", allow_module_level=True)

from lhd.app.driver import Page, browser, running_app  # noqa: E402
from lhd.schemas import plan_schema  # noqa: E402


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    log = tmp_path_factory.mktemp("app") / "app.log"
    with running_app(log=log) as (url, proc), browser() as b:
        yield url, b, proc
    assert "Traceback" not in log.read_text()        # every bad input was handled as a message


def test_three_robots_clicked_typed_and_planned(app):
    url, b, _ = app
    page = Page(b, url)
    for fx, fy in ((0.2, 0.8), (0.8, 0.2), (0.25, 0.3)):         # room variant 3: a room each, clear of walls
        robots = page.click_picture(fx, fy)
    assert robots.startswith("3 robots: 0 (-0.60, -0.60), 1 (0.60, 0.60), 2 (-0.50, 0.40)")
    page.instructions(["go to the apple", "head over to the pear", "go to the banana"])
    page.plan()
    page.wait_downloads()
    rows = page.summary_rows()
    assert [r[:2] for r in rows] == [["0", "go to the apple"], ["1", "head over to the pear"],
                                     ["2", "go to the banana"]]
    assert all(r[2] in ("yes", "no") and float(r[3]) > 0 for r in rows)
    plan = json.loads(page.download("plan.json").read_text())
    jsonschema.validate(plan, plan_schema())
    assert [r["instruction"] for r in plan["robots"]] == [r[1] for r in rows]
    assert plan["robots"][0]["start"] == pytest.approx([-0.6, -0.6], abs=0.01)
    csv = page.download("plan.csv").read_text().splitlines()
    assert csv[0] == "robot,t,x,y" and len(csv) == 1 + sum(len(r["waypoints"]) for r in plan["robots"])
    assert page.hosts == {url.split("/")[2]}                      # offline: nothing but the app itself


def test_a_robot_on_a_wall_is_a_message_and_the_page_keeps_working(app):
    url, b, proc = app
    page = Page(b, url)
    page.click_picture(0.2, 0.8)
    page.click_picture(0.5, 0.5)                                   # the centre of the cross of walls
    page.instructions(["go to the apple", "go to the pear"])
    page.page.locator("#plan").click()
    page.wait_text("#message", "Problem")
    assert "start of robot 1" in page.text("#message") and "obstacle" in page.text("#message")
    assert "Traceback" not in page.page.content()
    assert page.click_picture(0.5, 0.5).startswith("1 robot: 0 (-0.60, -0.60)")    # click it again: removed
    page.instructions(["go to the apple"])
    page.plan()
    page.wait_downloads()
    assert len(page.summary_rows()) == 1 and proc.poll() is None


def test_an_upload_that_is_not_an_image_is_a_message(app, tmp_path):
    url, b, _ = app
    page = Page(b, url)
    page.page.locator("#source label", has_text="my picture").click()
    (tmp_path / "notes.png").write_text("not an image")
    page.page.locator("#picture input[type=file]").set_input_files(str(tmp_path / "notes.png"))
    page.wait_text("#message", "Problem")
    assert "is not a PNG or JPEG image" in page.text("#message")


def test_two_tabs_planning_at_once_get_their_own_results(app):
    url, b, _ = app
    one, two = Page(b, url), Page(b, url)
    one.click_picture(0.2, 0.8)
    for fx, fy in ((0.8, 0.2), (0.25, 0.3)):
        two.click_picture(fx, fy)
    one.instructions(["go to the apple"])
    two.instructions(["go to the pear", "go to the banana"])
    one.page.locator("#plan").click()
    two.page.locator("#plan").click()
    one.wait_downloads()
    two.wait_downloads()
    assert [r[1] for r in one.summary_rows()] == ["go to the apple"]
    assert [r[1] for r in two.summary_rows()] == ["go to the pear", "go to the banana"]
    assert one.animation_src() != two.animation_src()


def test_an_uploaded_picture_alone_lists_the_objects_found_and_plans(app, tmp_path):
    """Room variant 3's image without a mask: the objects list is what the network finds; two robots
    clicked and planned by the learned field; 'remove all robots' clears the picture."""
    from PIL import Image
    from lhd.scenes.scene import benchmark_scene
    url, b, _ = app
    Image.fromarray(benchmark_scene("room", 3).image).save(tmp_path / "room.png")
    page = Page(b, url)
    page.page.locator("#source label", has_text="my picture").click()
    page.page.locator("#picture input[type=file]").set_input_files(str(tmp_path / "room.png"))
    page.wait_text("#message", "your picture")
    assert "not validated" in page.text("#message")
    page.click_picture(0.2, 0.8)
    page.click_picture(0.8, 0.2)
    page.page.locator("#clear").click()
    page.wait_text("#robots", "no robots yet")
    page.click_picture(0.2, 0.8)
    page.click_picture(0.8, 0.2)
    page.page.locator("#add").click()                              # the first object found, for robot 0
    page.page.wait_for_function("document.querySelector('#instructions textarea').value.startsWith('go to the')")
    first = page.page.locator("#instructions textarea").input_value().strip()
    page.instructions([first, "go to the pear"])
    page.plan()
    page.wait_downloads()
    rows = page.summary_rows()
    assert [r[1] for r in rows] == [first, "go to the pear"]
    assert "reached" not in {r[4] for r in rows}                    # no goal positions: nothing judged reached
    assert "image only" in page.text("#message")
