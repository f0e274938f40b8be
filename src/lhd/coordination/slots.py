"""Arrival slots: where each of k robots sent to one object ends.

The slots are points of a hexagonal lattice of spacing slack * d_safe centred on the object (the
densest packing of discs d_safe apart), within the packing radius R(k) = eps + j(k) d_safe of the
validator (lhd.planning.validation.packing_radius), each with clearance >= slack * r and reachable
from the object on the grid, nearest to the object by its cost-to-go first (the object's own point
first). The lattice is tried at six turns; the first that fits k slots wins (else the one that fits
most). Every slot of that lattice is returned, not only k: robots are then matched to slots,
cheapest first (lhd.coordination.prioritised.greedy_slots), and a slot too near another robot's goal
or start is passed over for the next one (Table III at 30 robots: with only the k nearest, a group
whose slots lay near other objects' goals was left with robots and no slot).
"""
from __future__ import annotations

import numpy as np

from lhd.coordination.grid import CoordinationGrid
from lhd.geometry.clearance import Clearance
from lhd.geometry.grid import cell_of_point


def hex_lattice(centre: np.ndarray, spacing: float, radius: float, turn: float) -> np.ndarray:
    """(m, 2) points of a hexagonal lattice of this spacing through `centre`, turned by `turn` (rad),
    within `radius` of the centre, nearest first."""
    j = int(np.ceil(radius / spacing)) + 1
    a, b = np.meshgrid(np.arange(-2 * j, 2 * j + 1), np.arange(-2 * j, 2 * j + 1))
    p = spacing * np.stack([a + 0.5 * b, b * np.sqrt(3) / 2], axis=-1).reshape(-1, 2)
    c, s = np.cos(turn), np.sin(turn)
    p = p @ np.array([[c, s], [-s, c]])
    p = p[np.linalg.norm(p, axis=1) <= radius + 1e-12]
    return centre + p[np.argsort(np.linalg.norm(p, axis=1), kind="stable")]


def arrival_slots(grid: CoordinationGrid, clearance: Clearance, centre: np.ndarray, k: int, spacing: float,
                  radius: float, clearance_min: float, cost_to_go: np.ndarray,
                  region: np.ndarray | None = None) -> np.ndarray:
    """(m, 2) slots for k robots around `centre`, the best first (module docstring); cost_to_go (n,): the object's
    potential on the grid (inf where it cannot be reached); region (H, W) bool on the field's grid, or
    None: where the object may be (the grounding head's goal map): slots on it (and the centre) are
    kept before any off it (off_region)."""
    best = np.zeros((0, 2))
    for turn in np.arange(6) * np.pi / 18:                      # 0-50 degrees: the lattice's 60-degree period
        pts = hex_lattice(centre, spacing, radius, turn)
        pts = pts[clearance.point(pts) >= clearance_min]
        if not len(pts):
            continue
        price = cost_to_go[grid.cell_of(pts)] + np.linalg.norm(grid.centres[grid.cell_of(pts)] - pts, axis=1)
        pts, price = pts[np.isfinite(price)], price[np.isfinite(price)]
        off = off_region(pts, centre, region)
        pick = pts[np.lexsort((price, off))]
        if len(pick) > len(best):
            best = pick
        if len(best) >= k:
            break
    return best


def off_region(slots: np.ndarray, centre: np.ndarray, region: np.ndarray | None) -> np.ndarray:
    """(m,) bool: the slots (m, 2) off the region (H, W) bool where the object may be (None: none is),
    the centre never."""
    if region is None:
        return np.zeros(len(slots), bool)
    rows, cols = cell_of_point(slots, region.shape).T
    return ~region[rows, cols] & (np.linalg.norm(slots - centre, axis=1) > 1e-12)
