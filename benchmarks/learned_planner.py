"""The learned planner (score network from image + instruction) against the oracle, on held-out data.

Sections (each resumable: results are appended to benchmarks/results/learned.jsonl):

  heldout      the 12 benchmark variants of each family x --cases random cases at 3, 6, 9 robots,
               learned and oracle planners on the same cases (never in the training data)
  unseen       --unseen random layouts per family (a seed stream the training never draws), 6 robots
  reachability two identical objects, one sealed in a walled pocket; robot 0 is sent to that
               object among N - 1 others (50 trials at N = 3, 6, 9): share of those robots that
               reach the reachable instance
  paraphrases  held-out cases at 6 robots with the HELD_OUT_PARAPHRASES instead of templates
  shifts       held-out cases (case 0 of every variant) at --shift-robots (default 6) rendered with the
               paper's test shifts (Light, Dark, Texture, Clutter) and lhd's camera shifts (blur, JPEG
               quality 30, sensor noise, vignette, lamp spot; the scene at 0.8x and 1.25x in the frame,
               turned by 5 degrees: lhd.scenes.camera, new cases on the frame's geometry, the oracle
               planned on them too); none of them used in training
  pictures     one scene as pictures of other sizes: the 64x64 render, the same scene rendered at
               300x300 and stored as a 300x220 picture (non-square pixels; the extent 18 x 18 m), and
               rendered at 1080x1080, stored as a 1920x1080 JPEG (quality 90); 20 cases (variants 0-4 of
               each family, case 0) at 6 robots, the learned planner on each picture
  latency      warm (model loaded, text embeddings cached), 64x64: 9 robots with 9 different
               instructions, 30 robots with 30 different instructions; breakdown network /
               sampling / validation

    python benchmarks/learned_planner.py                           # everything
    python benchmarks/learned_planner.py --sections latency        # one part
    python benchmarks/learned_planner.py --checkpoint runs/x       # another checkpoint
"""
from __future__ import annotations

import argparse
import io
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import Results, failure_counts, run_cases  # noqa: E402

from lhd.io import atomic_write_bytes, atomic_write_text  # noqa: E402
from lhd.heat.oracle import OracleFieldProvider  # noqa: E402
from lhd.planning.heat_planner import HeatDiffusionPlanner
from lhd.planning.interface import Problem, Task  # noqa: E402
from lhd.planning.learned import LearnedFieldProvider  # noqa: E402
from lhd.planning.problems import (CLEARANCE, EXTENT, SEPARATION, reachability_case, sample_case,  # noqa: E402
                                   unseen_case)
from lhd.scenes.families import NUM_VARIANTS, variant_boxes  # noqa: E402
from lhd.scenes.instructions import HELD_OUT_PARAPHRASES, TEMPLATES, parse_instruction  # noqa: E402
from lhd.scenes.objects import CATALOGUE, ObjectInstance  # noqa: E402
from lhd.scenes.scene import make_scene, sample_free_points  # noqa: E402
from lhd.scenes.render import CAMERA_STYLES  # noqa: E402

FAMILIES = ("drop_region", "conveyor", "room", "shelf")
SECTIONS = ("heldout", "unseen", "reachability", "paraphrases", "shifts", "pictures", "latency")
GEOMETRIC = {"scale0.8": (0.8, 0.0), "scale1.25": (1.25, 0.0), "rotate5": (1.0, 5.0)}   # (scale, degrees)
STYLES = ("light", "dark", "texture", "clutter") + CAMERA_STYLES + tuple(GEOMETRIC)
PICTURES = ("64x64", "300x220", "1920x1080.jpg")


_ORACLE = OracleFieldProvider()     # also the oracle planner's: the check's heat solves are its cache


def paraphrased(problem: Problem, offset: int) -> Problem:
    tasks = tuple(Task(instruction=HELD_OUT_PARAPHRASES[(i + offset) % len(HELD_OUT_PARAPHRASES)]
                       .format(obj=parse_instruction(t.instruction))) for i, t in enumerate(problem.tasks))
    return Problem(problem.scene, problem.starts, tasks)


def restyled(problem: Problem, style: str, seed: int) -> Problem:
    """The same case with its image rendered in a test-time style."""
    from dataclasses import replace
    from lhd.scenes.render import render
    sc = problem.scene
    return Problem(replace(sc, image=render(sc.boxes, sc.objects, sc.shape, seed=seed, style=style)),
                   problem.starts, problem.tasks)


def camera_problem(family: str, variant: int, n: int, scale: float, angle_deg: float) -> Problem:
    """Case 0 of (family, variant) seen at `scale` and turned by `angle_deg` (lhd.scenes.camera): the
    starts and goals drawn by the benchmark's protocol on the frame's geometry, the picture the camera's."""
    import zlib
    from dataclasses import replace
    from lhd.planning.problems import case_on_boxes
    from lhd.scenes.camera import camera_picture, frame_boxes
    from lhd.scenes.families import variant_params
    boxes = variant_boxes(family, variant)
    rng = np.random.default_rng([0, zlib.crc32(family.encode()), variant, n, 0, 5])
    centre = None
    if family == "room":
        c = np.array(variant_params(family, variant)[:2], dtype=float)
        t = np.deg2rad(angle_deg)
        centre = scale * np.array([np.cos(t) * c[0] - np.sin(t) * c[1], np.sin(t) * c[0] + np.cos(t) * c[1]])
    p = case_on_boxes(frame_boxes(boxes, scale, angle_deg), n, rng, 64, f"{family}-{variant}-camera", 0, centre)
    image = camera_picture(boxes, p.scene.objects, scale, angle_deg, seed=0)
    return Problem(replace(p.scene, image=image), p.starts, p.tasks)


def shifted_problem(style: str, family: str, variant: int, n: int) -> Problem:
    """Case 0 of (family, variant) with n robots under a test shift (a render style or GEOMETRIC)."""
    if style in GEOMETRIC:
        return camera_problem(family, variant, n, *GEOMETRIC[style])
    return restyled(sample_case(family, variant, n, 0), style, 0)


def picture_problem(picture: str, family: str, variant: int, n: int = 6) -> Problem:
    """Case 0 of (family, variant) with its image as the picture named in PICTURES (grid 64 x 64)."""
    from dataclasses import replace
    from PIL import Image
    from lhd.scenes.render import render
    p = sample_case(family, variant, n, 0)
    sc = p.scene
    if picture == "300x220":
        img = Image.fromarray(render(sc.boxes, sc.objects, (300, 300), seed=0)).resize((300, 220), Image.BICUBIC)
        image = np.asarray(img)
    elif picture == "1920x1080.jpg":
        img = Image.fromarray(render(sc.boxes, sc.objects, (1080, 1080), seed=0)).resize((1920, 1080), Image.BICUBIC)
        buf = io.BytesIO()
        img.save(buf, format="JPEG", quality=90)
        image = np.asarray(Image.open(buf).convert("RGB"))
    else:
        image = sc.image
    return Problem(replace(sc, image=image), p.starts, p.tasks)


def latency_case(n: int, case: int) -> Problem:
    """n robots with n different instructions on a benchmark variant (objects repeat past 12 kinds)."""
    fam = FAMILIES[case % 4]
    rng = np.random.default_rng([11, n, case])
    boxes = variant_boxes(fam, case % NUM_VARIANTS)
    pts = sample_free_points(boxes, 2 * n, rng, CLEARANCE, SEPARATION, EXTENT)
    kinds = [CATALOGUE[i % len(CATALOGUE)].name for i in range(n)]
    objs = tuple(ObjectInstance(k, *map(float, p)) for k, p in zip(kinds, pts[n:]))
    scene = make_scene(boxes, (64, 64), objs, f"{fam}-latency", seed=case)
    texts = [TEMPLATES[(i // len(CATALOGUE) + case) % len(TEMPLATES)].format(obj=k) for i, k in enumerate(kinds)]
    return Problem(scene, pts[:n], tuple(Task(instruction=t) for t in texts))


def summarise(rows, key="success"):
    return float(np.mean([r[key] for r in rows])) if rows else float("nan")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sections", nargs="+", default=list(SECTIONS), choices=SECTIONS)
    p.add_argument("--checkpoint", default=None, help="default: the shipped checkpoint")
    p.add_argument("--cases", type=int, default=10, help="cases per variant (heldout)")
    p.add_argument("--robots", type=int, nargs="+", default=[3, 6, 9], help="team sizes (heldout)")
    p.add_argument("--unseen", type=int, default=30, help="unseen layouts per family")
    p.add_argument("--trials", type=int, default=50, help="reachability trials per N")
    p.add_argument("--latency-cases", type=int, default=20)
    p.add_argument("--shift-robots", type=int, nargs="+", default=[6], help="team sizes (shifts)")
    p.add_argument("--styles", nargs="+", default=list(STYLES), choices=STYLES, help="shifts run (shifts)")
    p.add_argument("--planners", nargs="+", default=["learned", "oracle"], choices=["learned", "oracle"],
                   help="which planners run (the report shows whatever is stored)")
    p.add_argument("--views", type=int, default=None,
                   help="learned field: test-time symmetric views (default: the provider's)")
    p.add_argument("--region-floor", type=float, default=None,
                   help="learned field: drop goal regions under this share of the strongest (default: the provider's)")
    p.add_argument("--obstacle-weak", type=float, default=None,
                   help="learned field: obstacle logit over which a cell beside a predicted obstacle is one too "
                        "(default: the provider's; 0: the head read at 0 alone)")
    p.add_argument("--no-flat-field", action="store_true",
                   help="learned field: feed the picture without dividing out its uneven light")
    p.add_argument("--no-deblur", action="store_true",
                   help="learned field: feed the picture without the blind deconvolution (LearnedFieldProvider.sharpest)")
    p.add_argument("--out", default="benchmarks/results")
    args = p.parse_args()
    out = Path(args.out)
    res = Results(out / "learned.jsonl")
    kw = {k: v for k, v in (("views", args.views), ("region_floor", args.region_floor),
                            ("obstacle_weak", args.obstacle_weak)) if v is not None}
    kw.update({"flat_field": False} if args.no_flat_field else {})
    kw.update({"deblur": False} if args.no_deblur else {})
    learned = HeatDiffusionPlanner(LearnedFieldProvider(args.checkpoint, **kw))
    oracle = HeatDiffusionPlanner(_ORACLE)
    # rows are keyed by what produced them: the learned planner's by checkpoint and views, the
    # oracle's by the checkpoint whose cases it shares
    otag, ltag = str(learned.provider.checkpoint), learned.provider.tag
    tags = {learned.name: ltag, oracle.name: otag}
    both = [pl for pl, name in ((learned, "learned"), (oracle, "oracle")) if name in args.planners]
    only_learned = [learned] if "learned" in args.planners else []
    lines = [f"checkpoint: {shown_path(otag)}, views: {learned.provider.views}, "
             f"region floor: {learned.provider.region_floor:g}, obstacle weak: {learned.provider.obstacle_weak:g}, "
             f"flat field: {learned.provider.flat_field}, "
             f"deblur: {learned.provider.deblur}", ""]
    try:
        if "heldout" in args.sections:
            for planner in both:
                run_cases(planner, [(f"heldout|{planner.name}|{tags[planner.name]}|{f}|{n}|{v}|{c}",
                                     {"section": "heldout", "ck": tags[planner.name], "family": f, "robots": n, "variant": v, "case": c},
                                     (lambda f=f, n=n, v=v, c=c: (sample_case(f, v, n, c), c)))
                                    for n in args.robots for f in FAMILIES for v in range(NUM_VARIANTS)
                                    for c in range(args.cases)], res, f"heldout {planner.name}")
        if "unseen" in args.sections:
            for planner in both:
                run_cases(planner, [(f"unseen|{planner.name}|{tags[planner.name]}|{f}|{i}",
                                     {"section": "unseen", "ck": tags[planner.name], "family": f, "robots": 6, "layout": i},
                                     (lambda f=f, i=i: (unseen_case(f, i, 6), i)))
                                    for f in FAMILIES for i in range(args.unseen)], res, f"unseen {planner.name}")
        if "reachability" in args.sections:
            for planner in both:
                run_cases(planner, [(f"reach|{planner.name}|{tags[planner.name]}|{n}|{t}",
                                     {"section": "reachability", "ck": tags[planner.name], "robots": n, "trial": t,
                                      "family": FAMILIES[t % 4]},
                                     (lambda n=n, t=t: (reachability_case(FAMILIES[t % 4], n, t), t)))
                                    for n in (3, 6, 9) for t in range(args.trials)], res, f"reachability {planner.name}")
        if "paraphrases" in args.sections and only_learned:
            run_cases(learned, [(f"para|{learned.name}|{ltag}|{f}|{v}|{c}",
                                 {"section": "paraphrases", "ck": ltag, "family": f, "robots": 6, "variant": v, "case": c},
                                 (lambda f=f, v=v, c=c: (paraphrased(sample_case(f, v, 6, c), c), c)))
                                for f in FAMILIES for v in range(NUM_VARIANTS) for c in range(3)], res, "paraphrases")
        if "shifts" in args.sections:
            for planner in both:
                styles = [st for st in args.styles if planner is learned or st in GEOMETRIC]
                run_cases(planner, [(f"shift|{planner.name}|{tags[planner.name]}|{st}|{f}|{v}" + ("" if n == 6 else f"|n{n}"),
                                     {"section": "shifts", "ck": tags[planner.name], "style": st, "family": f,
                                      "robots": n, "variant": v, "case": 0},
                                     (lambda st=st, f=f, v=v, n=n: (shifted_problem(st, f, v, n), 0)))
                                    for n in args.shift_robots for st in styles for f in FAMILIES
                                    for v in range(NUM_VARIANTS)], res, f"shifts {planner.name}")
        if "pictures" in args.sections and only_learned:
            run_cases(learned, [(f"picture|{learned.name}|{ltag}|{pic}|{f}|{v}",
                                 {"section": "pictures", "ck": ltag, "picture": pic, "family": f, "robots": 6,
                                  "variant": v, "case": 0},
                                 (lambda pic=pic, f=f, v=v: (picture_problem(pic, f, v), 0)))
                                for pic in PICTURES for f in FAMILIES for v in range(5)], res, "pictures")
        if "latency" in args.sections and only_learned:
            for n in (9, 30):
                warm = latency_case(n, 0)
                learned.provider.encoder.encode([t.instruction for t in warm.tasks])
                learned.plan(warm, seed=0)                                    # warm-up: first call
                run_cases(learned, [(f"latency|{learned.name}|{ltag}|{n}|{c}",
                                     {"section": "latency", "ck": ltag, "robots": n, "case": c},
                                     (lambda n=n, c=c: _cached(learned, latency_case(n, c), c)))
                                    for c in range(args.latency_cases)], res, f"latency n={n}")
    except KeyboardInterrupt:
        print("\ninterrupted: results so far are kept; run the same command again to resume", file=sys.stderr)
    rows = [r for r in res.rows.values() if r.get("ck") == tags.get(r.get("planner"))]
    lines += report(rows, learned.name, oracle.name)
    text = "\n".join(lines)
    print(text)
    atomic_write_text(out / "learned_planner.md", text + "\n")
    plot(rows, learned.name, oracle.name, out / "learned_planner.png")
    print(f"wrote {out / 'learned_planner.md'} and {out / 'learned_planner.png'}")


def shown_path(path) -> str:
    """A path as the report prints it: relative to the repository when it lies inside it, else as given."""
    root = Path(__file__).resolve().parent.parent
    try:
        return Path(path).resolve().relative_to(root).as_posix()
    except ValueError:
        return str(path)


def _cached(planner, problem, seed):
    """Latency is measured with the text embeddings cached (the issue's 'warm')."""
    planner.provider.encoder.encode([t.instruction for t in problem.tasks])
    return problem, seed


def report(rows, lname, oname) -> list[str]:
    out = []

    def sel(**kw):
        return [r for r in rows if all(r.get(k) == v for k, v in kw.items())]

    if sel(section="heldout"):
        out += ["## Held-out benchmark variants (team success, same cases for both planners)", "",
                "| family | robots | cases | learned | oracle | difference | learned median time s | learned failures |",
                "|---|---|---|---|---|---|---|---|"]
        for n in (3, 6, 9):
            for f in FAMILIES + ("all",):
                kw = {} if f == "all" else {"family": f}
                lr, orr = sel(section="heldout", planner=lname, robots=n, **kw), sel(section="heldout", planner=oname, robots=n, **kw)
                if not lr:
                    continue
                t = np.median([r["planning_time_s"] for r in lr if "planning_time_s" in r])
                out.append(f"| {f} | {n} | {len(lr)} | {summarise(lr):.3f} | {summarise(orr):.3f} | "
                           f"{summarise(lr) - summarise(orr):+.3f} | {t:.3f} | "
                           f"{failure_counts(lr)} |")
        out.append("")
    if sel(section="unseen"):
        out += ["## Unseen random layouts, 6 robots (team success)", "", "| family | layouts | learned | oracle |",
                "|---|---|---|---|"]
        for f in FAMILIES + ("all",):
            kw = {} if f == "all" else {"family": f}
            lr, orr = sel(section="unseen", planner=lname, **kw), sel(section="unseen", planner=oname, **kw)
            out.append(f"| {f} | {len(lr)} | {summarise(lr):.3f} | {summarise(orr):.3f} |")
        out.append("")
    if sel(section="reachability"):
        out += ["## Reachability: one of two apples sealed in a pocket", "",
                "| robots | trials | learned: apple robot reaches the open apple | learned team success | "
                "oracle: apple robot | oracle team success |", "|---|---|---|---|---|---|"]
        for n in (3, 6, 9):
            lr, orr = sel(section="reachability", planner=lname, robots=n), sel(section="reachability", planner=oname, robots=n)
            if not lr:
                continue
            first = lambda rr: float(np.mean([r["robot_success"][0] if "robot_success" in r else 0.0 for r in rr]))
            out.append(f"| {n} | {len(lr)} | {first(lr):.3f} | {summarise(lr):.3f} | {first(orr):.3f} | {summarise(orr):.3f} |")
        out.append("")
    if sel(section="paraphrases"):
        pr = sel(section="paraphrases", planner=lname)
        keys = {(r["family"], r["variant"], r["case"]) for r in pr}
        base = [r for r in sel(section="heldout", planner=lname, robots=6) if (r["family"], r["variant"], r["case"]) in keys]
        out += ["## Held-out paraphrases (6 robots, the same cases)", "", "| instructions | cases | team success |",
                "|---|---|---|", f"| templates | {len(base)} | {summarise(base):.3f} |",
                f"| held-out paraphrases | {len(pr)} | {summarise(pr):.3f} |",
                f"| difference | | {summarise(pr) - summarise(base):+.3f} |", ""]
    for n in sorted({r["robots"] for r in sel(section="shifts")}):
        base = [r for r in sel(section="heldout", planner=lname, robots=n) if r["case"] == 0]
        out += [f"## Test-time visual shifts ({n} robots, case 0 of every variant)", "",
                "| rendering | cases | team success | oracle on the same cases |", "|---|---|---|---|",
                f"| default | {len(base)} | {summarise(base):.3f} | |"]
        for st in STYLES:
            rr = sel(section="shifts", style=st, planner=lname, robots=n)
            if rr:
                orr = sel(section="shifts", style=st, planner=oname, robots=n)
                out.append(f"| {st} | {len(rr)} | {summarise(rr):.3f} | {summarise(orr):.3f} |" if orr else
                           f"| {st} | {len(rr)} | {summarise(rr):.3f} | |")
        out.append("")
    if sel(section="pictures"):
        out += ["## One scene as pictures of other sizes (6 robots, 20 cases)", "",
                "| picture | cases | team success | robots that arrived |", "|---|---|---|---|"]
        for pic in PICTURES:
            rr = sel(section="pictures", picture=pic)
            arrived = np.mean([np.mean(r["robot_success"]) for r in rr if "robot_success" in r]) if rr else np.nan
            out.append(f"| {pic} | {len(rr)} | {summarise(rr):.3f} | {arrived:.3f} |")
        out.append("")
    if sel(section="latency"):
        out += ["## Latency, warm, 64x64 (median s over cases)", "",
                "| robots | instructions | cases | total | network | sampling | validation | team success |",
                "|---|---|---|---|---|---|---|---|"]
        for n in (9, 30):
            lr = [r for r in sel(section="latency", robots=n) if "timings" in r]
            if not lr:
                continue
            med = lambda k: float(np.median([r["timings"].get(k, np.nan) for r in lr]))
            out.append(f"| {n} | {n} different | {len(lr)} | {med('total'):.3f} | {med('fields'):.3f} | "
                       f"{med('sampling'):.3f} | {med('validation'):.3f} | {summarise(lr):.3f} |")
        out.append("")
    return out


def show_legend_or_note(ax, note: str, **legend_kw) -> None:
    """The panel's legend, or `note` in its middle when the run stored nothing it plots."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**legend_kw)
    else:
        ax.text(0.5, 0.5, note, ha="center", va="center", transform=ax.transAxes, color="grey")


def plot(rows, lname, oname, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for planner, style in ((lname, "o-"), (oname, "s--")):
        for f in FAMILIES:
            xs = [n for n in (3, 6, 9) if any(r for r in rows if r["section"] == "heldout" and r["planner"] == planner
                                              and r["family"] == f and r["robots"] == n)]
            ys = [summarise([r for r in rows if r["section"] == "heldout" and r["planner"] == planner
                             and r["family"] == f and r["robots"] == n]) for n in xs]
            if xs:
                axes[0].plot(xs, ys, style, label=f"{f} ({planner.split('-')[-1]})")
    axes[0].set_xlabel("robots")
    axes[0].set_ylabel("team success")
    axes[0].set_ylim(0, 1.02)
    axes[0].grid(alpha=0.3)
    show_legend_or_note(axes[0], "no held-out rows in this run", fontsize=7)
    axes[0].set_title("held-out benchmark variants")
    lat = [r for r in rows if r["section"] == "latency" and "timings" in r]
    for i, n in enumerate((9, 30)):
        rr = [r for r in lat if r["robots"] == n]
        if rr:
            bottom = 0.0
            for k, c in (("fields", "tab:blue"), ("sampling", "tab:orange"), ("validation", "tab:green")):
                v = float(np.median([r["timings"][k] for r in rr]))
                axes[1].bar(i, v, bottom=bottom, color=c, label=k if i == 0 else None)
                bottom += v
    axes[1].set_xticks([0, 1], ["9 robots", "30 robots"])
    axes[1].set_ylabel("median planning time (s)")
    show_legend_or_note(axes[1], "no latency rows in this run")
    axes[1].set_title("latency breakdown (network = fields)")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


if __name__ == "__main__":
    main()
