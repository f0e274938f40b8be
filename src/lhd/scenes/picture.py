"""A camera picture as a scene: any file, size and aspect, brought to the network's working grid.

The learned field reads pictures at the pixel scale it was trained on: the map's longer side is
`WORKING_SIDE` (64) cells, the paper's 18 m map (lhd.config.METRES_PER_UNIT). A picture keeps its
aspect (no padding of the scene): its workspace is the rectangle of the picture (longer side [-1, 1]
units, lhd.geometry.grid), its grid the working grid of that aspect, and `Scene.image` keeps the
original picture, which plan.png is drawn on; the learned provider resamples it to the working grid
(`resample_image`, area averaging). `extent_m` (the metres the picture spans) sets the metres of the
workspace and, when the picture's pixels are not square, its aspect.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageOps, UnidentifiedImageError

from lhd.config import METRES_PER_UNIT, RobotConfig
from lhd.scenes.objects import ObjectInstance
from lhd.scenes.scene import Scene, SceneError

WORKING_SIDE = 64          # cells on the longer side of the network's working grid (its training maps)
MIN_PICTURE_SIDE = 8       # pixels: a smaller side holds no map
MIN_WORKING_SIDE = 8       # cells: the shorter side of the working grid (the encoder's coarsest level)
UNIFORM_STD = 2.0 / 255    # a picture whose luminance varies less than this (std, 0-1) shows nothing
FLAT_FIELD_SIGMA = 6.0 / 64    # the light field's smoothing (Gaussian std) as a share of the longer side
FLOOR_CHROMA_TOL = 0.02        # chromaticity (r, g over r + g + b) within which a pixel is of the floor's colour
FLOOR_MIN_SHARE = 0.2          # fewer floor-coloured pixels than this share: no light field is estimated
FLOOR_DARKER = np.log(1.6)     # a floor-coloured pixel this much darker (log) than the light there is a wall
FLAT_FIELD_MIN_SPREAD = 1.35   # a light field brighter by less than this (98th over 2nd percentile) is even
DEBLUR_ITERATIONS = 15         # Richardson-Lucy iterations of richardson_lucy
DEBLUR_SIGMAS = (0.6, 0.9, 1.2)  # px of the working grid: the Gaussian blurs the planner's deblurring tries to undo
                                 # (lhd.planning.learned.LearnedFieldProvider.sharpest)


def read_picture(path: str | Path) -> np.ndarray:
    """(H, W, 3) uint8 RGB of an image file (PNG, JPEG, ...): RGBA and palette images composited over
    white, grayscale (8 or 16 bit) repeated to three channels, EXIF orientation applied."""
    try:
        with Image.open(path) as im:
            im = ImageOps.exif_transpose(im)
            if im.mode in ("I;16", "I;16B", "I;16L", "I", "F"):
                g = np.asarray(im, dtype=np.float64)
                g = g / 257.0 if g.max() > 255 else g
                return np.repeat(np.clip(g, 0, 255).round().astype(np.uint8)[..., None], 3, -1)
            if im.mode in ("RGBA", "LA", "P", "PA") or "transparency" in im.info:
                im = im.convert("RGBA")
                white = Image.new("RGBA", im.size, (255, 255, 255, 255))
                im = Image.alpha_composite(white, im)
            return np.array(im.convert("RGB"))
    except (OSError, UnidentifiedImageError, ValueError, Image.DecompressionBombError) as e:
        raise SceneError(f"cannot read image {path}: {e}") from e


def extent_lengths(extent_m) -> tuple[float, float]:
    """--extent's (width, height) in metres as floats; SceneError unless both are positive and finite."""
    wm, hm = (float(v) for v in extent_m)
    if not (np.isfinite(wm) and np.isfinite(hm) and wm > 0 and hm > 0):
        raise SceneError(f"--extent must be two positive lengths in metres, got {extent_m[0]},{extent_m[1]}")
    return wm, hm


def crop_picture(picture: np.ndarray, crop: tuple[int, int, int, int] | None) -> np.ndarray:
    """The region of interest (x0, y0, x1, y1) in pixels (x right, y down, x1 and y1 exclusive)."""
    if crop is None:
        return picture
    h, w = picture.shape[:2]
    x0, y0, x1, y1 = (int(v) for v in crop)
    if not (0 <= x0 < x1 <= w and 0 <= y0 < y1 <= h):
        raise SceneError(f"--crop {x0},{y0},{x1},{y1} is not a region of the {w}x{h} picture "
                         f"(need 0 <= x0 < x1 <= {w}, 0 <= y0 < y1 <= {h})")
    return picture[y0:y1, x0:x1]


def picture_grid(aspect: float, side: int = WORKING_SIDE) -> tuple[int, int]:
    """(H, W) of a picture scene's grid: `side` cells on the longer side, the shorter one the nearest
    whole number of square cells (the workspace is the picture's rectangle within half a cell)."""
    short = max(1, int(round(side * min(aspect, 1 / aspect))))
    return (side, short) if aspect < 1 else (short, side)


def working_shape(aspect: float, side: int = WORKING_SIDE) -> tuple[int, int]:
    """(H, W) of the working grid of a workspace of aspect width / height: `side` cells on the longer
    side, the shorter one the next even number of cells at or above side / aspect (so that the grid
    covers the workspace, at most a cell more on each side, and the network's padding to a multiple of
    8 is symmetric)."""
    short = max(2, int(np.ceil(side * min(aspect, 1 / aspect) / 2 - 1e-9)) * 2)
    return (side, short) if aspect < 1 else (short, side)


def resample_image(image: np.ndarray, shape: tuple[int, int],
                   region: tuple[float, float, float, float] | None = None) -> np.ndarray:
    """(h, w, C) uint8 picture -> (H, W, C) uint8 of its `region` (x0, y0, x1, y1 in pixels, x right,
    y down; default the whole picture; beyond the picture its edge pixels are repeated): area averaging
    where it shrinks (antialiased, what a coarser sensor would record), bilinear where it grows."""
    h, w = image.shape[:2]
    x0, y0, x1, y1 = (0.0, 0.0, float(w), float(h)) if region is None else (float(v) for v in region)
    if (x0, y0, x1, y1) == (0.0, 0.0, float(w), float(h)) and (h, w) == tuple(shape):
        return image
    px, py = max(0, int(np.ceil(-x0)), int(np.ceil(x1 - w))), max(0, int(np.ceil(-y0)), int(np.ceil(y1 - h)))
    if px or py:
        image = np.pad(image, ((py, py), (px, px), (0, 0)), mode="edge")
    shrink = shape[0] <= y1 - y0 and shape[1] <= x1 - x0
    im = Image.fromarray(image)
    return np.asarray(im.resize((shape[1], shape[0]), Image.Resampling.BOX if shrink else Image.Resampling.BILINEAR,
                                box=(x0 + px, y0 + py, x1 + px, y1 + py)))


def working_image(picture: np.ndarray, grid: tuple[int, int], side: int = WORKING_SIDE) -> np.ndarray:
    """The picture of a scene whose grid is `grid` (the picture spans that grid's workspace, whatever its
    pixel aspect) on the working grid of the same workspace (working_shape; its cells centred on the
    workspace, the part beyond it the picture's edge pixels repeated): (H', W', 3) uint8."""
    from lhd.geometry.grid import half_extent
    net = working_shape(grid[1] / grid[0], side)
    (a, b), (an, bn) = half_extent(grid), half_extent(net)
    h, w = picture.shape[:2]
    sx, sy = w / (2 * a), h / (2 * b)                     # pixels per unit
    return resample_image(picture, net, (w / 2 - an * sx, h / 2 - bn * sy, w / 2 + an * sx, h / 2 + bn * sy))


def floor_mask(image: np.ndarray, tol: float = FLOOR_CHROMA_TOL) -> np.ndarray:
    """(H, W) bool: the pixels of the picture's most common chromaticity (r, g over r + g + b, in bins of
    `tol`; of the picture smoothed over 1/64 of its longer side, against sensor noise), within `tol` of
    that bin's mean; a gain of the light leaves a pixel's chromaticity alone."""
    from scipy import ndimage
    s = max(image.shape[:2]) / 64
    x = ndimage.gaussian_filter(image.astype(np.float64), (s, s, 0), mode="nearest") + 1.0
    chroma = x[..., :2] / x.sum(-1, keepdims=True)
    bins = np.floor(chroma / tol).astype(np.int64)
    codes = bins[..., 0] * 4096 + bins[..., 1]
    values, counts = np.unique(codes, return_counts=True)
    centre = chroma[codes == values[np.argmax(counts)]].mean(axis=0)
    return np.linalg.norm(chroma - centre, axis=-1) <= tol


def log_luminance(image: np.ndarray) -> np.ndarray:
    """(H, W) log(1 + mean of the channels) of an (H, W, 3) uint8 picture."""
    return np.log(image.astype(np.float64).mean(-1) + 1.0)


def light_field(log_l: np.ndarray, floor: np.ndarray, sigma_px: float) -> np.ndarray:
    """(H, W) log luminance of the light falling on the floor, from a picture's log luminance (H, W)
    (log_luminance): the floor pixels' values smoothed by a Gaussian of std `sigma_px` over the floor only
    (normalised convolution), the floor's mean where no floor is near; taken once more without the floor
    pixels far darker than the first field (walls of the floor's colour)."""
    from scipy import ndimage

    def smoothed(m: np.ndarray) -> np.ndarray:
        w = m.astype(np.float64)
        den = ndimage.gaussian_filter(w, sigma_px, mode="nearest")
        num = ndimage.gaussian_filter(log_l * w, sigma_px, mode="nearest")
        return np.where(den > 1e-3, num / np.maximum(den, 1e-3), log_l[floor].mean())
    return smoothed(floor & (log_l > smoothed(floor) - FLOOR_DARKER))


def flat_field(image: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 picture with its uneven light divided out (a lamp spot, a vignette): the light
    field (light_field on floor_mask, smoothed over FLAT_FIELD_SIGMA of the longer side), relative to its
    median on the floor, divides every channel (colours kept). Returned as it is: an evenly lit picture
    (the field's 98th percentile under FLAT_FIELD_MIN_SPREAD times its 2nd; renders 1.02-1.19, a vignette
    to 40% at the corners 1.7-1.9), and one with under FLOOR_MIN_SHARE of one floor colour. A gain of
    the whole picture is left to the network's per-image normalisation."""
    floor = floor_mask(image)
    if floor.mean() < FLOOR_MIN_SHARE:
        return image
    log_l = log_luminance(image)
    field = light_field(log_l, floor, FLAT_FIELD_SIGMA * max(image.shape[:2]))
    if np.exp(np.percentile(field, 98) - np.percentile(field, 2)) < FLAT_FIELD_MIN_SPREAD:
        return image
    gain = np.exp(field - np.median(log_l[floor]))
    out = (image.astype(np.float64) + 1.0) / gain[..., None] - 1.0
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def richardson_lucy(image: np.ndarray, sigma_px: float, iterations: int = DEBLUR_ITERATIONS) -> np.ndarray:
    """(H, W, 3) uint8 picture deconvolved by a Gaussian blur of std `sigma_px` pixels: Richardson-Lucy
    (the multiplicative update est *= B(x / B(est)), B the blur, each channel alone, edge pixels repeated),
    `iterations` times from the picture itself. sigma_px <= 0 returns the picture as it is."""
    if sigma_px <= 0:
        return image
    from scipy import ndimage
    x = image.astype(np.float64) + 1.0                   # + 1: no division by a black pixel
    blur = lambda a: ndimage.gaussian_filter(a, (sigma_px, sigma_px, 0), mode="nearest")   # noqa: E731
    est = x.copy()
    for _ in range(iterations):
        est *= blur(x / np.maximum(blur(est), 1e-6))
    return np.clip(np.round(est - 1.0), 0, 255).astype(np.uint8)


def check_picture(picture: np.ndarray) -> None:
    """SceneError (one line) for a picture too small to be a map or of one colour."""
    if picture.ndim != 3 or picture.shape[2] != 3 or picture.dtype != np.uint8:
        raise SceneError(f"expected an RGB picture (H, W, 3) uint8, got {picture.shape} {picture.dtype}")
    h, w = picture.shape[:2]
    if min(h, w) < MIN_PICTURE_SIDE:
        raise SceneError(f"the picture is {w}x{h} pixels: too small to show a map (at least "
                         f"{MIN_PICTURE_SIDE} pixels a side)")
    if (picture.astype(np.float32).mean(-1) / 255.0).std() < UNIFORM_STD:
        raise SceneError(f"the {w}x{h} picture is uniform (one colour, no walls or objects to see): "
                         "nothing to plan on")


def picture_scene(picture: np.ndarray, extent_m: tuple[float, float] | None = None,
                  crop: tuple[int, int, int, int] | None = None, objects: tuple[ObjectInstance, ...] = (),
                  name: str = "picture", robot_radius: float = RobotConfig().radius,
                  side: int = WORKING_SIDE) -> Scene:
    """A scene of a picture alone (has_geometry False): grid = picture_grid of the picture's aspect
    (or of extent_m = (width, height) metres), image = the (cropped) picture itself, metres per unit
    from extent_m (default the paper's 18 m on the longer side). robot_radius (units) only checks that
    a robot fits across the picture."""
    picture = crop_picture(np.asarray(picture), crop)
    check_picture(picture)
    h, w = picture.shape[:2]
    if extent_m is not None:
        wm, hm = extent_lengths(extent_m)
        aspect, metres = wm / hm, max(wm, hm) / 2
    else:
        aspect, metres = w / h, METRES_PER_UNIT
    shape = picture_grid(aspect, side)
    across = 2.0 * min(shape) / max(shape)               # the shorter side in units
    if min(shape) < MIN_WORKING_SIDE or across < 4 * robot_radius:
        raise SceneError(f"the picture's workspace is {2 * metres * min(aspect, 1 / aspect):.2f} m across "
                         f"(aspect {max(aspect, 1 / aspect):.1f}:1): too narrow to hold a robot of radius "
                         f"{robot_radius * metres:.2f} m (at most {side // MIN_WORKING_SIDE}:1)")
    return Scene(name, shape, (), tuple(objects), picture, has_geometry=False, metres_per_unit=metres)


def picture_note(scene: Scene) -> dict | None:
    """What was done to a scene's picture (plan.json's info.picture), or None when the picture is
    the grid itself: its pixels, the grid (cells), that the aspect is kept (no padding), metres."""
    h, w = scene.image.shape[:2]
    if (h, w) == tuple(scene.shape):
        return None
    wm, hm = scene.workspace.size_m
    kept = abs(np.log((w / h) / (scene.shape[1] / scene.shape[0]))) <= 0.05
    aspect = ("kept: the workspace is the picture's rectangle, not padded" if kept else
              "the extent's: the picture's pixels are not square, it is stretched to the extent (not padded)")
    return {"pixels": [w, h], "grid": [scene.shape[1], scene.shape[0]], "aspect": aspect,
            "resampling": "area averaging to the network's working grid", "extent_m": [round(wm, 3), round(hm, 3)],
            "text": f"picture {w}x{h} px -> grid {scene.shape[1]}x{scene.shape[0]} cells (aspect "
                    f"{'kept' if kept else 'of --extent, stretched'}, not padded), {wm:.2f} x {hm:.2f} m"}
