"""The planning page (`lhd app`): a local Gradio app over lhd.app.service.

Offline: no analytics, no share link, no web fonts, no server-side rendering; bound to 127.0.0.1
unless told otherwise; uploads capped at MAX_UPLOAD_BYTES by the server and checked again before
reading. Every handler turns bad input into a message on the page (never a traceback). Each browser
tab has its own scene, robots and result (gr.State).
"""
from __future__ import annotations

import functools
import logging
import traceback

from lhd.app.service import (COORDINATIONS, DISPLAY_SIDE, FIELDS, MAX_UPLOAD_BYTES, ROW_HEADERS, VIEWS, AppError,
                             PlanningService, benchmark, click, environment, fields_for, parse_instructions,
                             picture, uploaded)

environment()
import gradio as gr  # noqa: E402

from lhd.config import PlannerConfig  # noqa: E402
from lhd.scenes.families import FAMILIES  # noqa: E402
from lhd.scenes.render import STYLES  # noqa: E402

log = logging.getLogger("lhd.app")
RADIUS = PlannerConfig().robot.radius
INTRO = ("**lhd**: plan a robot team from a picture and one instruction per robot. Choose a scene, "
         "**click on the picture to place each robot** (click a robot to remove it), write one instruction per "
         "robot (line 1 for robot 0; the objects list helps), then **Plan**.")


def _message(text: str, error: bool = False) -> str:
    return f"**Problem:** {text}" if error else text


def _guard(fn):
    """Run a handler; AppError becomes its message, anything else a short message (logged in full)."""
    @functools.wraps(fn)                                  # gradio reads fn's signature (SelectData, Progress)
    def wrapped(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except AppError as e:
            return fn.on_error(str(e))
        except Exception as e:                            # noqa: BLE001  the page must keep serving
            log.error("handler %s failed:\n%s", fn.__name__, traceback.format_exc())
            return fn.on_error(f"internal error ({type(e).__name__}: {e})")
    return wrapped


def build(service: PlanningService) -> gr.Blocks:
    """The page's Blocks, bound to `service`."""
    families = list(FAMILIES)
    with gr.Blocks(title="lhd: plan a robot team", analytics_enabled=False, delete_cache=(600, 3600)) as page:
        scene_s, starts_s, result_s = gr.State(None), gr.State([]), gr.State(None)
        gr.Markdown(INTRO)
        with gr.Row():
            with gr.Column(scale=1, min_width=280):
                source = gr.Radio(["benchmark scene", "my picture"], value="benchmark scene", label="scene",
                                  elem_id="source")
                with gr.Group(visible=True) as bench_box:
                    family = gr.Dropdown(families, value="room", label="family", elem_id="family")
                    variant = gr.Slider(0, 11, value=3, step=1, label="variant", elem_id="variant")
                    style = gr.Dropdown(list(STYLES), value="default", label="style", elem_id="style")
                with gr.Group(visible=False) as upload_box:
                    image_file = gr.File(label="picture (PNG or JPEG)", file_types=["image"], elem_id="picture")
                    mask_file = gr.File(label="obstacle mask (optional, same size; dark = obstacle)",
                                        file_types=["image"], elem_id="mask")
                field = gr.Radio(list(FIELDS), value="learned", label="score field", elem_id="field")
                views = gr.Dropdown([str(v) for v in VIEWS], value="1", label="views (learned field)",
                                    elem_id="views")
                seed = gr.Number(0, precision=0, label="seed", elem_id="seed")
                coordination = gr.Dropdown(list(COORDINATIONS), value=COORDINATIONS[0] if COORDINATIONS else None,
                                           label="coordination", visible=bool(COORDINATIONS), elem_id="coordination")
            with gr.Column(scale=2):
                canvas = gr.Image(label="click to place a robot, click a robot to remove it", interactive=False,
                                  type="numpy", format="png", elem_id="canvas", height=DISPLAY_SIDE,
                                  buttons=[])
                with gr.Row():
                    robots_md = gr.Markdown("no robots yet", elem_id="robots")
                    clear = gr.Button("remove all robots", elem_id="clear", size="sm", scale=0)
                with gr.Row():
                    objects = gr.Dropdown([], label="objects in the scene", elem_id="objects", scale=2)
                    add = gr.Button("add 'go to' this object for the next robot", elem_id="add", scale=1)
                instructions = gr.Textbox(label="instructions, one line per robot (line 1 for robot 0)", lines=4,
                                          elem_id="instructions")
                plan_btn = gr.Button("Plan", variant="primary", elem_id="plan")
                message = gr.Markdown("", elem_id="message")
        with gr.Row():
            animation = gr.Image(label="the plan", type="filepath", interactive=False, elem_id="animation",
                                 format="gif")
            with gr.Column():
                summary = gr.Dataframe(headers=ROW_HEADERS, interactive=False, elem_id="summary", wrap=True)
                downloads = gr.File(label="downloads: plan.json, plan.png, plan.gif, plan.csv", file_count="multiple",
                                    interactive=False, elem_id="downloads")
        with gr.Row():
            with gr.Column(scale=1):
                field_robot = gr.Dropdown([], label="score field of robot", elem_id="field-robot")
                field_level = gr.Slider(0, PlannerConfig().heat.num_levels - 1, value=10, step=1,
                                        label="noise level (0 = smallest sigma)", elem_id="field-level")
            field_img = gr.Image(label="score field", type="filepath", interactive=False, elem_id="field-image",
                                 scale=2)

        # -- handlers ----------------------------------------------------------------------------
        def robots_text(starts):
            if not starts:
                return "no robots yet"
            return f"{len(starts)} robot{'s' * (len(starts) != 1)}: " + ", ".join(
                f"{i} ({x:.2f}, {y:.2f})" for i, (x, y) in enumerate(starts))

        def show_scene(scene, note=""):
            fields = fields_for(scene)
            kinds = service.objects(scene)
            listed = ", ".join(kinds) if kinds else "none found"
            return (scene, [], picture(scene, [], RADIUS), robots_text([]),
                    gr.update(choices=kinds, value=kinds[0] if kinds else None),
                    gr.update(choices=list(fields), value=fields[0]),
                    _message(note or f"scene **{scene.name}**, objects: {listed}"))

        scene_outputs = [scene_s, starts_s, canvas, robots_md, objects, field, message]

        def load_benchmark(fam, var, sty):
            return show_scene(benchmark(fam, int(var), sty))
        load_benchmark.on_error = lambda m: [gr.update()] * 6 + [_message(m, True)]

        def load_upload(img, mask):
            if img is None:
                return [gr.update()] * 6 + [_message("upload a picture (PNG or JPEG)")]
            scene = uploaded(img, mask)
            note = "" if mask else (" (no mask: the learned field finds the walls; obstacles and goals are "
                                    "not validated)")
            return show_scene(scene, f"your picture **{scene.name}** ({scene.shape[1]}x{scene.shape[0]})" + note)
        load_upload.on_error = load_benchmark.on_error

        def on_source(src):
            bench = src == "benchmark scene"
            return gr.update(visible=bench), gr.update(visible=not bench)

        def on_click(scene, starts, evt: gr.SelectData):
            if scene is None:
                raise AppError("choose a scene first")
            starts = click(scene, starts, evt.index[0], evt.index[1], RADIUS)
            return starts, picture(scene, starts, RADIUS), robots_text(starts), ""
        on_click.on_error = lambda m: [gr.update()] * 3 + [_message(m, True)]

        def on_clear(scene):
            if scene is None:
                raise AppError("choose a scene first")
            return [], picture(scene, [], RADIUS), robots_text([]), ""
        on_clear.on_error = on_click.on_error

        def on_add(kind, text):
            if not kind:
                raise AppError("no object chosen")
            lines = [ln for ln in (text or "").splitlines() if ln.strip()]
            return "\n".join(lines + [f"go to the {kind}"]), ""
        on_add.on_error = lambda m: [gr.update(), _message(m, True)]

        def on_plan(scene, starts, text, field_name, views_v, seed_v, coord, previous, progress=gr.Progress()):
            if scene is None:
                raise AppError("choose a scene first")
            lines = parse_instructions(text, len(starts))
            progress(0.1, desc="planning")
            result = service.plan(scene, starts, lines, field_name, int(views_v), int(seed_v or 0), coord or None,
                                  previous)
            ok = sum(r.success for r in result.plan.robots)
            note = (f"{ok}/{result.plan.num_robots} robots succeeded, team success: **{result.plan.success}**, "
                    f"planning {result.plan.timings['total']:.2f} s ({result.plan.planner})")
            from lhd.cli.main import validation_note
            if validation_note(result.plan):
                note += f"; note: {validation_note(result.plan)}"
            robots = gr.update(choices=[(f"{r.robot}: {r.instruction}", r.robot) for r in result.plan.robots],
                               value=0)
            yield (result, str(result.paths["gif"]), result.rows(), None, robots, _message(note))
            progress(0.8, desc="writing plan.png and plan.csv")
            paths = service.finish(result)
            yield (result, gr.update(), gr.update(), [str(paths[k]) for k in ("json", "png", "gif", "csv")],
                   gr.update(), gr.update())
        on_plan.on_error = lambda m: [gr.update()] * 5 + [_message(m, True)]

        def on_field(result, robot, level):
            if result is None:
                return None, gr.update()
            return str(service.field_figure(result, int(robot), int(level))), gr.update()
        on_field.on_error = lambda m: [gr.update(), _message(m, True)]

        @functools.wraps(on_plan)
        def plan_guarded(*args, **kwargs):
            try:
                yield from on_plan(*args, **kwargs)
            except AppError as e:
                yield on_plan.on_error(str(e))
            except Exception as e:                        # noqa: BLE001
                log.error("plan failed:\n%s", traceback.format_exc())
                yield on_plan.on_error(f"internal error ({type(e).__name__}: {e})")

        bench_inputs = [family, variant, style]
        page.load(_guard(load_benchmark), bench_inputs, scene_outputs)
        for c in bench_inputs:
            c.input(_guard(load_benchmark), bench_inputs, scene_outputs, api_name=False)
        source.input(on_source, source, [bench_box, upload_box], api_name=False)
        image_file.upload(_guard(load_upload), [image_file, mask_file], scene_outputs, api_name="load_picture")
        mask_file.upload(_guard(load_upload), [image_file, mask_file], scene_outputs, api_name=False)
        canvas.select(_guard(on_click), [scene_s, starts_s], [starts_s, canvas, robots_md, message], api_name=False,
                      show_progress="hidden")
        add.click(_guard(on_add), [objects, instructions], [instructions, message], api_name=False)
        clear.click(_guard(on_clear), [scene_s], [starts_s, canvas, robots_md, message], api_name=False,
                    show_progress="hidden")
        plan_btn.click(plan_guarded, [scene_s, starts_s, instructions, field, views, seed, coordination, result_s],
                       [result_s, animation, summary, downloads, field_robot, message], api_name=False).then(
            _guard(on_field), [result_s, field_robot, field_level], [field_img, message], api_name=False)
        for c in (field_robot, field_level):
            c.input(_guard(on_field), [result_s, field_robot, field_level], [field_img, message], api_name=False)

        # the same planning as the Plan button, for scripts (benchmarks/app_load.py): a benchmark scene,
        # starts "x,y;x,y" in units and one instruction per line; returns (plan.json path, summary rows)
        def api_plan(fam, var, sty, starts_text, text, field_name, views_v, seed_v):
            scene = benchmark(fam, int(var), sty)
            try:
                starts = [tuple(float(v) for v in p.split(",")) for p in starts_text.split(";") if p.strip()]
            except ValueError:
                raise AppError(f"starts {starts_text!r} are not x,y;x,y") from None
            result = service.plan(scene, starts, parse_instructions(text, len(starts)), field_name, int(views_v),
                                  int(seed_v))
            return str(result.paths["json"]), result.rows(), ""
        api_plan.on_error = lambda m: [None, None, _message(m, True)]
        api_in = [gr.Textbox(visible=False) for _ in range(8)]
        api_out = [gr.Textbox(visible=False), gr.Dataframe(visible=False), gr.Markdown(visible=False)]
        api_btn = gr.Button(visible=False)
        api_btn.click(_guard(api_plan), api_in, api_out, api_name="plan_scene")
    return page


def theme():
    """Gradio's default theme with system fonts (nothing fetched from a font CDN)."""
    return gr.themes.Default(font=["ui-sans-serif", "system-ui", "sans-serif"],
                             font_mono=["ui-monospace", "monospace"])


def serve(host: str = "127.0.0.1", port: int = 7860, checkpoint: str | None = None, block: bool = True):
    """Warm the planner, build the page and serve it on host:port (offline). Returns the Blocks."""
    service = PlanningService(checkpoint)
    service.warm_up()
    page = build(service)
    page.queue(default_concurrency_limit=1)
    page.launch(server_name=host, server_port=port, share=False, inbrowser=False, max_file_size=MAX_UPLOAD_BYTES,
                allowed_paths=[str(service.root)], ssr_mode=False, quiet=True, prevent_thread_lock=not block,
                theme=theme(), footer_links=[], show_error=False, pwa=False, mcp_server=False, enable_monitoring=False)
    return page
