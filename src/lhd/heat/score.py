"""Score field grad log u on the grid, in units^-1, components (x, y).

Face differences of log u respect zero flux: a face that touches an insulator
contributes a zero gradient (no central difference mixes in a wall's value),
and the cell value is the mean of its two faces along each axis. Cells outside
the heat domain (insulators, including the inflation band) get an escape field
(p_nearest_reachable - p) / sigma^2 that points back to the nearest cell the
heat reaches; free cells no source can reach get 0 and are marked unreachable.
"""
from __future__ import annotations

import numpy as np
from scipy import ndimage

from lhd.heat.solver import conducting_faces
from lhd.scenes.geometry import cell_centres


def log_heat(u: np.ndarray) -> np.ndarray:
    """log u with -inf where u == 0 (float64, no clamp)."""
    with np.errstate(divide="ignore"):
        return np.log(np.asarray(u, dtype=float))


def face_gradient_score(logu: np.ndarray, insulated: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """(..., H, W, 2) grad log u from face differences; logu (..., H, W)."""
    gx, gy = conducting_faces(insulated)
    with np.errstate(invalid="ignore"):
        fx = np.diff(logu, axis=-1) / dx            # (..., H, W-1), +x
        fy = -np.diff(logu, axis=-2) / dy           # (..., H-1, W), +y is up (row index down)
    fx = np.where(gx & np.isfinite(fx), fx, 0.0)
    fy = np.where(gy & np.isfinite(fy), fy, 0.0)
    s = np.zeros(logu.shape + (2,))
    s[..., :, 1:, 0] += 0.5 * fx
    s[..., :, :-1, 0] += 0.5 * fx
    s[..., 1:, :, 1] += 0.5 * fy
    s[..., :-1, :, 1] += 0.5 * fy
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
    s = face_gradient_score(log_heat(u), insulated, dx, dy)
    s[:, ~reachable] = 0.0
    for k in range(reachable.shape[0]):
        esc = escape_field(reachable[k], insulated)
        s[:, k] += esc[None] / (np.asarray(sigmas)[:, None, None, None] ** 2)
    return s.astype(np.float32)
