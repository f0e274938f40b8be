"""The baselines' trajectory model: a temporal U-Net over K waypoints of N robots (MPD's kind).

    x (B, K, N, 2) noisy waypoints, k (B,) step, image (B, H, W, 3) map, ends (B, N, 4) starts and
    goals -> epsilon (B, K, N, 2).

The waypoint sequence is a 1-D signal of 2N channels. Every residual block is modulated (FiLM) by
one condition vector: the step embedding + a small CNN's code of the map image + an MLP's code of
the starts and goals. With `local_features` F > 0 the map also enters where each robot is: a
second small CNN turns the image into an F-channel feature map, which is read (bilinearly) at
every robot's current noisy waypoints and fed in beside them (2N + NF input channels), so the
model sees the obstacles along the path it is denoising, not only a summary of the map.
`condition` computes the map and ends part once per plan; `denoise` runs the U-Net for any number
of steps on it.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import torch
import torch.nn as nn
import torch.nn.functional as F

from lhd.config import TrajectoryModelConfig


class Context(NamedTuple):
    """The per-plan part of the condition: vector (B, cond_dim) and, with local features, the
    feature map (1 or B, F, H', W') read at the waypoints."""
    vector: torch.Tensor
    features: torch.Tensor | None


def step_embedding(k: torch.Tensor, dim: int) -> torch.Tensor:
    """Sinusoidal embedding (B, dim) of step indices k (B,)."""
    half = dim // 2
    freqs = torch.exp(-math.log(10_000.0) * torch.arange(half, dtype=torch.float32, device=k.device) / half)
    a = k.float()[:, None] * freqs[None]
    return torch.cat([a.sin(), a.cos()], dim=1)


def image_tensor(image: torch.Tensor) -> torch.Tensor:
    """(B, H, W, 3) uint8 or [0, 1] float image -> (B, 3, H, W) float in [-0.5, 0.5]."""
    x = image.float().permute(0, 3, 1, 2)
    return (x / 255.0 if image.dtype == torch.uint8 else x) - 0.5


class MapEncoder(nn.Module):
    """(B, 3, H, W) image from image_tensor -> (B, dim): four stride-2 convolutions, then a linear."""

    def __init__(self, resolution: int, dim: int):
        super().__init__()
        chans = (3, 16, 32, 64, 64)
        self.convs = nn.ModuleList(nn.Conv2d(a, b, 3, stride=2, padding=1) for a, b in zip(chans, chans[1:]))
        self.out = nn.Linear(64 * (resolution // 16) ** 2, dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for conv in self.convs:
            x = F.mish(conv(x))
        return self.out(x.flatten(1))


class LocalMapEncoder(nn.Module):
    """(B, 3, H, W) image -> (B, F, H/2, W/2) features: a full-resolution convolution, one of stride
    2, then two at half resolution (the second dilated); receptive field about 15 pixels."""

    def __init__(self, features: int, width: int = 16):
        super().__init__()
        self.convs = nn.ModuleList([nn.Conv2d(3, width, 3, padding=1), nn.Conv2d(width, width, 3, stride=2, padding=1),
                                    nn.Conv2d(width, width, 3, padding=2, dilation=2)])
        self.out = nn.Conv2d(width, features, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for conv in self.convs:
            x = F.mish(conv(x))
        return self.out(x)


def read_features(features: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """Features (1 or B, F, H', W') read bilinearly at waypoints x (B, K, N, 2) in workspace
    coordinates ([-1, 1]^2, image row 0 at y = +1; zero outside the map) -> (B, N F, K)."""
    b, horizon, n, _ = x.shape
    grid = torch.stack([x[..., 0], -x[..., 1]], dim=-1)
    f = F.grid_sample(features.expand(b, -1, -1, -1), grid, mode="bilinear", padding_mode="zeros",
                      align_corners=False)                             # (B, F, K, N)
    return f.permute(0, 3, 1, 2).reshape(b, n * f.shape[1], horizon)


class ResBlock(nn.Module):
    """Two 1-D convolutions (GroupNorm, Mish); the condition scales and shifts the first's output."""

    def __init__(self, c_in: int, c_out: int, cond_dim: int):
        super().__init__()
        self.conv1, self.conv2 = nn.Conv1d(c_in, c_out, 5, padding=2), nn.Conv1d(c_out, c_out, 5, padding=2)
        self.norm1, self.norm2 = nn.GroupNorm(8, c_out), nn.GroupNorm(8, c_out)
        self.film = nn.Linear(cond_dim, 2 * c_out)
        self.skip = nn.Conv1d(c_in, c_out, 1) if c_in != c_out else nn.Identity()

    def forward(self, x: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        scale, shift = self.film(cond)[:, :, None].chunk(2, dim=1)
        h = F.mish(self.norm1(self.conv1(x)) * (1 + scale) + shift)
        h = F.mish(self.norm2(self.conv2(h)))
        return h + self.skip(x)


class TrajectoryUNet(nn.Module):
    """Epsilon prediction for waypoint sequences (module docstring)."""

    def __init__(self, cfg: TrajectoryModelConfig):
        super().__init__()
        self.cfg = cfg
        c, d, n = cfg.channels, cfg.cond_dim, cfg.robots
        self.step_mlp = nn.Sequential(nn.Linear(cfg.embed_dim, d), nn.Mish(), nn.Linear(d, d))
        self.map = MapEncoder(cfg.resolution, d)
        self.local = LocalMapEncoder(cfg.local_features) if cfg.local_features else None
        self.ends = nn.Sequential(nn.Linear(4 * n, d), nn.Mish(), nn.Linear(d, d))
        self.inp = nn.Conv1d((2 + cfg.local_features) * n, c[0], 5, padding=2)
        self.down = nn.ModuleList(nn.ModuleList([ResBlock(a, b, d), ResBlock(b, b, d)])
                                  for a, b in zip((c[0],) + c[:-1], c))
        self.pool = nn.ModuleList(nn.Conv1d(b, b, 3, stride=2, padding=1) for b in c[:-1])
        self.mid = nn.ModuleList([ResBlock(c[-1], c[-1], d), ResBlock(c[-1], c[-1], d)])
        self.unpool = nn.ModuleList(nn.ConvTranspose1d(b, b, 4, stride=2, padding=1) for b in reversed(c[1:]))
        self.up = nn.ModuleList(nn.ModuleList([ResBlock(a + b, a, d), ResBlock(a, a, d)])
                                for a, b in zip(reversed(c[:-1]), reversed(c[1:])))
        self.out = nn.Conv1d(c[0], 2 * n, 1)

    def condition(self, image: torch.Tensor, ends: torch.Tensor) -> Context:
        """The map's and the ends' part of the condition; ends (B, N, 4) start x, y, goal x, y.
        One image (1, H, W, 3) serves every row of ends."""
        im = image_tensor(image)
        vector = self.map(im).expand(len(ends), -1) + self.ends(ends.reshape(len(ends), -1).float())
        return Context(vector, None if self.local is None else self.local(im))

    def denoise(self, x: torch.Tensor, k: torch.Tensor, context: Context) -> torch.Tensor:
        """epsilon (B, K, N, 2) of x (B, K, N, 2) at steps k (B,) under `context` from condition()."""
        b, horizon, n, _ = x.shape
        cond = context.vector + self.step_mlp(step_embedding(k, self.cfg.embed_dim))
        h = x.reshape(b, horizon, 2 * n).transpose(1, 2)
        if context.features is not None:
            h = torch.cat([h, read_features(context.features, x)], dim=1)
        h = self.inp(h)
        skips = []
        for i, (r1, r2) in enumerate(self.down):
            h = r2(r1(h, cond), cond)
            if i < len(self.pool):
                skips.append(h)
                h = self.pool[i](h)
        for r in self.mid:
            h = r(h, cond)
        for unpool, (r1, r2) in zip(self.unpool, self.up):
            h = unpool(h)
            h = r2(r1(torch.cat([h, skips.pop()], dim=1), cond), cond)
        return self.out(h).transpose(1, 2).reshape(b, horizon, n, 2)

    def forward(self, x, k, image, ends):
        return self.denoise(x, k, self.condition(image, ends))
