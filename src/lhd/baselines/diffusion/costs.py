"""The costs the diffusion baselines guide, project and choose with, in PyTorch. Units throughout.

Waypoints x are (B, K, N, 2): B samples, K waypoints, N robots, all robots of a sample on one
clock (waypoint k at the same time). The map is known to these baselines as MPD's is: its
clearance (distance to the nearest obstacle or the border) sampled on a lattice, read bilinearly.
"""
from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

LATTICE = 161          # clearance lattice points per side over [-1, 1] (spacing 0.0125)


def clearance_lattice(scene, n: int = LATTICE) -> tuple[torch.Tensor, tuple[float, float]]:
    """((1, 1, n, n) signed clearance of the scene at lattice points (x_j, y_i) over the workspace, row
    i: y ascending, as grid_sample reads it; the workspace's half extents (a, b)). Signed: inside an
    obstacle it is minus the depth (the distance transform of the inside), so that a cost's gradient
    points out of the obstacle from anywhere in it, as MPD's signed distance field does."""
    from scipy import ndimage
    a, b = scene.workspace.extent[1], scene.workspace.extent[3]
    xs, ys = np.linspace(-a, a, n), np.linspace(-b, b, n)
    pts = np.stack(np.meshgrid(xs, ys, indexing="xy"), -1)
    values = scene.clearance(pts)
    inside = values <= 0
    if inside.any():
        values = values - ndimage.distance_transform_edt(inside, sampling=(ys[1] - ys[0], xs[1] - xs[0]))
    return torch.from_numpy(values.astype(np.float32))[None, None], (a, b)


def clearance_at(lattice, q: torch.Tensor) -> torch.Tensor:
    """Signed clearance (...) at points q (..., 2), bilinear on the lattice (differentiable in q)."""
    values, (a, b) = lattice
    g = (q / q.new_tensor([a, b])).reshape(1, -1, 1, 2)
    return F.grid_sample(values, g, mode="bilinear", padding_mode="border", align_corners=True).reshape(q.shape[:-1])


def densify(x: torch.Tensor, m: int = 4) -> torch.Tensor:
    """(B, (K-1) m + 1, N, 2): m points per segment (the segment's start and m-1 between), then the end."""
    w = torch.arange(m, dtype=x.dtype) / m
    seg = x[:, :-1, None] * (1 - w)[None, None, :, None, None] + x[:, 1:, None] * w[None, None, :, None, None]
    return torch.cat([seg.flatten(1, 2), x[:, -1:]], dim=1)


def obstacle_cost(x: torch.Tensor, lattice, keep: float) -> torch.Tensor:
    """(B,) sum over the densified waypoints of max(0, keep - clearance)^2."""
    return (F.relu(keep - clearance_at(lattice, densify(x))) ** 2).flatten(1).sum(1)


def smoothness_cost(x: torch.Tensor) -> torch.Tensor:
    """(B,) sum of squared second differences |x_(k+1) - 2 x_k + x_(k-1)|^2 (a GP-like prior)."""
    return ((x[:, 2:] - 2 * x[:, 1:-1] + x[:, :-2]) ** 2).flatten(1).sum(1)


def pair_distances(x: torch.Tensor, dense: bool = False) -> torch.Tensor:
    """(B, K', P) distances of the P = N(N-1)/2 robot pairs at the densified waypoints (x already
    densified when `dense`)."""
    xd = x if dense else densify(x)
    i, j = torch.triu_indices(x.shape[2], x.shape[2], 1)
    return (xd[:, :, i] - xd[:, :, j]).norm(dim=-1)


def robot_cost(x: torch.Tensor, keep: float) -> torch.Tensor:
    """(B,) sum over pairs and densified waypoints of max(0, keep - distance)^2."""
    if x.shape[2] < 2:
        return x.new_zeros(len(x))
    return (F.relu(keep - pair_distances(x)) ** 2).flatten(1).sum(1)


def constraint_cost(x: torch.Tensor, constraints, rho: float) -> torch.Tensor:
    """MMD's soft constraints on single-robot samples x (B, K, 1, 2): each constraint (c (2,), k0, k1)
    adds sum_{k0 <= k <= k1} max(0, rho - |x_k - c|); (B,)."""
    total = x.new_zeros(len(x))
    for c, k0, k1 in constraints:
        d = (x[:, k0:k1 + 1, 0] - x.new_tensor(c)).norm(dim=-1)
        total = total + F.relu(rho - d).sum(1)
    return total


def violations(x: torch.Tensor, lattice, radius: float, d_safe: float) -> torch.Tensor:
    """(B,) the sample's collisions as its planner sees them: densified points closer than `radius`
    to an obstacle plus pair-points closer than d_safe."""
    xd = densify(x)
    bad = (clearance_at(lattice, xd) < radius).flatten(1).sum(1)
    if x.shape[2] > 1:
        bad = bad + (pair_distances(xd, dense=True) < d_safe).flatten(1).sum(1)
    return bad


def path_length(x: torch.Tensor) -> torch.Tensor:
    """(B,) summed over robots."""
    return (x[:, 1:] - x[:, :-1]).norm(dim=-1).flatten(1).sum(1)


def best_sample(x: torch.Tensor, lattice, radius: float, d_safe: float) -> int:
    """Index of the sample with the fewest violations, then the shortest and smoothest."""
    score = violations(x, lattice, radius, d_safe).double() * 1e6 + path_length(x).double() \
        + smoothness_cost(x).double()
    return int(torch.argmin(score))


def best_per_robot(x: torch.Tensor, lattice, radius: float, d_safe: float) -> torch.Tensor:
    """(K, N, 2) from independent per-robot samples x (B, K, N, 2): robot by robot, the sample with the
    fewest collisions with the map and with the robots chosen before it, then the shortest."""
    xd = densify(x)                                                     # (B, K', N, 2)
    obstacle = (clearance_at(lattice, xd) < radius).sum(1)              # (B, N)
    length = (x[:, 1:] - x[:, :-1]).norm(dim=-1).sum(1)                 # (B, N)
    chosen: list[int] = []
    for i in range(x.shape[2]):
        bad = obstacle[:, i].clone()
        for j, b in enumerate(chosen):
            bad += ((xd[:, :, i] - xd[b, :, j]).norm(dim=-1) < d_safe).sum(1)
        chosen.append(int(torch.argmin(bad.double() * 1e6 + length[:, i].double())))
    return torch.stack([x[b, :, i] for i, b in enumerate(chosen)], dim=1)


def guide(mean: torch.Tensor, cost, steps: int, lr: float, max_step: float) -> torch.Tensor:
    """`steps` gradient steps of cost (x -> (B,)) on mean (B, K, N, 2), each waypoint's step at most
    max_step long; the start and goal waypoints stay where they are."""
    x = mean.detach()
    for _ in range(steps):
        x = x.requires_grad_(True)
        g, = torch.autograd.grad(cost(x).sum(), x)
        step = lr * g
        n = step.norm(dim=-1, keepdim=True)
        step = step * torch.clamp(max_step / (n + 1e-12), max=1.0)
        step[:, 0], step[:, -1] = 0.0, 0.0
        x = (x - step).detach()
    return x
