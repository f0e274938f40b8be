"""The bilinear read-out of a grid at continuous positions: one implementation.

The planner reads score fields and clearance grids with it (numpy), the network
reads its per-cell features at training positions with it, and training reads
the target fields with it (torch), so a prediction and its target are read alike
and the read-out in training is exactly the planner's read-out of the grid.
Positions off the grid read the nearest border cells (as grid_sample's "border").
"""
from __future__ import annotations

import functools

import numpy as np

from lhd.geometry.grid import cell_size, half_extent


def bilinear_weights(pos, shape: tuple[int, int]):
    """Flat cell indices (..., 4) and weights (..., 4) of the bilinear read-out at positions (..., 2)
    (x, y) on a grid of shape (H, W); numpy arrays or torch tensors alike."""
    h, w = shape
    dx, dy = cell_size(shape)
    a, b = half_extent(shape)
    c = ((pos[..., 0] + a) / dx - 0.5).clip(0, w - 1)
    r = ((b - pos[..., 1]) / dy - 0.5).clip(0, h - 1)
    c0, r0 = _floor_int(c).clip(max=max(w - 2, 0)), _floor_int(r).clip(max=max(h - 2, 0))
    fc, fr = c - c0, r - r0
    gc, gr = 1 - fc, 1 - fr
    if isinstance(pos, np.ndarray):
        idx = (r0 * w + c0)[..., None] + _corner_offsets(w)
        wts = np.empty(pos.shape[:-1] + (4,))
        wts[..., 0], wts[..., 1], wts[..., 2], wts[..., 3] = gr * gc, gr * fc, fr * gc, fr * fc
        return idx, wts
    import torch
    idx = (r0 * w + c0)[..., None] + torch.tensor(_corner_offsets(w).tolist(), device=pos.device)
    return idx, torch.stack([gr * gc, gr * fc, fr * gc, fr * fc], dim=-1)


def _floor_int(a):
    """Integer part of non-negative values (numpy or torch)."""
    return a.astype(int) if isinstance(a, np.ndarray) else a.long()


@functools.lru_cache(maxsize=16)
def _corner_offsets(w: int) -> np.ndarray:
    """Flat offsets of the 4 cells of a bilinear read-out on a grid of width w (read-only)."""
    a = np.array([0, 1, w, w + 1])
    a.setflags(write=False)
    return a


def read(flat_field: np.ndarray, offset: np.ndarray, idx: np.ndarray, wts: np.ndarray) -> np.ndarray:
    """(N, C) values of a flattened field (K*H*W, C) at precomputed read-out weights (N, 4), for
    robots whose field starts at flat `offset` (N,) (target k of an (H, W) grid: k * H * W)."""
    return np.einsum("nk,nkc->nc", wts, flat_field[idx + offset[:, None]])


def bilinear(field: np.ndarray, target: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Read-out of fields (K, H, W, C) at positions (N, 2) (x, y) for robot targets (N,) -> (N, C)."""
    k, h, w, ch = field.shape
    idx, wts = bilinear_weights(np.asarray(pos, dtype=float), (h, w))
    return read(field.reshape(k * h * w, ch), np.asarray(target) * (h * w), idx, wts)


def bilinear_grid(values, pos):
    """torch: values (B, C, H, W) read at positions (B, M, 2) (x, y units) -> (B, C, M)."""
    b, ch, h, w = values.shape
    idx, wts = bilinear_weights(pos, (h, w))                                # (B, M, 4)
    flat = values.reshape(b, ch, h * w)
    picked = flat.gather(2, idx.reshape(b, 1, -1).expand(b, ch, -1))       # (B, C, M*4)
    return (picked.reshape(b, ch, -1, 4) * wts[:, None].to(values.dtype)).sum(-1)
