"""Training batches: symmetry and photometric augmentation, instructions, DSM positions.

Pure functions on numpy arrays (the loop turns them into tensors):

* the 8 symmetries of the square (lhd.scenes.geometry.symmetry: flips and transpose)
  act on the image, the obstacle mask, the heat weights and the field; the field's
  vectors are mapped with the same linear map (x, y) -> (-x, y), (x, -y) or (-y, -x);
* photometric augmentation as in the paper: brightness, contrast, Gaussian
  noise, occasional grayscale or inversion;
* positions for denoising score matching drawn from u_t (cell by its heat
  weight, uniform within the cell), a `uniform_share` of them uniform over the map.
"""
from __future__ import annotations

import numpy as np

from lhd.scenes.instructions import TEMPLATES
from lhd.scenes.objects import CATALOGUE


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


def training_instructions() -> tuple[list[str], np.ndarray]:
    """Every template instruction for every kind and synonym: (texts, kind index of each)."""
    texts, kinds = [], []
    for i, k in enumerate(CATALOGUE):
        for name in (k.name,) + k.synonyms:
            for t in TEMPLATES:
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
