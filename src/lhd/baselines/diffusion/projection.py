"""SMD's projection of a joint sample onto the feasible set, by an augmented Lagrangian in PyTorch.

    min_p |p - x|^2 + sum_t |p_(t+1) - p_t|^2
    s.t.  clearance(p_i(t)) >= r + m          (obstacles and border, at densified waypoints)
          |p_i(t) - p_j(t)| >= d_safe + m      (every pair, densified)
          |p_i(t+1) - p_i(t)| <= v_max         (speed limit per waypoint)
          p(0), p(K-1) fixed                   (start and goal)

Constraints are written g(p) <= 0. Outer iterations: the inner problem
f(p) + 1/(2 rho) sum (max(0, lambda + rho g)^2 - lambda^2) is minimised by a few Adam steps (their
size decaying by LR_DECAY per iteration), then lambda <- max(0, lambda + rho g), rho <- growth * rho,
until max g <= tol. (SMD's code solves the inner problem with IPOPT.)
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

from lhd.baselines.diffusion.costs import clearance_at, densify, pair_distances

LR_DECAY = 0.97      # per outer iteration


def constraint_values(p: torch.Tensor, lattice, keep_obstacle: float, keep_robot: float,
                      speed: float) -> torch.Tensor:
    """(B, M) every constraint g <= 0 of each sample p (B, K, N, 2), flattened."""
    pd = densify(p)
    parts = [(keep_obstacle - clearance_at(lattice, pd)).flatten(1),
             ((p[:, 1:] - p[:, :-1]).norm(dim=-1) - speed).flatten(1)]
    if p.shape[2] > 1:
        parts.append((keep_robot - pair_distances(pd, dense=True)).flatten(1))
    return torch.cat(parts, dim=1)


def project(x: torch.Tensor, lattice, keep_obstacle: float, keep_robot: float, speed: float,
            iterations: int, inner: int, rho: float, growth: float, tol: float, lr: float = 0.01) -> torch.Tensor:
    """The projection of samples x (B, K, N, 2) (module docstring); ends stay fixed."""
    x = x.detach()
    p = x.clone().requires_grad_(True)
    opt = torch.optim.Adam([p], lr=lr)
    with torch.no_grad():
        lam = torch.zeros_like(constraint_values(x, lattice, keep_obstacle, keep_robot, speed))
    free = torch.ones_like(x)
    free[:, 0], free[:, -1] = 0.0, 0.0
    for it in range(iterations):
        opt.param_groups[0]["lr"] = lr * LR_DECAY ** it        # Adam's steps shrink as the multipliers settle
        for _ in range(inner):
            g = constraint_values(p, lattice, keep_obstacle, keep_robot, speed)
            f = ((p - x) ** 2).flatten(1).sum(1) + ((p[:, 1:] - p[:, :-1]) ** 2).flatten(1).sum(1)
            penalty = (F.relu(lam + rho * g) ** 2 - lam ** 2).sum(1) / (2 * rho)
            opt.zero_grad(set_to_none=True)
            (f + penalty).sum().backward()
            p.grad.mul_(free)
            opt.step()
        with torch.no_grad():
            g = constraint_values(p, lattice, keep_obstacle, keep_robot, speed)
            lam = F.relu(lam + rho * g)
            rho *= growth
            if float(g.max()) <= tol:
                break
    return p.detach()
