"""A scene seen by a camera at another height or turned: scale and rotation of the scene in the frame.

The frame is the workspace the planner works in; the scene appears in it through the similarity
T(p) = scale R(angle) p about the centre. The maps have no outer walls (the workspace's border is
the boundary), so where the frame shows more than the map (scale < 1, the corners of a turned map)
it shows more floor, free to drive on. The frame's true geometry is the scene's obstacles seen
through T, rasterised at the frame's cells (a cell is an obstacle where T^-1 of its centre lies in
a box) and written as cell boxes; objects keep their physical size (icons scale with T). The
picture is rendered at 4x the frame's resolution in the scene's own frame, warped through T and
area-averaged to the frame's grid, as a camera would record it. Never used in training.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy import ndimage

from lhd.geometry.grid import cell_centres
from lhd.scenes.geometry import Box, mask_to_boxes
from lhd.scenes.objects import ObjectInstance
from lhd.scenes.picture import resample_image
from lhd.scenes.render import icon_radius_units, render

def _to_scene(p: np.ndarray, scale: float, angle_deg: float) -> np.ndarray:
    """T^-1: frame positions (..., 2) -> the scene's own positions (units)."""
    t = np.deg2rad(angle_deg)
    c, s = np.cos(t), np.sin(t)
    x, y = p[..., 0] / scale, p[..., 1] / scale
    return np.stack([c * x + s * y, -s * x + c * y], axis=-1)


def frame_boxes(boxes: Sequence[Box], scale: float, angle_deg: float, shape: tuple[int, int] = (64, 64)) -> tuple[Box, ...]:
    """The scene's obstacles seen in the frame, as cell boxes of the frame's grid `shape` (beyond the
    map: open floor)."""
    q = _to_scene(cell_centres(shape), scale, angle_deg)
    blocked = np.zeros(shape, dtype=bool)
    for b in boxes:
        x0, y0, x1, y1 = b.bounds
        blocked |= (q[..., 0] >= x0) & (q[..., 0] <= x1) & (q[..., 1] >= y0) & (q[..., 1] <= y1)
    return tuple(mask_to_boxes(blocked))


def camera_picture(boxes: Sequence[Box], frame_objects: Sequence[ObjectInstance], scale: float, angle_deg: float,
                   shape: tuple[int, int] = (64, 64), seed: int = 0, oversample: int = 4) -> np.ndarray:
    """(H, W, 3) uint8: the picture of the scene (its boxes; objects given at their frame positions)
    that the frame `shape` records through T, rendered at `oversample` x and area-averaged. Beyond
    the map the frame sees walls (the room's surroundings, drawn as its walls are)."""
    fine = (shape[0] * oversample, shape[1] * oversample)
    q = _to_scene(cell_centres(fine), scale, angle_deg)                      # where each fine pixel looks
    reach = max(1.0, float(np.abs(q).max()))                                 # the scene's square the frame sees
    k = 1.0 / reach                                                          # scene units -> the canvas's
    canvas = [Box(b.cx * k, b.cy * k, b.w * k, b.h * k) for b in boxes]
    objects = [ObjectInstance(o.kind, *(k * _to_scene(np.array(o.position), scale, angle_deg))) for o in frame_objects]
    src = render(canvas, objects, fine, seed=seed, icon_radius=k * icon_radius_units(shape))   # physical size
    rows = (1 - k * q[..., 1]) / 2 * fine[0] - 0.5
    cols = (k * q[..., 0] + 1) / 2 * fine[1] - 0.5
    out = np.stack([ndimage.map_coordinates(src[..., ch].astype(np.float64), [rows, cols], order=1, mode="nearest")
                    for ch in range(3)], -1)
    return resample_image(np.clip(out, 0, 255).round().astype(np.uint8), shape)
