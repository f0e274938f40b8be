"""Figures: plans as PNG and animated GIF, score fields as quiver over heat maps."""
from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import imageio.v2 as imageio  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from lhd.io import atomic_write_bytes  # noqa: E402
from lhd.planning.interface import Plan  # noqa: E402
from lhd.planning.trajectory import resample_uniform  # noqa: E402
from lhd.geometry.grid import cell_centres  # noqa: E402
from lhd.scenes.scene import Scene  # noqa: E402

def _colours(n: int):
    cmap = plt.get_cmap("tab10" if n <= 10 else "hsv")
    return [cmap(i if n <= 10 else i / n) for i in range(n)]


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


def plot_plan(scene: Scene, plan: Plan, path: str | Path, radius: float = 0.05) -> None:
    """Map, trajectories, start dots and goal markers; failed robots dashed."""
    fig, ax = plt.subplots(figsize=_figsize(scene, 6))
    _base(ax, scene)
    cols = _colours(plan.num_robots)
    for r, c in zip(plan.robots, cols):
        wp = r.waypoints
        ax.plot(wp[:, 1], wp[:, 2], "-" if r.success else "--", color=c, lw=1.6)
        ax.add_patch(plt.Circle(r.start, radius, color=c, alpha=0.9))
        if r.goal is not None:
            ax.plot(*r.goal, marker="*", ms=13, color=c, mec="k", mew=0.8)
        ax.add_patch(plt.Circle(tuple(wp[-1, 1:]), radius, fill=False, ec=c, lw=1.2))
    ok = sum(r.success for r in plan.robots)
    ax.set_title(f"{scene.name}: {ok}/{plan.num_robots} robots succeeded, "
                 f"{plan.timings.get('total', 0):.2f} s")
    _save(fig, path)


def animate_plan(scene: Scene, plan: Plan, path: str | Path, radius: float = 0.05, frames: int = 60,
                 fps: int = 15) -> None:
    """Animated GIF of the robots moving along their trajectories (uniform clock)."""
    times, pos = plan.times(), plan.positions()
    dt = max(times[-1] / frames, 1e-6)
    t, p = resample_uniform(times, pos, dt)
    cols = _colours(plan.num_robots)
    images = []
    fig, ax = plt.subplots(figsize=_figsize(scene, 4))
    for k in range(len(t)):
        ax.clear()
        _base(ax, scene)
        for i, c in enumerate(cols):
            ax.plot(p[:k + 1, i, 0], p[:k + 1, i, 1], "-", color=c, lw=1.0, alpha=0.7)
            ax.add_patch(plt.Circle(tuple(p[k, i]), radius, color=c))
            g = plan.robots[i].goal
            if g is not None:
                ax.plot(*g, marker="*", ms=9, color=c, mec="k", mew=0.5)
        ax.set_title(f"t = {t[k]:.1f} s")
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=70)
        buf.seek(0)
        images.append(imageio.imread(buf))
    plt.close(fig)
    out = io.BytesIO()
    imageio.mimsave(out, images, format="GIF", duration=1.0 / fps, loop=0)
    atomic_write_bytes(path, out.getvalue())


def plot_fields(scene: Scene, sigma: np.ndarray, score: np.ndarray, levels, path: str | Path,
                insulated: np.ndarray | None = None, title: str = "", stride: int = 2) -> None:
    """Quiver of the normalised score over log|score| heat map at the chosen levels.

    score (L, H, W, 2) units^-1 for one instruction.
    """
    levels = list(levels)
    w, h = _figsize(scene, 4)
    fig, axes = plt.subplots(1, len(levels), figsize=(w * len(levels), h))
    axes = np.atleast_1d(axes)
    c = cell_centres(score.shape[1:3])
    for ax, lvl in zip(axes, levels):
        s = score[lvl]
        mag = np.linalg.norm(s, axis=-1)
        _base(ax, scene)
        extent = scene.workspace.extent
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
