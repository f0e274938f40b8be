"""Score field grad log u on the grid, in units^-1, components (x, y).

Face differences of log u respect zero flux: a face that touches an insulator
contributes a zero gradient (no central difference mixes in a wall's value),
and the cell value is the mean of its two faces along each axis. Cells outside
the heat domain (insulators, including the inflation band) get an escape field
that points back to the nearest cell the heat reaches, of length
max(d / sigma^2, ESCAPE_MIN / sigma) for a distance d: the Gaussian pull of that
cell, and never weaker than the score 3 sigma from a goal, so that in the band it
dominates any along-wall component; free cells no source can reach get 0 and are marked unreachable.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from lhd.heat.solver import conducting_faces
from lhd.geometry.grid import cell_centres

ESCAPE_MIN = 3.0


def face_gradient_score(u: np.ndarray, insulated: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """(..., H, W, 2) float32 grad log u from face differences of u (..., H, W).

    A face counts when it conducts and both of its cells hold heat; log u is taken in
    float64 (u may be ~1e-100) and differenced in float32 (|log u| < 750).
    """
    gx, gy = conducting_faces(insulated)
    hot = u > 0
    logu = np.zeros(u.shape, dtype=np.float32)
    np.log(u, out=logu, where=hot, casting="same_kind")
    fx = np.diff(logu, axis=-1)
    fx *= (gx & hot[..., :, 1:] & hot[..., :, :-1]) * np.float32(0.5 / dx)
    fy = np.diff(logu, axis=-2)
    fy *= (gy & hot[..., 1:, :] & hot[..., :-1, :]) * np.float32(-0.5 / dy)
    s = np.zeros(u.shape + (2,), dtype=np.float32)
    s[..., :, 1:, 0] += fx
    s[..., :, :-1, 0] += fx
    s[..., 1:, :, 1] += fy
    s[..., :-1, :, 1] += fy
    return s


def escape_field(reachable: np.ndarray, insulated: np.ndarray) -> np.ndarray:
    """(H, W, 2) vector (units) from each insulated cell to its nearest reachable cell; 0 elsewhere."""
    centres = cell_centres(reachable.shape)
    out = np.zeros(reachable.shape + (2,))
    if not reachable.any():
        return out
    _, (ii, jj) = ndimage.distance_transform_edt(~reachable, return_indices=True)
    vec = centres[ii, jj] - centres
    out[insulated] = vec[insulated]
    return out


def score_field(u: np.ndarray, insulated: np.ndarray, reachable: np.ndarray, sigmas: np.ndarray,
                dx: float, dy: float) -> np.ndarray:
    """Score at every level for every source set.

    u: (L, S, H, W) heat; reachable: (S, H, W); sigmas: (L,) units.
    Returns (L, S, H, W, 2) float32 in units^-1.
    """
    s = face_gradient_score(u, insulated, dx, dy)
    s *= reachable[None, ..., None]
    sig = np.asarray(sigmas, dtype=np.float32)[:, None, None]
    done: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
    for k in range(reachable.shape[0]):
        key = np.packbits(reachable[k]).tobytes()
        if key not in done:
            esc = escape_field(reachable[k], insulated).astype(np.float32)              # (H, W, 2)
            d = np.linalg.norm(esc, axis=-1)
            done[key] = (esc / np.maximum(d, 1e-12)[..., None], d)
        unit, d = done[key]
        length = np.maximum(d / sig ** 2, ESCAPE_MIN / sig) * (d > 0)                  # (L, H, W)
        s[:, k] += unit[None] * length[..., None]
    return s
