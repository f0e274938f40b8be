"""The language-conditioned score network, in one file.

    image (B, 3, H, W) in [0, 1]  --encode-->  ImageFeatures   (text- and level-independent, shared)
    ImageFeatures + text tokens   --decode-->  per-cell features h (B, C, H, W)
    h + sigma                     --read-out-> F = sigma * score  (B, L, H, W, 2), components (x, y)

* encoder: a convolutional pyramid over the image plus two coordinate channels
  (x, y in [-1, 1]); residual blocks, stride-2 downsampling; it also predicts the
  obstacle mask (an auxiliary segmentation head, used by the planner's safety shield).
* grounding: goal logits per cell = image key . instruction query (an auxiliary
  head trained on where the instructed object's instances are); the map enters
  every decoder stage, so the field's sinks follow the instruction, not every icon.
  The key is a 1x1 convolution of the two finest encoder levels; with
  `goal_context > 0` a residual branch over three levels and two 3x3 convolutions
  adds what lies around a cell (an icon's halo and outline against a blob of its colour),
  its last layer zero at start, so a checkpoint without it is fine-tuned from the same function.
  With `object_head` a class-agnostic head over the same three levels says where any object's
  icon is (trained on every icon of every picture, look-alikes its hard negatives); the goal map
  is then grounding AND object (and_logits): colour finds the instance, shape rules out a blob.
* decoder: the U-Net's upward path down to half resolution; every block is a residual
  block modulated by the pooled text embedding (FiLM) followed by cross-attention from
  the cells to the instruction's token embeddings; the bottleneck adds self-attention
  (global context: is that object walled in?). At full resolution a 1x1 convolution
  fuses the upsampled decoder features with the encoder's finest (wall-sharp) features:
  the per-instruction cost stays at the coarse levels.
* read-out: F(x, sigma) = W(sigma) h(x) + b(sigma), where W, b come from an MLP of the
  sinusoidal embedding of c_noise = ln(sigma) / 4 (EDM). Linear in h, so one decoder pass
  gives every level, and the bilinear read-out of F at a continuous position equals the
  read-out of h there: training at continuous positions and planning on the grid agree.

The network predicts F = sigma * score (EDM-style preconditioning: O(1) on the heat's
support at every level), so the score is F / sigma and the DSM loss with
lambda(sigma) = sigma^2 is |F_theta - sigma * score|^2.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn as nn
import torch.nn.functional as F_

from lhd.config import ModelConfig
from lhd.geometry.grid import half_extent
from lhd.geometry.readout import bilinear_grid


def sinusoidal_embedding(x: torch.Tensor, dim: int) -> torch.Tensor:
    """(N,) -> (N, dim): [cos(x w_k), sin(x w_k)], w_k geometric from 1 to 1000."""
    half = dim // 2
    freqs = torch.exp(torch.linspace(0.0, math.log(1000.0), half, device=x.device, dtype=x.dtype))
    ang = x[:, None] * freqs[None, :]
    return torch.cat([torch.cos(ang), torch.sin(ang)], dim=-1)


def c_noise(sigma: torch.Tensor) -> torch.Tensor:
    """EDM's noise conditioning input ln(sigma) / 4."""
    return torch.log(sigma) / 4.0


def groups(c: int) -> int:
    return math.gcd(c, 8)


class ResBlock(nn.Module):
    """GN-SiLU-conv x2 with a residual path; optional FiLM from a condition vector (B, cond)."""

    def __init__(self, c_in: int, c_out: int, cond: int | None = None):
        super().__init__()
        self.norm1, self.conv1 = nn.GroupNorm(groups(c_in), c_in), nn.Conv2d(c_in, c_out, 3, padding=1)
        self.norm2, self.conv2 = nn.GroupNorm(groups(c_out), c_out), nn.Conv2d(c_out, c_out, 3, padding=1)
        self.skip = nn.Identity() if c_in == c_out else nn.Conv2d(c_in, c_out, 1)
        self.film = None if cond is None else nn.Linear(cond, 2 * c_out)

    def forward(self, x: torch.Tensor, cond: torch.Tensor | None = None) -> torch.Tensor:
        h = self.conv1(F_.silu(self.norm1(x)))
        h = self.norm2(h)
        if self.film is not None:
            scale, shift = self.film(cond)[:, :, None, None].chunk(2, dim=1)
            h = h * (1 + scale) + shift
        return self.skip(x) + self.conv2(F_.silu(h))


class Attention(nn.Module):
    """Multi-head attention from the cells of x (B, C, H, W) to a context (B, T, D) with a mask
    (B, T) (True = attend), or to the cells themselves (self-attention, context None)."""

    def __init__(self, c: int, heads: int, context_dim: int | None = None):
        super().__init__()
        self.heads = heads
        self.norm = nn.GroupNorm(groups(c), c)
        self.q = nn.Linear(c, c)
        self.kv = nn.Linear(context_dim or c, 2 * c)
        self.out = nn.Linear(c, c)
        nn.init.zeros_(self.out.weight)
        nn.init.zeros_(self.out.bias)

    def forward(self, x: torch.Tensor, context: torch.Tensor | None = None,
                mask: torch.Tensor | None = None) -> torch.Tensor:
        b, c, hh, ww = x.shape
        q_in = self.norm(x).flatten(2).transpose(1, 2)                     # (B, HW, C)
        ctx = q_in if context is None else context
        k, v = self.kv(ctx).chunk(2, dim=-1)

        def split(t):
            return t.reshape(b, t.shape[1], self.heads, c // self.heads).transpose(1, 2)

        attn_mask = None if mask is None else mask[:, None, None, :]
        o = F_.scaled_dot_product_attention(split(self.q(q_in)), split(k), split(v), attn_mask=attn_mask)
        o = self.out(o.transpose(1, 2).reshape(b, hh * ww, c))
        return x + o.transpose(1, 2).reshape(b, c, hh, ww)


@dataclass
class ImageFeatures:
    """The encoder's pyramid (finest first), obstacle logits (B, 1, H, W) and grounding keys
    (B, C, H, W); shared by all instructions on the image."""
    skips: list[torch.Tensor]
    obstacle_logits: torch.Tensor
    goal_keys: torch.Tensor
    object_logits: torch.Tensor | None = None     # (B, 1, H, W) with the object head, else None

    def expand(self, index: torch.Tensor) -> "ImageFeatures":
        """Features of image index[k] for each instruction k (no copy for a single image)."""
        if self.obstacle_logits.shape[0] == 1:
            n = len(index)
            ex = lambda t: None if t is None else t.expand(n, *t.shape[1:])
        else:
            ex = lambda t: None if t is None else t[index]
        return ImageFeatures([ex(s) for s in self.skips], ex(self.obstacle_logits), ex(self.goal_keys),
                             ex(self.object_logits))


def goal_context_branch(c_in: int, width: int, c_out: int) -> nn.Sequential:
    """The grounding keys' context branch: 1x1 (c_in -> width), two 3x3 (5 x 5 cells more around a
    cell), 1x1 (width -> c_out) initialised to zero: adding it leaves a trained model's keys unchanged."""
    out = nn.Conv2d(width, c_out, 1)
    nn.init.zeros_(out.weight)
    nn.init.zeros_(out.bias)
    return nn.Sequential(nn.Conv2d(c_in, width, 1), nn.SiLU(), nn.Conv2d(width, width, 3, padding=1), nn.SiLU(),
                         nn.Conv2d(width, width, 3, padding=1), nn.SiLU(), out)


OBJECT_BIAS = 6.0      # the object head's logit at start (sigmoid 0.9975: every cell an object, the goal map unchanged)
FALLBACK_MAX_SHARE = 0.05  # gate_by_objects' fallback: a grounding marking more of the cells is no instance. Measured
                           # (docs/vision.md): the fallbacks that find an icon against clutter mark 0-1.9 % of the
                           # 64 x 64 grid; a white mug blurred (1.2 px) into the light floor, 16-40 %


def object_head(c_in: int, width: int) -> nn.Sequential:
    """The class-agnostic object head: 1x1 (c_in -> width), two 3x3, 1x1 (width -> 1) with zero weights
    and bias OBJECT_BIAS, so a checkpoint without it is fine-tuned from (nearly) the same goal map."""
    out = nn.Conv2d(width, 1, 1)
    nn.init.zeros_(out.weight)
    nn.init.constant_(out.bias, OBJECT_BIAS)
    return nn.Sequential(nn.Conv2d(c_in, width, 1), nn.SiLU(), nn.Conv2d(width, width, 3, padding=1), nn.SiLU(),
                         nn.Conv2d(width, width, 3, padding=1), nn.SiLU(), out)


def and_logits(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """The logit of sigmoid(a) * sigmoid(b): both hold (elementwise, numerically stable)."""
    log_p = F_.logsigmoid(a) + F_.logsigmoid(b)
    return log_p - torch.log((-torch.expm1(log_p)).clamp(min=1e-12))          # log p - log(1 - p)


def gate_by_objects(goal_logits: torch.Tensor, object_logits: torch.Tensor | None, fallback: bool = True
                    ) -> torch.Tensor:
    """Goal logits (B, 1, H, W) AND the object logits (and_logits; None, a model without the object head:
    the goal logits as they are): a cell of the instruction's colour that
    is no object's icon (a look-alike) is no goal. With `fallback`, where the AND leaves an instruction no
    goal cell at all (logit > 0), its grounding alone, if that marks at most FALLBACK_MAX_SHARE of the
    cells: the object head may miss an icon (clutter against its halo), and a goal on a look-alike still
    beats none; a grounding over much of the floor has lost the object, and the AND's "no goal" stands,
    as the network without the head gives it. Training takes the AND alone (the forward)."""
    if object_logits is None:
        return goal_logits
    gated = and_logits(goal_logits, object_logits)
    if not fallback:
        return gated
    kept = gated.amax(dim=(1, 2, 3), keepdim=True) > 0
    spread = (goal_logits > 0).float().mean(dim=(1, 2, 3), keepdim=True) > FALLBACK_MAX_SHARE
    return torch.where(kept | spread, gated, goal_logits)


NORM_MEAN, NORM_STD = 0.26, 0.33    # mean and std of 2x - 1 over the training renders (200 layouts)


def normalise_image(image: torch.Tensor) -> torch.Tensor:
    """(B, 3, H, W) in [0, 1] -> each image standardised over its pixels and channels, then given the
    training renders' typical mean and std of 2x - 1 (NORM_MEAN, NORM_STD), so that a stem trained on
    2x - 1 reads it alike: invariant to any brightness gain and offset of the whole picture (the paper's
    Light and Dark shifts), colours kept. A uniform image stays uniform (std floor 1e-2)."""
    mean = image.mean(dim=(1, 2, 3), keepdim=True)
    std = image.std(dim=(1, 2, 3), keepdim=True).clamp_min(1e-2)
    return (image - mean) / std * NORM_STD + NORM_MEAN


class ScoreNet(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg.validate()
        ch = cfg.channels
        self.stem = nn.Conv2d(5, ch[0], 3, padding=1)
        self.enc = nn.ModuleList([ResBlock(ch[0], ch[0])] + [ResBlock(ch[i - 1], ch[i]) for i in range(1, len(ch))])
        self.down = nn.ModuleList([nn.Conv2d(ch[i], ch[i], 3, stride=2, padding=1) for i in range(len(ch) - 1)])
        self.obstacle_head = nn.Sequential(nn.Conv2d(ch[0], ch[0], 3, padding=1), nn.SiLU(), nn.Conv2d(ch[0], 1, 1))
        cond = ch[-1]
        self.text_pool = nn.Sequential(nn.Linear(cfg.text_dim, cond), nn.SiLU(), nn.Linear(cond, cond))
        gk = ch[0]
        self.goal_key = nn.Conv2d(ch[0] + ch[1], gk, 1)
        self.goal_context = None if not cfg.goal_context else goal_context_branch(sum(ch[:3]), cfg.goal_context, gk)
        self.object_head = None if not cfg.object_head else object_head(sum(ch[:3]), cfg.object_head)
        self.goal_query = nn.Sequential(nn.Linear(cfg.text_dim, gk), nn.SiLU(), nn.Linear(gk, gk))
        n_dec = len(ch) - 2
        self.goal_in = nn.ModuleList([nn.Conv2d(1, c, 3, padding=1)
                                      for c in [ch[-1]] + [ch[i] for i in reversed(range(1, len(ch) - 1))]][: n_dec + 1])
        self.mid = ResBlock(ch[-1], ch[-1], cond)
        self.mid_self = Attention(ch[-1], cfg.heads)
        self.mid_cross = Attention(ch[-1], cfg.heads, cfg.text_dim)
        self.dec = nn.ModuleList([ResBlock(ch[i + 1] + ch[i], ch[i], cond) for i in reversed(range(1, len(ch) - 1))])
        self.dec_cross = nn.ModuleList([Attention(ch[i], cfg.heads, cfg.text_dim) for i in reversed(range(1, len(ch) - 1))])
        self.out_norm = nn.GroupNorm(groups(ch[1]), ch[1])
        self.fuse = nn.Conv2d(ch[1] + ch[0] + 1, cfg.head_width, 1)
        self.basis = nn.Conv2d(cfg.head_width, cfg.head_width, 1)
        self.level_mlp = nn.Sequential(nn.Linear(cfg.embed_dim, 128), nn.SiLU(), nn.Linear(128, 128), nn.SiLU(),
                                       nn.Linear(128, 2 * cfg.head_width + 2))

    # -- the three stages ------------------------------------------------------------------
    def encode(self, image: torch.Tensor) -> ImageFeatures:
        """image (B, 3, H, W) in [0, 1]; H, W divisible by 2^(levels-1). The coordinate channels are
        the cell centres in workspace units (lhd.geometry.grid: [-a, a] x [-b, b], the longer side [-1, 1])."""
        b, _, hh, ww = image.shape
        a, bb = half_extent((hh, ww))
        ys = torch.linspace(bb * (1 - 1 / hh), -bb * (1 - 1 / hh), hh, device=image.device, dtype=image.dtype)
        xs = torch.linspace(-a * (1 - 1 / ww), a * (1 - 1 / ww), ww, device=image.device, dtype=image.dtype)
        coords = torch.stack(torch.meshgrid(xs, ys, indexing="xy"), dim=0).expand(b, 2, hh, ww)
        x = normalise_image(image) if self.cfg.input_norm == "image" else image * 2 - 1
        h = self.stem(torch.cat([x, coords], dim=1))
        skips = []
        for i, block in enumerate(self.enc):
            if i > 0:
                h = self.down[i - 1](h)
            h = block(h)
            skips.append(h)
        f0, f1 = skips[0], skips[1]
        keys = self.goal_key(torch.cat([f0, F_.interpolate(f1, size=f0.shape[-2:], mode="nearest")], dim=1))
        objects = None
        if self.goal_context is not None or self.object_head is not None:     # the three finest levels
            up = [F_.interpolate(f, size=f0.shape[-2:], mode="bilinear", align_corners=False) for f in skips[1:3]]
            three = torch.cat([f0, *up], dim=1)
            if self.goal_context is not None:
                keys = keys + self.goal_context(three)
            if self.object_head is not None:
                objects = self.object_head(three)
        return ImageFeatures(skips, self.obstacle_head(f0), keys, objects)

    def grounding(self, feats: ImageFeatures, pooled: torch.Tensor) -> torch.Tensor:
        """The grounding head's goal logits (B, 1, H, W): where the instructed object is in the image, from
        the dot product of per-cell image keys and a query of the pooled instruction embedding (B, D)."""
        q = self.goal_query(pooled)
        return torch.einsum("bchw,bc->bhw", feats.goal_keys, q)[:, None] / math.sqrt(feats.goal_keys.shape[1])

    def ground(self, feats: ImageFeatures, pooled: torch.Tensor, fallback: bool = True) -> torch.Tensor:
        """Goal logits (B, 1, H, W): the grounding, and with the object head gate_by_objects of it
        (fallback=False: the AND alone, as training's forward takes it)."""
        return gate_by_objects(self.grounding(feats, pooled), feats.object_logits, fallback)

    def decode(self, feats: ImageFeatures, tokens: torch.Tensor, mask: torch.Tensor, pooled: torch.Tensor,
               goal_logits: torch.Tensor | None = None) -> torch.Tensor:
        """Per-cell basis features (B, head_width, H, W) for instruction tokens (B, T, D), mask (B, T), pooled (B, D).

        The grounding map (sigmoid of `ground`) enters every stage, max-pooled to its resolution:
        the coarse stages turn "the goal is here" into directions around the walls."""
        cond = self.text_pool(pooled)
        goal = torch.sigmoid(self.ground(feats, pooled) if goal_logits is None else goal_logits)
        h = feats.skips[-1] + self.goal_in[0](F_.adaptive_max_pool2d(goal, feats.skips[-1].shape[-2:]))
        h = self.mid(h, cond)
        h = self.mid_cross(self.mid_self(h), tokens, mask)
        for block, cross, skip, gin in zip(self.dec, self.dec_cross, reversed(feats.skips[1:-1]), self.goal_in[1:]):
            h = F_.interpolate(h, size=skip.shape[-2:], mode="nearest")
            h = block(torch.cat([h, skip], dim=1), cond) + gin(F_.adaptive_max_pool2d(goal, skip.shape[-2:]))
            h = cross(h, tokens, mask)
        # full resolution: the coarse text-conditioned features fused with the image's finest features
        h = F_.interpolate(F_.silu(self.out_norm(h)), size=feats.skips[0].shape[-2:], mode="bilinear",
                           align_corners=False)
        h = F_.silu(self.fuse(torch.cat([h, feats.skips[0], goal], dim=1)))
        return F_.silu(self.basis(h))

    def readout_weights(self, sigma: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """W (L, 2, head_width) and b (L, 2) of the read-out at levels sigma (L,) units."""
        p = self.level_mlp(sinusoidal_embedding(c_noise(sigma), self.cfg.embed_dim))
        hw = self.cfg.head_width
        return p[:, :2 * hw].reshape(-1, 2, hw), p[:, 2 * hw:]

    def field(self, basis: torch.Tensor, sigma: torch.Tensor) -> torch.Tensor:
        """F = sigma * score on the grid: basis (B, C, H, W), sigma (L,) -> (B, L, H, W, 2) (x, y)."""
        w, b = self.readout_weights(sigma)
        return torch.einsum("lkc,bchw->blhwk", w, basis) + b[None, :, None, None, :]

    def field_at(self, basis: torch.Tensor, sigma: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
        """F at continuous positions pos (B, L, M, 2) (x, y units), bilinear: -> (B, L, M, 2)."""
        b_, l_, m_, _ = pos.shape
        hx = bilinear_grid(basis, pos.reshape(b_, l_ * m_, 2)).reshape(b_, -1, l_, m_)   # (B, C, L, M)
        w, b = self.readout_weights(sigma)
        return torch.einsum("lkc,bclm->blmk", w, hx) + b[None, :, None, :]

    def forward(self, image, tokens, mask, pooled, sigma, pos=None):
        """One instruction per image: F on the grid (B, L, H, W, 2), or at positions pos
        (B, L, M, 2) -> (B, L, M, 2); the obstacle logits and the grounding's goal logits (B, 1, H, W)
        (before the object gate: the decoder reads them gated, gate_by_objects with fallback=False); the
        object logits (B, 1, H, W), None without the object head."""
        feats = self.encode(image)
        goal = self.grounding(feats, pooled)
        basis = self.decode(feats, tokens, mask, pooled, gate_by_objects(goal, feats.object_logits, fallback=False))
        f = self.field(basis, sigma) if pos is None else self.field_at(basis, sigma, pos)
        return f, feats.obstacle_logits, goal, feats.object_logits


def count_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
