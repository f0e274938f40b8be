"""Top-down RGB rendering of a scene: floor, obstacles and goal-object icons.

Styles: "default" (randomised palette, the training look) and the paper's four
test domain shifts "light", "dark", "texture" and "clutter".
"""
from __future__ import annotations

from typing import Literal, Sequence

import numpy as np
from scipy import ndimage

from lhd.geometry.grid import cell_centres, cell_size
from lhd.scenes.geometry import Box, rasterise_boxes
from lhd.scenes.objects import ObjectInstance, kind

Style = Literal["default", "light", "dark", "texture", "clutter"]
STYLES = ("default", "light", "dark", "texture", "clutter")


def icon_mask(shape: str, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Pixels of an icon; (u, v) are coordinates in icon radii, v pointing up."""
    r = np.hypot(u, v)
    if shape == "disk":
        return r <= 1.0
    if shape == "ring":
        return (r <= 1.0) & (r >= 0.5)
    if shape == "square":
        return (np.abs(u) <= 0.85) & (np.abs(v) <= 0.85)
    if shape == "frame":
        return (np.maximum(np.abs(u), np.abs(v)) <= 0.95) & (np.maximum(np.abs(u), np.abs(v)) >= 0.55)
    if shape == "diamond":
        return np.abs(u) + np.abs(v) <= 1.0
    if shape == "triangle":
        return (v >= -0.8) & (v <= 1.0 - 1.8 * np.abs(u))
    if shape == "cross":
        return ((np.abs(u) <= 0.35) | (np.abs(v) <= 0.35)) & (r <= 1.05)
    if shape == "star":
        ang = np.arctan2(v, u)
        return r <= 0.55 + 0.45 * np.cos(5 * ang) ** 2
    if shape == "crescent":
        return (r <= 1.0) & (np.hypot(u - 0.45, v - 0.3) > 0.75)
    if shape == "cluster":
        return (np.hypot(u, v - 0.45) <= 0.5) | (np.hypot(u - 0.45, v + 0.3) <= 0.5) | (np.hypot(u + 0.45, v + 0.3) <= 0.5)
    if shape == "pair":
        return (np.hypot(u - 0.5, v + 0.2) <= 0.5) | (np.hypot(u + 0.5, v + 0.2) <= 0.5) | ((np.abs(u) <= 0.15) & (v > 0) & (v < 1))
    if shape == "hollow":
        return (r <= 1.0) & ~((np.abs(u) <= 0.45) & (np.abs(v) <= 0.45))
    raise ValueError(f"unknown icon shape {shape!r}")


def _smooth_noise(rng, shape, scale: float) -> np.ndarray:
    n = ndimage.gaussian_filter(rng.normal(size=shape), sigma=max(shape) * scale)
    return n / (np.abs(n).max() + 1e-9)


def render(boxes: Sequence[Box], objects: Sequence[ObjectInstance], shape: tuple[int, int],
           seed: int = 0, style: Style = "default", icon_radius: float = 0.06) -> np.ndarray:
    """(H, W, 3) uint8 image of the scene, image-oriented (row 0 at y = +1)."""
    if style not in STYLES:
        raise ValueError(f"unknown render style {style!r}; choose one of: {', '.join(STYLES)}")
    rng = np.random.default_rng(seed)
    h, w = shape
    floor = np.array([rng.uniform(150, 215), rng.uniform(150, 210), rng.uniform(140, 200)])
    wall = np.array([rng.uniform(30, 90), rng.uniform(30, 90), rng.uniform(40, 100)])
    img = np.ones((h, w, 3)) * floor
    img += 12.0 * _smooth_noise(rng, shape, 0.08)[..., None]
    if rng.random() < 0.5 or style == "texture":             # floor tiles
        period = max(4, int(round(h / rng.choice([6, 8, 10]))))
        rr, cc = np.mgrid[0:h, 0:w]
        img[((rr % period) == 0) | ((cc % period) == 0)] *= 0.9
    if style == "texture":
        img += 35.0 * rng.normal(size=shape)[..., None] * np.array([1.0, 0.9, 0.8])
        img += 30.0 * _smooth_noise(rng, shape, 0.03)[..., None]
    occ = rasterise_boxes(boxes, shape)
    shade = 1.0 + 0.15 * _smooth_noise(rng, shape, 0.05)[..., None]
    img[occ] = (wall * shade[occ])
    edge = occ & ~ndimage.binary_erosion(occ)
    img[edge] *= 0.7
    if style == "clutter":                                     # distractor blobs on the floor
        c = cell_centres(shape)
        for _ in range(int(rng.integers(6, 12))):
            p = rng.uniform(-0.95, 0.95, size=2)
            blob = np.hypot(c[..., 0] - p[0], c[..., 1] - p[1]) <= rng.uniform(0.02, 0.05)
            img[blob & ~occ] = rng.uniform(60, 200, size=3)
    c = cell_centres(shape)
    rad = max(icon_radius, 1.6 * max(cell_size(shape)))
    for obj in objects:
        k = kind(obj.kind)
        u, v = (c[..., 0] - obj.x) / rad, (c[..., 1] - obj.y) / rad
        m = icon_mask(k.shape, u, v)
        halo = (np.hypot(u, v) <= 1.25) & ~m
        img[halo] = img[halo] * 0.55
        img[m] = k.colour
    if style == "light":
        img = 255 - (255 - img) * 0.45
    elif style == "dark":
        img = img * 0.35
    return np.clip(img, 0, 255).astype(np.uint8)
