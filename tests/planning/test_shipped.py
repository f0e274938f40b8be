"""The checkpoint shipped in the package: it loads, and it plans held-out benchmark cases."""
import numpy as np

from lhd.planning.heat_planner import HeatDiffusionPlanner
from lhd.planning.learned import SHIPPED_CHECKPOINT, LearnedFieldProvider
from lhd.planning.problems import sample_case
from lhd.model.checkpoint import load_checkpoint


def test_shipped_checkpoint_loads_and_is_the_default():
    ck = load_checkpoint(SHIPPED_CHECKPOINT)
    assert ck.config.model.text_encoder == "minilm" and ck.step > 0
    assert (SHIPPED_CHECKPOINT / "model.safetensors").stat().st_size < 8e6
    assert LearnedFieldProvider().checkpoint == SHIPPED_CHECKPOINT


def test_shipped_model_plans_held_out_cases():
    planner = HeatDiffusionPlanner(LearnedFieldProvider())
    ok = [planner.plan(sample_case(f, v, 3, 0), seed=0).success
          for f in ("drop_region", "conveyor", "room", "shelf") for v in (0, 5)]
    assert np.mean(ok) >= 0.5, ok                 # measured 0.82 over 480 such cases; untrained: 0


def test_shipped_grounding_map_marks_the_instructed_objects_only():
    """The goal regions that gate arrival: they cover the instructed object's instances and
    not the other objects (measured on 48 such scenes: 0.998 of instances, 0.001 of others,
    2.3% of the map)."""
    from lhd.scenes.tasks import task_sources
    from lhd.geometry.grid import world_to_grid
    provider = LearnedFieldProvider()
    hits, others, area = [], [], []
    for f in ("drop_region", "conveyor", "room", "shelf"):
        for v in (0, 5):
            problem = sample_case(f, v, 6, 0)
            fields = provider.fields(problem.scene, problem.tasks)
            assert fields.goal_regions.shape == (len(fields.sources),) + fields.shape
            for i, task in enumerate(problem.tasks):
                region = fields.goal_regions[fields.target_of_robot[i]]
                cell = lambda p: tuple(np.round(world_to_grid(np.asarray(p)[None], region.shape)).astype(int)[0])
                hits += [region[cell(g)] for g in task_sources(problem.scene, task)]
                others += [region[cell(o.position)] for o in problem.scene.objects if o.kind not in task.instruction]
                area.append(region.mean())
    assert np.mean(hits) >= 0.95 and np.mean(others) <= 0.05 and np.max(area) < 0.05, \
        (np.mean(hits), np.mean(others), np.max(area))
    assert LearnedFieldProvider(goal_gate=False).fields(problem.scene, problem.tasks).goal_regions is None


def test_the_robust_checkpoint_loads_by_name_and_plans_a_dark_room():
    """minilm-64-robust (the default since 2026-12-24): on Dark renderings of held-out cases it plans what
    the old default, minilm-64, cannot (Table IV, Dark, 3 robots: 1.00 against 0.46)."""
    from dataclasses import replace
    from lhd.planning.learned import CLEAN_CHECKPOINT, ROBUST_CHECKPOINT
    from lhd.planning.problems import Problem
    from lhd.scenes.render import render
    robust = LearnedFieldProvider("minilm-64-robust")
    assert robust.checkpoint == ROBUST_CHECKPOINT and load_checkpoint(ROBUST_CHECKPOINT).config.model.input_norm == "image"
    ok = {}
    assert LearnedFieldProvider().checkpoint == ROBUST_CHECKPOINT
    for name, provider in (("robust", robust), ("clean", LearnedFieldProvider("minilm-64"))):
        planner = HeatDiffusionPlanner(provider)
        ok[name] = []
        for f in ("drop_region", "conveyor", "room", "shelf"):
            for v in (0, 5):
                p = sample_case(f, v, 3, 0)
                dark = Problem(replace(p.scene, image=render(p.scene.boxes, p.scene.objects, p.scene.shape, style="dark")),
                               p.starts, p.tasks)
                ok[name].append(planner.plan(dark, seed=0).success)
    assert LearnedFieldProvider("minilm-64").checkpoint == CLEAN_CHECKPOINT
    assert np.mean(ok["robust"]) >= 0.75 and np.mean(ok["clean"]) <= 0.5, ok       # measured 8/8 and 2/8


def test_blind_deblurring_plans_blurred_pictures_and_leaves_sharp_ones_alone():
    """LearnedFieldProvider(deblur=True), the default: a render blurred by 1.2 px (the camera-blur shift)
    is read deconvolved (15 of these 16 with the sixth fine-tune) and more teams arrive (measured 12/16
    against 9/16); a sharp render reaches the network as it is (no deconvolution on any of the 48)."""
    from dataclasses import replace
    from lhd.planning.problems import Problem
    from lhd.scenes.render import render
    sharp_first, raw = LearnedFieldProvider("minilm-64-robust"), LearnedFieldProvider("minilm-64-robust", deblur=False)
    assert "deblur=off" in raw.tag and "deblur" not in sharp_first.tag
    ok, deblurred = {"deblur": [], "raw": []}, []
    for f in ("drop_region", "conveyor", "room", "shelf"):
        for v in (1, 4, 7, 10):
            p = sample_case(f, v, 6, 0)
            assert np.array_equal(sharp_first.network_image(p.scene.image, p.scene.shape), p.scene.image)
            assert sharp_first.last_deblur_px == 0.0
            image = render(p.scene.boxes, p.scene.objects, p.scene.shape, style="blur")
            blurred = Problem(replace(p.scene, image=image), p.starts, p.tasks)
            for name, provider in (("deblur", sharp_first), ("raw", raw)):
                ok[name].append(HeatDiffusionPlanner(provider).plan(blurred, seed=0).success)
            deblurred.append(sharp_first.last_deblur_px > 0.0)
    assert sum(deblurred) >= 14, deblurred
    assert np.mean(ok["deblur"]) >= np.mean(ok["raw"]) + 0.15, ok         # measured 12/16 against 9/16


def test_cautious_obstacles_cover_the_wall_ends_of_a_picture_of_another_size():
    """A 300 x 220 picture of a held-out room (rendered at 300 x 300): its walls' edge cells lie off the
    working grid's lines and the robust head reads them at logits under 0. The default obstacle map
    (cautious_obstacles) takes those beside a wall as wall: it misses far fewer of the true wall cells
    than the head read at 0, adds few free cells, and the team plans where it did not (measured: 49 ->
    35 wall cells missed, 0 free added; 5/6 -> 6/6 robots arrived)."""
    from dataclasses import replace
    from PIL import Image
    from lhd.planning.problems import Problem
    from lhd.scenes.render import render
    p = sample_case("room", 0, 6, 0)
    picture = np.asarray(Image.fromarray(render(p.scene.boxes, p.scene.objects, (300, 300), seed=0))
                         .resize((300, 220), Image.BICUBIC))
    problem = Problem(replace(p.scene, image=picture), p.starts, p.tasks)
    cautious, plain = LearnedFieldProvider("minilm-64-robust"), LearnedFieldProvider("minilm-64-robust", obstacle_weak=0.0)
    assert "obstacle_weak=0" in plain.tag and "obstacle_weak" not in cautious.tag
    truth = p.scene.mask
    masks = {name: prov.obstacles(problem.scene) for name, prov in (("cautious", cautious), ("plain", plain))}
    missed = {name: int((truth & ~m).sum()) for name, m in masks.items()}
    assert missed["cautious"] <= missed["plain"] - 10 and (masks["plain"] & ~masks["cautious"]).sum() == 0, missed
    assert (masks["cautious"] & ~truth).sum() <= 3
    assert HeatDiffusionPlanner(cautious).plan(problem, seed=0).success


def test_the_checkpoint_without_augmentation_is_minilm_64_trained_on_clean_renders_only():
    """minilm-64-noaug (Table IV's "w/o Aug." row): minilm-64's network, data and first run with the 8
    symmetries only (augment "none"). It plans clean held-out cases and fails the Dark renderings it never
    saw (Table IV, 3 robots, 50 unseen layouts: Original 1.00, Dark 0.00)."""
    from dataclasses import replace
    from lhd.planning.learned import CLEAN_CHECKPOINT, checkpoint_path
    from lhd.planning.problems import Problem
    from lhd.scenes.render import render
    noaug, clean = load_checkpoint(checkpoint_path("minilm-64-noaug")), load_checkpoint(CLEAN_CHECKPOINT)
    assert noaug.config.augment == "none" and clean.config.augment == "paper"
    assert noaug.config.model == clean.config.model and noaug.config.data == clean.config.data
    planner = HeatDiffusionPlanner(LearnedFieldProvider("minilm-64-noaug"))
    ok = {"default": [], "dark": []}
    for f in ("drop_region", "conveyor", "room", "shelf"):
        p = sample_case(f, 5, 3, 0)
        for style in ok:
            image = render(p.scene.boxes, p.scene.objects, p.scene.shape, style=style)
            ok[style].append(planner.plan(Problem(replace(p.scene, image=image), p.starts, p.tasks), seed=0).success)
    assert np.mean(ok["default"]) >= 0.75 and np.mean(ok["dark"]) <= 0.25, ok


def _lookalike_goals(provider: LearnedFieldProvider, layouts) -> tuple[int, int]:
    """Over Table IV's Clutter pictures at 9 robots: (instructions whose goal map keeps a region away from
    every instance of the named object, instructions whose map has no region on one)."""
    from scipy import ndimage
    from lhd.evaluation.bench.experiments import FAMILIES, shifted_case
    from lhd.geometry.grid import cell_centres
    from lhd.scenes.instructions import parse_instruction
    off = missed = 0
    for i in layouts:
        p = shifted_case(FAMILIES[i % 4], i, 9, "clutter")
        texts = sorted({t.instruction for t in p.tasks})
        goals, _ = provider.ground(p.scene.image, texts)
        c = cell_centres(p.scene.shape)
        for k, text in enumerate(texts):
            inst = [o for o in p.scene.objects if o.kind == parse_instruction(text)]
            labels, n = ndimage.label(goals[k])
            near = [min(np.hypot(c[labels == r][:, 0] - o.x, c[labels == r][:, 1] - o.y).min() for o in inst) < 0.05
                    for r in range(1, n + 1)]
            off += not all(near)
            missed += not any(near)
    return off, missed


def test_the_object_checkpoint_drops_look_alikes_from_the_goal_maps():
    """minilm-64-object: the robust checkpoint with the object head, grown and fine-tuned (camera-touch,
    then camera-deblur). On Table IV's Clutter pictures (look-alikes in the objects' colours) its goal maps
    keep far fewer regions on look-alikes than the default's, without losing the instances (measured over
    the 50 layouts, 450 instructions: 8 against 21 with a look-alike region, 3 and 4 without the instance)."""
    from lhd.planning.learned import checkpoint_path
    ck = load_checkpoint(checkpoint_path("minilm-64-object"))
    assert ck.config.model.object_head > 0 and load_checkpoint(SHIPPED_CHECKPOINT).config.model.object_head == 0
    layouts = range(50)
    obj_off, obj_missed = _lookalike_goals(LearnedFieldProvider("minilm-64-object"), layouts)
    base_off, base_missed = _lookalike_goals(LearnedFieldProvider(), layouts)
    assert obj_off <= 0.6 * base_off and obj_missed <= base_missed + 3, (obj_off, obj_missed, base_off, base_missed)


def test_the_object_checkpoint_keeps_a_blurred_mug_in_its_goal_map():
    """A white mug blurred (1.2 px, the new blur shift) into the light floor: trained with its grounding
    held to the target before the gate (grounding_alone_weight), minilm-64-object's goal map lies on the
    mug where the default's has none or strays (measured over Table IV's first 30 layouts, 20 with a mug:
    10 against 5; before that term the object checkpoint's grounding lit 16-40 % of the floor)."""
    from lhd.evaluation.bench.experiments import FAMILIES, shifted_case
    from lhd.geometry.grid import cell_centres

    def on_the_mug(provider):
        hits = 0
        for i in range(30):
            p = shifted_case(FAMILIES[i % 4], i, 9, "blur")
            mugs = [o for o in p.scene.objects if o.kind == "mug"]
            if mugs:
                goals, _ = provider.ground(p.scene.image, ["go to the mug"])
                c = cell_centres(p.scene.shape)
                d = np.min([np.hypot(c[..., 0] - o.x, c[..., 1] - o.y) for o in mugs], axis=0)
                hits += bool(goals[0].any() and d[goals[0]].max() < 0.15)
        return hits
    obj, base = on_the_mug(LearnedFieldProvider("minilm-64-object")), on_the_mug(LearnedFieldProvider())
    assert obj >= base + 3, (obj, base)
