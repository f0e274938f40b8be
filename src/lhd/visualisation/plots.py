"""Figures: plans as PNG and animated GIF, score fields as quiver over heat maps (one drawing code
path for the command line, the API and the app)."""
from __future__ import annotations

import functools
import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from scipy.special import expit  # noqa: E402

from lhd.io import atomic_write_bytes  # noqa: E402
from lhd.planning.interface import Plan  # noqa: E402
from lhd.planning.trajectory import resample_uniform  # noqa: E402
from lhd.geometry.grid import cell_centres  # noqa: E402
from lhd.scenes.scene import Scene  # noqa: E402

TAB = [plt.get_cmap("tab10")(i) for i in range(10)]


@functools.lru_cache(maxsize=8)
def _palette(n: int) -> tuple[tuple[float, float, float, float], ...]:
    """tab10, then greedily the colour of a 9^3 RGB grid (luminance 0.2..0.8: readable under
    black or white text, visible on the map) farthest from all chosen so far."""
    g = np.linspace(0, 1, 9)
    grid = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    lum = grid @ np.array([0.299, 0.587, 0.114])
    grid = grid[(lum > 0.2) & (lum < 0.8)]
    chosen = [np.array(c[:3]) for c in TAB]
    dist = np.min(np.linalg.norm(grid[:, None] - np.array(chosen)[None], axis=-1), axis=1)
    while len(chosen) < n:
        k = int(np.argmax(dist))
        chosen.append(grid[k])
        dist = np.minimum(dist, np.linalg.norm(grid - grid[k], axis=-1))
    return tuple((float(c[0]), float(c[1]), float(c[2]), 1.0) for c in chosen[:n])


def robot_colours(n: int) -> list[tuple[float, float, float, float]]:
    """n RGBA colours, one per robot: tab10, then the farthest-apart colours in RGB; any two of the
    first 64 differ by at least 0.25 (RGB distance), so 30+ robots stay distinguishable."""
    return list(_palette(max(n, 10))[:n])


def _text_colour(c) -> str:
    """Black or white, whichever reads on the colour c."""
    return "k" if 0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2] > 0.55 else "w"


def _save(fig, path: str | Path, dpi: int = 120) -> None:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def _figsize(scene: Scene, side: float) -> tuple[float, float]:
    """(width, height) inches of a figure whose longer side is `side`, in the workspace's aspect."""
    ws = scene.workspace
    return side * ws.half_width, side * ws.half_height + 0.4


def _base(ax, scene: Scene) -> None:
    ax.imshow(scene.image, extent=scene.workspace.extent, origin="upper", interpolation="nearest")
    for b in scene.boxes:
        x0, y0, x1, y1 = b.bounds
        ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="k", lw=0.6, alpha=0.6))
    xmin, xmax, ymin, ymax = scene.workspace.extent
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])


def scale_bar_metres(width_m: float) -> float:
    """A round length (1, 2 or 5 times a power of ten metres) near a fifth of the width."""
    target = width_m / 5
    k = 10.0 ** np.floor(np.log10(target))
    return float(max(m * k for m in (1, 2, 5) if m * k <= target))


def _scale_bar(ax, scene: Scene, fontsize: float = 8) -> None:
    """A bar of scale_bar_metres in the lower left, labelled in metres."""
    from mpl_toolkits.axes_grid1.anchored_artists import AnchoredSizeBar
    ws = scene.workspace
    m = scale_bar_metres(ws.size_m[0])
    label = f"{m:g} m"
    ax.add_artist(AnchoredSizeBar(ax.transData, m / ws.metres_per_unit, label, "lower left", pad=0.3, sep=2,
                                  color="k", frameon=True, size_vertical=0.012 * ws.half_height,
                                  fontproperties={"size": fontsize}))


def _number(ax, xy, i: int, colour, radius: float, fontsize: float, **kw):
    """Robot i's disc of `radius` (units) at xy, its number written on it."""
    disc = plt.Circle(tuple(xy), radius, color=colour, ec="k", lw=0.5, zorder=4, **kw)
    ax.add_patch(disc)
    text = ax.text(*xy, str(i), ha="center", va="center", fontsize=fontsize, color=_text_colour(colour),
                   zorder=5, fontweight="bold", **kw)
    return disc, text


def _fits(bbox, placed, frame) -> bool:
    return (frame.contains(bbox.x0, bbox.y0) and frame.contains(bbox.x1, bbox.y1)
            and not any(bbox.overlaps(b) for b in placed))


def _goal_labels(fig, ax, plan: Plan, cols, fontsize: float, radius: float) -> None:
    """Beside each goal star, 'i: instruction' where it fits (right, left, above, below), else 'i' alone:
    no label overlaps another, a star, a start disc (radius in units) or the border."""
    renderer = fig.canvas.get_renderer()
    frame = ax.get_window_extent(renderer)
    placed = []
    for r in plan.robots:                    # the stars and the numbered start discs are obstacles to labels
        if r.goal is not None:
            x, y = ax.transData.transform(r.goal)
            placed.append(matplotlib.transforms.Bbox([[x - 5, y - 5], [x + 5, y + 5]]))
        (x0, y0), (x1, y1) = ax.transData.transform(np.array(r.start) + [[-radius, -radius], [radius, radius]])
        placed.append(matplotlib.transforms.Bbox([[x0, y0], [x1, y1]]))
    offsets = ((8, 0, "left", "center"), (-8, 0, "right", "center"), (0, 8, "center", "bottom"),
               (0, -8, "center", "top"))
    for r, c in zip(plan.robots, cols):
        if r.goal is None:
            continue
        named = not r.instruction.startswith("goal (")        # a goal position has no words to show
        for text in ((f"{r.robot}: {r.instruction}",) if named else ()) + (str(r.robot),):
            for dx, dy, ha, va in offsets:
                t = ax.annotate(text, r.goal, xytext=(dx, dy), textcoords="offset points", ha=ha, va=va,
                                fontsize=fontsize, zorder=6, color="k",
                                bbox=dict(boxstyle="round,pad=0.15", fc=(1, 1, 1, 0.75), ec=c, lw=0.8))
                bb = t.get_window_extent(renderer)
                if _fits(bb, placed, frame):
                    placed.append(bb)
                    break
                t.remove()
            else:
                continue
            break


def _legend(fig, failed: bool) -> None:
    from matplotlib.lines import Line2D
    grey = (0.5, 0.5, 0.5)
    handles = [Line2D([], [], ls="", marker="o", ms=9, mfc=grey, mec="k", label="start (robot number)"),
               Line2D([], [], ls="", marker="o", ms=9, mfc="none", mec=grey, mew=1.5, label="end"),
               Line2D([], [], ls="", marker="*", ms=12, mfc=grey, mec="k", label="goal")]
    if failed:
        handles.append(Line2D([], [], ls="--", color=grey, marker="X", ms=8, mfc="r", mec="k", label="failed"))
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=8, frameon=False,
               bbox_to_anchor=(0.5, -0.01))


def plot_plan(scene: Scene, plan: Plan, path: str | Path, radius: float = 0.05) -> None:
    """plan.png: the map, each robot's path in its colour (dashed and ending in a red X when it failed),
    its start disc with its number, its end ring, its goal star with 'number: instruction' where the
    label fits, a legend and a scale bar in metres. radius in units."""
    fig, ax = plt.subplots(figsize=_figsize(scene, 6))
    _base(ax, scene)
    cols = robot_colours(plan.num_robots)
    fontsize = 7 if plan.num_robots <= 20 else 5.5
    for r, c in zip(plan.robots, cols):
        wp = r.waypoints
        ax.plot(wp[:, 1], wp[:, 2], "-" if r.success else "--", color=c, lw=1.6, zorder=3)
        _number(ax, r.start, r.robot, c, radius, fontsize)
        ax.add_patch(plt.Circle(tuple(wp[-1, 1:]), radius, fill=False, ec=c, lw=1.5, zorder=4))
        if not r.success:
            ax.plot(*wp[-1, 1:], marker="X", ms=9, mfc="r", mec="k", zorder=6, ls="")
        if r.goal is not None:
            ax.plot(*r.goal, marker="*", ms=13, color=c, mec="k", mew=0.8, zorder=5)
    _scale_bar(ax, scene)
    ok = sum(r.success for r in plan.robots)
    ax.set_title(f"{scene.name}: {ok}/{plan.num_robots} robots succeeded, "
                 f"{plan.timings.get('total', 0):.2f} s planning")
    _legend(fig, failed=ok < plan.num_robots)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    _goal_labels(fig, ax, plan, cols, fontsize, radius)
    _save(fig, path)


@functools.lru_cache(maxsize=4)
def _bold_font(pixels: int):
    """matplotlib's bold sans font as a PIL font of `pixels` height (the figures' font)."""
    from matplotlib import font_manager
    from PIL import ImageFont
    return ImageFont.truetype(font_manager.findfont("DejaVu Sans:bold"), pixels)


def animation_frames(scene: Scene, plan: Plan, radius: float = 0.05, frames: int = 60,
                     dpi: int = 80) -> tuple[list[np.ndarray], float]:
    """(RGB frames (H, W, 3) uint8, seconds of plan time per frame): robots as numbered discs of
    `radius` (units) moving along their paths on a uniform clock, goal stars, the clock in the title.
    matplotlib draws the map once and the trails and clock per frame; PIL draws the discs and numbers."""
    from PIL import Image, ImageDraw
    times, pos = plan.times(), plan.positions()
    dt = max(times[-1] / max(frames - 1, 1), 1e-6)
    t, p = resample_uniform(times, pos, dt)
    cols = robot_colours(plan.num_robots)
    fig, ax = plt.subplots(figsize=_figsize(scene, 4), dpi=dpi)
    _base(ax, scene)
    _scale_bar(ax, scene, fontsize=7)
    for r, c in zip(plan.robots, cols):
        if r.goal is not None:
            ax.plot(*r.goal, marker="*", ms=9, color=c, mec="k", mew=0.5)
    ax.set_title(" ", fontsize=9)                                              # room for the clock
    fig.tight_layout()
    trails = [ax.plot([], [], "-", color=c, lw=1.0, alpha=0.7, animated=True)[0] for c in cols]
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    width, height = canvas.get_width_height()
    xy = ax.transData.transform(p.reshape(-1, 2)).reshape(p.shape)             # display pixels, y up
    xy[..., 1] = height - xy[..., 1]                                           # PIL: y down
    rad = max(abs(ax.transData.transform([radius, 0])[0] - ax.transData.transform([0, 0])[0]), 3.0)
    font = _bold_font(max(int(round(1.1 * rad)), 7))
    clock_font = _bold_font(int(round(9 * dpi / 72)))
    top = ax.get_window_extent()
    clock_at = ((top.x0 + top.x1) / 2, height - top.y1 - 2)
    fills = [tuple(int(255 * v) for v in c[:3]) for c in cols]
    inks = [(0, 0, 0) if _text_colour(c) == "k" else (255, 255, 255) for c in cols]
    images = []
    for k in range(len(t)):
        canvas.restore_region(background)
        for i, trail in enumerate(trails):
            trail.set_data(p[:k + 1, i, 0], p[:k + 1, i, 1])
            ax.draw_artist(trail)
        # the canvas's RGBA buffer read in place, its alpha dropped in PIL (one copy; a numpy view of
        # the RGB channels was copied twice, 0.7 ms a frame)
        frame = Image.frombuffer("RGBA", (width, height), canvas.buffer_rgba(), "raw", "RGBA", 0, 1).convert("RGB")
        draw = ImageDraw.Draw(frame)
        draw.text(clock_at, f"t = {t[k]:4.1f} s of {t[-1]:.1f} s", fill=(0, 0, 0), font=clock_font, anchor="mb")
        for i, r in enumerate(plan.robots):
            x, y = xy[k, i]
            draw.ellipse((x - rad, y - rad, x + rad, y + rad), fill=fills[i], outline=(0, 0, 0))
            draw.text((x, y), str(r.robot), fill=inks[i], font=font, anchor="mm")
        images.append(np.asarray(frame))
    plt.close(fig)
    return images, dt


GIF_FRAME_MS = 80      # each frame's delay in plan.gif (ms); the last frame is held for GIF_HOLD_MS
GIF_HOLD_MS = 1500


def animate_plan(scene: Scene, plan: Plan, path: str | Path, radius: float = 0.05, frames: int = 60) -> None:
    """plan.gif: animation_frames at GIF_FRAME_MS per frame, the last held GIF_HOLD_MS, looping."""
    from PIL import Image
    images, _ = animation_frames(scene, plan, radius, frames)
    first = Image.fromarray(images[0]).quantize(colors=255, method=Image.Quantize.MEDIANCUT)
    rest = [Image.fromarray(im).quantize(palette=first, dither=Image.Dither.NONE) for im in images[1:]]
    out = io.BytesIO()
    durations = [GIF_FRAME_MS] * (len(images) - 1) + [GIF_HOLD_MS]
    first.save(out, format="GIF", save_all=True, append_images=rest, duration=durations, loop=0,
               disposal=1, optimize=False)
    atomic_write_bytes(path, out.getvalue())


def plot_fields(scene: Scene, sigma: np.ndarray, score: np.ndarray, levels, path: str | Path,
                insulated: np.ndarray | None = None, title: str = "", stride: int = 2,
                grounding: tuple[np.ndarray, np.ndarray] | None = None) -> None:
    """Quiver of the normalised score over log|score| heat map at the chosen levels.

    score (L, H, W, 2) units^-1 for one instruction. grounding: (goal logits (H, W), kept goal regions
    (H, W) bool) of a learned field's grounding head, drawn first: where the network places the
    instructed object (sigmoid of the logits) and, outlined, the regions the planner keeps as goals.
    """
    levels = list(levels)
    w, h = _figsize(scene, 4)
    panels = len(levels) + (grounding is not None)
    fig, axes = plt.subplots(1, panels, figsize=(w * panels, h))
    axes = np.atleast_1d(axes)
    c = cell_centres(score.shape[1:3])
    extent = scene.workspace.extent
    if grounding is not None:
        logits, regions = grounding
        ax, axes = axes[0], axes[1:]
        _base(ax, scene)
        p = expit(np.asarray(logits, dtype=float))
        rgba = np.zeros(p.shape + (4,))
        rgba[..., 0], rgba[..., 3] = 1.0, 0.8 * p          # red, as opaque as the head is sure
        ax.imshow(rgba, extent=extent, origin="upper", interpolation="nearest")
        if np.any(regions):
            cc = cell_centres(regions.shape)
            ax.contour(cc[..., 0], cc[..., 1], regions.astype(float), levels=[0.5], colors="c", linewidths=1.2)
        ax.set_title(f"grounding: {int(np.sum(regions > 0))} goal cells kept, peak p = {p.max():.2f}")
    for ax, lvl in zip(axes, levels):
        s = score[lvl]
        mag = np.linalg.norm(s, axis=-1)
        _base(ax, scene)
        ax.imshow(np.log10(mag * sigma[lvl] + 1e-6), extent=extent, origin="upper", cmap="magma", alpha=0.55)
        if insulated is not None:
            ax.imshow(np.ma.masked_where(~insulated, insulated), extent=extent, origin="upper", cmap="gray",
                      alpha=0.35, vmin=0, vmax=1)
        n = s / np.maximum(mag[..., None], 1e-12)
        sl = (slice(None, None, stride), slice(None, None, stride))
        ax.quiver(c[sl][..., 0], c[sl][..., 1], n[sl][..., 0], n[sl][..., 1], color="w", scale=40, width=0.004)
        ax.set_title(f"level {lvl}: sigma = {sigma[lvl]:.3f}")
    if title:
        fig.suptitle(title)
    _save(fig, path)
