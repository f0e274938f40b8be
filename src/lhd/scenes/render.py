"""Top-down RGB rendering of a scene: floor, obstacles and goal-object icons.

Styles: "default" (randomised palette, the training look), the paper's four
test domain shifts "light", "dark", "texture" and "clutter" (distractor blobs of
random colours and irregular blobs in the objects' own colours, without the icons'
halo), and camera shifts never used in training: "blur" (Gaussian, 1.2 px at 64 px),
"jpeg30" (JPEG quality 30 of the picture at 4x), "noise" (sensor noise: shot noise and read noise),
"vignette" (the corners at 40% of the centre's light) and "lamp" (one bright spot on a
dim room). Scale and rotation of the scene in the frame change the geometry too:
lhd.planning.problems.camera_case.
"""
from __future__ import annotations

import io
from typing import Literal, Sequence

import numpy as np
from PIL import Image
from scipy import ndimage

from lhd.geometry.grid import cell_centres, cell_size, half_extent
from lhd.scenes.geometry import Box, rasterise_boxes
from lhd.scenes.objects import CATALOGUE, ObjectInstance, kind

Style = Literal["default", "light", "dark", "texture", "clutter", "blur", "jpeg30", "noise", "vignette", "lamp"]
STYLES = ("default", "light", "dark", "texture", "clutter", "blur", "jpeg30", "noise", "vignette", "lamp")
PAPER_STYLES = STYLES[:5]                   # the paper's Table IV
CAMERA_STYLES = STYLES[5:]                  # lhd's harder test: never drawn in training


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


def icon_radius_units(shape: tuple[int, int], icon_radius: float = 0.06) -> float:
    """Radius (units) an icon is drawn with on a grid of `shape`: icon_radius, at least 1.6 cells."""
    return max(icon_radius, 1.6 * max(cell_size(shape)))


def icon_footprint(objects: Sequence[ObjectInstance], shape: tuple[int, int], icon_radius: float = 0.06) -> np.ndarray:
    """(H, W) uint8: 1 on the pixels of an object's icon, 2 on its dark halo (1.25 icon radii), else 0."""
    c = cell_centres(shape)
    rad = icon_radius_units(shape, icon_radius)
    out = np.zeros(shape, dtype=np.uint8)
    for obj in objects:
        u, v = (c[..., 0] - obj.x) / rad, (c[..., 1] - obj.y) / rad
        m = icon_mask(kind(obj.kind).shape, u, v)
        out[(np.hypot(u, v) <= 1.25) & ~m & (out == 0)] = 2
        out[m] = 1
    return out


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
    c = cell_centres(shape)
    rad = icon_radius_units(shape, icon_radius)
    if style == "clutter":                                     # distractor blobs on the floor
        for _ in range(int(rng.integers(6, 12))):
            p = rng.uniform(-0.95, 0.95, size=2)
            blob = np.hypot(c[..., 0] - p[0], c[..., 1] - p[1]) <= rng.uniform(0.02, 0.05)
            img[blob & ~occ] = rng.uniform(60, 200, size=3)
        near_icon = np.zeros(shape, dtype=bool)
        for obj in objects:
            near_icon |= np.hypot(c[..., 0] - obj.x, c[..., 1] - obj.y) <= 1.4 * rad
        for _ in range(int(rng.integers(6, 11))):              # irregular objects in the objects' colours
            img[irregular_blob(c, rng, rad) & ~occ & ~near_icon] = CATALOGUE[rng.integers(len(CATALOGUE))].colour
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
    elif style in CAMERA_STYLES:
        img = camera_shift(img, style, rng)
    return np.clip(img, 0, 255).astype(np.uint8)


def irregular_blob(c: np.ndarray, rng: np.random.Generator, icon_rad: float) -> np.ndarray:
    """(H, W) bool: a smooth irregular shape (radius r(theta) = R (1 + sum_k a_k cos(k theta + phi_k)),
    k = 2..4, R 1-1.7 icon radii) at a random place; c (H, W, 2) cell centres in units."""
    p = rng.uniform(-0.92, 0.92, size=2)
    dx, dy = c[..., 0] - p[0], c[..., 1] - p[1]
    theta = np.arctan2(dy, dx)
    r = np.ones_like(theta)
    for k in (2, 3, 4):
        r += rng.uniform(0.0, 0.25) * np.cos(k * theta + rng.uniform(0, 2 * np.pi))
    return np.hypot(dx, dy) <= rng.uniform(1.0, 1.7) * icon_rad * r


def camera_shift(img: np.ndarray, style: str, rng: np.random.Generator) -> np.ndarray:
    """A camera's degradation of a rendered (H, W, 3) float image (0-255), lengths in pixels of a 64 px
    side (scaled with the image): blur (Gaussian sigma 1.2 px), jpeg30 (quality 30, the picture stored at
    4x its size and area-averaged back), noise (shot noise of
    variance 0.012 x and read noise std 0.04, x in [0, 1]), vignette (light 1 - 0.6 rho^2, rho the
    distance from the centre over the half-diagonal), lamp (0.45 + 0.9 exp(-d^2 / (2 * 0.35^2)) around a
    random spot, d in units)."""
    h, w = img.shape[:2]
    if style == "blur":
        return ndimage.gaussian_filter(img, (1.2 * max(h, w) / 64,) * 2 + (0,))
    if style == "jpeg30":                       # stored by the camera at 4x, read back at the grid's size
        up = np.repeat(np.repeat(np.clip(img, 0, 255).astype(np.uint8), 4, 0), 4, 1)
        buf = io.BytesIO()
        Image.fromarray(up).save(buf, format="JPEG", quality=30)
        back = np.asarray(Image.open(buf).convert("RGB"), dtype=np.float64)
        return back.reshape(h, 4, w, 4, 3).mean(axis=(1, 3))
    if style == "noise":
        x = np.clip(img, 0, 255) / 255.0
        x = x + rng.normal(size=x.shape) * np.sqrt(0.012 * x + 0.04 ** 2)
        return x * 255.0
    c = cell_centres((h, w))
    if style == "vignette":
        a, b = half_extent((h, w))
        rho2 = (c[..., 0] ** 2 + c[..., 1] ** 2) / (a ** 2 + b ** 2)
        return img * (1 - 0.6 * rho2)[..., None]
    if style == "lamp":
        p = rng.uniform(-0.6, 0.6, size=2)
        d2 = (c[..., 0] - p[0]) ** 2 + (c[..., 1] - p[1]) ** 2
        return img * (0.45 + 0.9 * np.exp(-d2 / (2 * 0.35 ** 2)))[..., None]
    raise ValueError(f"unknown camera shift {style!r}")
