"""Training batches: symmetry and photometric augmentation, instructions, DSM positions.

Pure functions on numpy arrays (the loop turns them into tensors):

* the 8 symmetries of the square (lhd.scenes.geometry.symmetry: flips and transpose)
  act on the image, the obstacle mask, the heat weights and the field; the field's
  vectors are mapped with the same linear map (x, y) -> (-x, y), (x, -y) or (-y, -x);
* photometric augmentation as in the paper: brightness, contrast, Gaussian
  noise, occasional grayscale or inversion (`augment: "paper"`; "none": no photometric
  change, the symmetries only, as the paper's "w/o Aug." checkpoint); or, with
  `augment: "robust"` (or "strong": more often, stronger; AUGMENT_LEVELS), first scene augmentation of the rendered image (random floor
  textures, background clutter in the objects' colours, colour jitter of the icons,
  uneven illumination; `scene_augment`) and a camera model after it (stronger
  brightness / contrast / gamma / colour cast, blur, noise, JPEG; `camera_augment`).
  None of the benchmark's test renderings is drawn here (lhd.scenes.render's styles).
* positions for denoising score matching drawn from u_t (cell by its heat
  weight, uniform within the cell), a `uniform_share` of them uniform over the map.
"""
from __future__ import annotations

import io
from dataclasses import dataclass, replace

import numpy as np
from PIL import Image
from scipy import ndimage

from lhd.scenes.instructions import TEMPLATES, WIDER_TEMPLATES
from lhd.scenes.picture import DEBLUR_SIGMAS, richardson_lucy
from lhd.scenes.objects import CATALOGUE

OBJECT_COLOURS = np.array([k.colour for k in CATALOGUE], dtype=np.float32)


def photometric(images: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """images (B, H, W, 3) uint8 -> float32 in [0, 1] with random brightness, contrast, noise,
    grayscale (p = 0.1) and inversion (p = 0.05), per image."""
    x = images.astype(np.float32) / 255.0
    b = len(x)
    mean = x.mean(axis=(1, 2, 3), keepdims=True)
    x = (x - mean) * rng.uniform(0.7, 1.3, (b, 1, 1, 1)) + mean + rng.uniform(-0.15, 0.15, (b, 1, 1, 1))
    x = x + rng.normal(size=x.shape).astype(np.float32) * rng.uniform(0, 0.04, (b, 1, 1, 1))
    gray = rng.random(b) < 0.1
    x[gray] = x[gray].mean(axis=-1, keepdims=True)
    inv = rng.random(b) < 0.05
    x[inv] = 1.0 - x[inv]
    return np.clip(x, 0.0, 1.0).astype(np.float32)


def floor_texture(shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """(H, W) multiplicative texture around 1: tiles, planks, a checkerboard, grain or blotches."""
    h, w = shape
    rr, cc = np.mgrid[0:h, 0:w]
    pick = rng.integers(5)
    if pick == 0:                                       # tiles: dark grout lines
        p = int(rng.integers(3, 13))
        return np.where((((rr + rng.integers(p)) % p) == 0) | (((cc + rng.integers(p)) % p) == 0),
                        rng.uniform(0.6, 0.95), 1.0)
    if pick == 1:                                       # planks: stripes of random brightness
        width = int(rng.integers(2, 7))
        along = rr if rng.random() < 0.5 else cc
        return 1.0 + rng.uniform(-0.15, 0.15, size=along.max() // width + 1)[along // width]
    if pick == 2:                                       # checkerboard
        p = int(rng.integers(2, 9))
        return 1.0 + rng.uniform(0.05, 0.2) * np.where(((rr // p) + (cc // p)) % 2 == 0, 1.0, -1.0)
    if pick == 3:                                       # grain
        g = ndimage.gaussian_filter(rng.normal(size=shape), rng.uniform(0.0, 0.8))
        return 1.0 + rng.uniform(0.03, 0.15) * g / (g.std() + 1e-9)
    g = ndimage.gaussian_filter(rng.normal(size=shape), rng.uniform(1.5, 6.0))   # blotches
    return 1.0 + rng.uniform(0.05, 0.25) * g / (np.abs(g).max() + 1e-9)


def clutter_shape(shape: tuple[int, int], rng: np.random.Generator, kinds: int = 3) -> np.ndarray:
    """(H, W) bool: one random distractor (an elongated ellipse, a stroke or a convex polygon; with
    kinds=4 also a union of two or three discs of an icon's size), a few pixels across, somewhere on the image."""
    h, w = shape
    rr, cc = np.mgrid[0:h, 0:w].astype(np.float32)
    y0, x0 = rng.uniform(0, h), rng.uniform(0, w)
    ang = rng.uniform(0, np.pi)
    u = (cc - x0) * np.cos(ang) + (rr - y0) * np.sin(ang)
    v = -(cc - x0) * np.sin(ang) + (rr - y0) * np.cos(ang)
    pick = rng.integers(kinds)
    if pick == 3:                                       # discs: two or three of 1.2-2.4 px, overlapping
        m = np.zeros(shape, dtype=bool)
        for _ in range(int(rng.integers(2, 4))):
            du, dv, r = rng.uniform(-1.5, 1.5), rng.uniform(-1.5, 1.5), rng.uniform(1.2, 2.4)
            m |= (u - du) ** 2 + (v - dv) ** 2 <= r * r
        return m
    if pick == 0:                                       # ellipse, aspect 1.8-4
        a = rng.uniform(2.0, 5.0)
        b = a / rng.uniform(1.8, 4.0)
        return (u / a) ** 2 + (v / max(b, 0.6)) ** 2 <= 1.0
    if pick == 1:                                       # stroke
        return (np.abs(u) <= rng.uniform(2.0, 7.0)) & (np.abs(v) <= rng.uniform(0.4, 0.9))
    k = int(rng.integers(3, 7))                         # convex polygon: intersection of half-planes
    radius = rng.uniform(1.5, 4.5)
    m = u ** 2 + v ** 2 <= (1.2 * radius) ** 2
    for t in (np.arange(k) + rng.uniform(-0.3, 0.3, k)) * (2 * np.pi / k):
        m &= u * np.cos(t) + v * np.sin(t) <= radius * rng.uniform(0.6, 1.0)
    return m


@dataclass(frozen=True)
class AugmentLevel:
    """Probabilities and ranges of scene_augment and camera_augment (TrainConfig.augment names one)."""
    clutter_p: float = 0.5        # clutter on the floor
    clutter_max: int = 14         # at most this many shapes
    exact_colour_p: float = 0.6   # share of the clutter shapes in an object's exact colour (look-alikes)
    lookalike_jitter: float = 0.1  # a look-alike's colour times 1 +- this per channel
    shape_kinds: int = 3          # clutter_shape's kinds (4: also discs of an icon's size)
    light_p: float = 0.4          # uneven illumination
    ramp: float = 0.35            # its linear gradient: gain 1 +- ramp across the picture
    blot: float = 0.3             # its smooth gain field: amplitude
    blur_p: float = 0.3           # Gaussian blur, sigma 0.3-1.0 px
    noise_max: float = 0.1        # Gaussian noise std (p 0.7), up to this
    fine_p: float = 0.0           # start from the example's `fine` picture (lhd-data/3) instead of its render
    clean_p: float = 0.0          # leave the image as rendered (no scene or camera augmentation): the clean
                                  # renders' precision, which a model trained only on augmented ones loses
    sharp_p: float = 0.0          # scene augmentation as usual but no blur, noise or JPEG (and the picture
                                  # rendered at 64, not the fine one): look-alikes beside icons whose halo and
                                  # outline stay sharp, the cues that tell them apart (0: no draw, older runs repeat)
    clutter_gap: int = 1          # pixels kept free of clutter around an icon's halo (0: clutter may touch it, as
                                  # a blob beside an object on a real floor; the same draws either way)
    deblur_p: float = 0.0         # a blurred picture then deconvolved as the planner's deblurring reads it
                                  # (deblur_sigma): the ringing and the leftover blur the network meets there
                                  # (0: no draw, older runs repeat)


AUGMENT_LEVELS = {"robust": AugmentLevel(),
                  "strong": AugmentLevel(clutter_p=0.7, clutter_max=18, light_p=0.6, ramp=0.5, blot=0.5, blur_p=0.5,
                                         noise_max=0.15),
                  "camera": AugmentLevel(clutter_p=0.7, clutter_max=18, light_p=0.6, ramp=0.5, blot=0.5, blur_p=0.4,
                                         noise_max=0.15, fine_p=0.5),
                  "camera-clean": AugmentLevel(clutter_p=0.7, clutter_max=18, light_p=0.6, ramp=0.5, blot=0.5,
                                               blur_p=0.4, noise_max=0.15, fine_p=0.5, clean_p=0.25)}
AUGMENT_LEVELS["camera-lookalike"] = replace(AUGMENT_LEVELS["camera-clean"], clutter_p=0.85, exact_colour_p=0.8)
# look-alikes as hard as an icon's colour and size: unjittered colours, discs among the shapes
AUGMENT_LEVELS["camera-hard"] = replace(AUGMENT_LEVELS["camera-lookalike"], lookalike_jitter=0.02, shape_kinds=4)
# the same with a third of the pictures kept sharp (AugmentLevel.sharp_p)
AUGMENT_LEVELS["camera-sharp"] = replace(AUGMENT_LEVELS["camera-hard"], sharp_p=0.35)
# the same with clutter touching the icons' halos (AugmentLevel.clutter_gap 0)
AUGMENT_LEVELS["camera-touch"] = replace(AUGMENT_LEVELS["camera-sharp"], clutter_gap=0)
# the same with blur more often, and half the blurred pictures deconvolved as the planner does (deblur_p)
AUGMENT_LEVELS["camera-deblur"] = replace(AUGMENT_LEVELS["camera-touch"], blur_p=0.6, deblur_p=0.5)


def deblur_sigma(blur_px: float, rng: np.random.Generator) -> float:
    """The deconvolution (px, one of lhd.scenes.picture.DEBLUR_SIGMAS) a picture blurred by `blur_px` gets
    in training: one at random of those not above blur_px + 0.2 (the planner picks one near the blur it
    sees), 0 where none is (too little blur to undo)."""
    near = [s for s in DEBLUR_SIGMAS if s <= blur_px + 0.2]
    return float(near[rng.integers(len(near))]) if near else 0.0


def scene_augment(image: np.ndarray, obstacles: np.ndarray, icons: np.ndarray, rng: np.random.Generator,
                  level: AugmentLevel = AugmentLevel()) -> np.ndarray:
    """One rendered image (H, W, 3) uint8 -> float32 (0-255) with, each at random: a floor colour change
    and texture, wall texture, 2-`clutter_max` clutter shapes on the floor (`exact_colour_p` of them in an object's
    colour, no halo), colour jitter of the icons and an uneven illumination (linear gradient and smooth gain).
    obstacles (H, W) bool; icons (H, W) uint8 (lhd.scenes.render.icon_footprint: 1 icon, 2 halo)."""
    return scene_augment_marked(image, obstacles, icons, rng, level)[0]


def scene_augment_marked(image: np.ndarray, obstacles: np.ndarray, icons: np.ndarray, rng: np.random.Generator,
                         level: AugmentLevel = AugmentLevel()) -> tuple[np.ndarray, np.ndarray]:
    """scene_augment's image and (H, W) bool: the pixels of its look-alikes (clutter in an object's colour),
    the grounding loss's hard negatives (TrainConfig.lookalike_weight). The same draws as scene_augment."""
    x = image.astype(np.float32)
    lookalikes = np.zeros(image.shape[:2], dtype=bool)
    shape = image.shape[:2]
    floor = ~obstacles & (icons == 0)
    if rng.random() < 0.3:
        x[floor] += rng.uniform(-40, 40, size=3).astype(np.float32)
    if rng.random() < 0.6:
        x[floor] *= floor_texture(shape, rng)[floor][:, None].astype(np.float32)
    if rng.random() < 0.3:
        x[obstacles] *= floor_texture(shape, rng)[obstacles][:, None].astype(np.float32)
    if rng.random() < level.clutter_p:
        # (scipy's iterations=0 dilates until nothing changes: a gap of 0 is the floor itself)
        free = floor & ~ndimage.binary_dilation(icons > 0, iterations=level.clutter_gap) if level.clutter_gap else floor
        for _ in range(int(rng.integers(2, level.clutter_max + 1))):
            m = clutter_shape(shape, rng, level.shape_kinds) & free
            exact = rng.random() < level.exact_colour_p
            colour = OBJECT_COLOURS[rng.integers(len(OBJECT_COLOURS))] if exact else rng.uniform(0, 255, 3)
            x[m] = colour * rng.uniform(1 - level.lookalike_jitter, 1 + level.lookalike_jitter, 3)
            lookalikes[m] = exact                        # a later shape paints over an earlier one
    if rng.random() < 0.5:
        ic = icons == 1
        x[ic] = x[ic] * rng.uniform(0.85, 1.15, 3).astype(np.float32) + rng.uniform(-12, 12, 3).astype(np.float32)
    if rng.random() < level.light_p:
        h, w = shape
        rr, cc = np.mgrid[0:h, 0:w]
        t = rng.uniform(0, 2 * np.pi)
        ramp = ((cc / w - 0.5) * np.cos(t) + (rr / h - 0.5) * np.sin(t)) * 2 * rng.uniform(0, level.ramp)
        blot = ndimage.gaussian_filter(rng.normal(size=shape), max(shape) / 6)
        gain = 1.0 + ramp + rng.uniform(0, level.blot) * blot / (np.abs(blot).max() + 1e-9)
        x *= gain[..., None].astype(np.float32)
    return np.clip(x, 0, 255), lookalikes


def camera_augment(images: np.ndarray, rng: np.random.Generator, level: AugmentLevel = AugmentLevel(),
                   sharp: np.ndarray | None = None) -> np.ndarray:
    """images (B, H, W, 3) float 0-255 -> float32 in [0, 1]: per image blur (p `blur_p`, Gaussian 0.3-1.0
    px), contrast 0.4-1.6 and brightness +-0.2 about the mean, colour cast (p 0.5, gains 0.85-1.15), gamma
    (p 0.3, 0.6-1.6), Gaussian noise (p 0.7, std 0-`noise_max`), JPEG (p 0.3, quality 40-95), grayscale
    (p 0.1) and inversion (p 0.05); a blurred image is last deconvolved (p `deblur_p`, richardson_lucy by
    deblur_sigma). sharp (B,) bool: those images get neither blur, noise nor JPEG."""
    out = np.empty(images.shape, dtype=np.float32)
    for i, im in enumerate(images):
        x = im.astype(np.float32) / 255.0
        soft = sharp is None or not sharp[i]
        blur_px = 0.0
        if soft and rng.random() < level.blur_p:
            blur_px = rng.uniform(0.3, 1.0)
            x = ndimage.gaussian_filter(x, (blur_px,) * 2 + (0,))
        mean = x.mean()
        x = (x - mean) * rng.uniform(0.4, 1.6) + mean + rng.uniform(-0.2, 0.2)
        if rng.random() < 0.5:
            x = x * rng.uniform(0.85, 1.15, 3).astype(np.float32)
        if rng.random() < 0.3:
            x = np.clip(x, 0, 1) ** rng.uniform(0.6, 1.6)
        if soft and rng.random() < 0.7:
            x = x + rng.normal(size=x.shape).astype(np.float32) * rng.uniform(0, level.noise_max)
        x = np.clip(x, 0, 1)
        if soft and rng.random() < 0.3:
            buf = io.BytesIO()
            Image.fromarray((x * 255).round().astype(np.uint8)).save(buf, format="JPEG",
                                                                     quality=int(rng.integers(40, 96)))
            x = np.asarray(Image.open(buf).convert("RGB"), dtype=np.float32) / 255.0
        if rng.random() < 0.1:
            x = np.repeat(x.mean(-1, keepdims=True), 3, -1)
        if rng.random() < 0.05:
            x = 1.0 - x
        if blur_px and level.deblur_p > 0 and rng.random() < level.deblur_p:
            sigma = deblur_sigma(blur_px, rng)
            x = richardson_lucy((x * 255).round().astype(np.uint8), sigma).astype(np.float32) / 255.0 if sigma else x
        out[i] = x
    return out


def training_instructions(wide: bool = False) -> tuple[list[str], np.ndarray]:
    """Every template instruction for every kind and synonym: (texts, kind index of each); `wide` adds
    WIDER_TEMPLATES to the benchmark's TEMPLATES."""
    texts, kinds = [], []
    for i, k in enumerate(CATALOGUE):
        for name in (k.name,) + k.synonyms:
            for t in TEMPLATES + (WIDER_TEMPLATES if wide else ()):
                texts.append(t.format(obj=name))
                kinds.append(i)
    return texts, np.array(kinds)


def sample_positions(weights: np.ndarray, m: int, uniform_share: float, rng: np.random.Generator,
                     distractor: np.ndarray | None = None, distractor_share: float = 0.0) -> np.ndarray:
    """(B, L, m, 2) positions (x, y units): cells drawn by weights (B, L, H, W) (rows sum to 1),
    uniform within the cell; round(m * uniform_share) of them uniform over [-1, 1]^2 and, with
    `distractor` weights of the same shape, the next round(m * distractor_share) drawn by those."""
    pos = _cells_by_weight(weights, m, rng)
    n_u = int(round(m * uniform_share))
    if n_u:
        pos[:, :, :n_u] = rng.uniform(-1.0, 1.0, (pos.shape[0], pos.shape[1], n_u, 2))
    n_d = int(round(m * distractor_share)) if distractor is not None else 0
    if n_d:
        pos[:, :, n_u:n_u + n_d] = _cells_by_weight(distractor, n_d, rng)
    return pos.astype(np.float32)


def _cells_by_weight(weights: np.ndarray, m: int, rng: np.random.Generator) -> np.ndarray:
    """(B, L, m, 2) float64 positions: cells drawn by weights (B, L, H, W), uniform within the cell."""
    b, l_, h, w = weights.shape
    cum = np.cumsum(weights.reshape(b * l_, h * w).astype(np.float64), axis=1)
    cum /= cum[:, -1:]
    cum += np.arange(b * l_)[:, None]                          # rows made globally increasing
    u = rng.random((b * l_, m)) + np.arange(b * l_)[:, None]
    cell = np.searchsorted(cum.ravel(), u.ravel(), side="right").reshape(b * l_, m) - np.arange(b * l_)[:, None] * (h * w)
    cell = np.clip(cell, 0, h * w - 1)
    r, c = cell // w, cell % w
    x = -1.0 + (c + rng.random(c.shape)) * (2.0 / w)
    y = 1.0 - (r + rng.random(r.shape)) * (2.0 / h)
    return np.stack([x, y], axis=-1).reshape(b, l_, m, 2)
