"""`lhd train`: denoising score matching of the ScoreNet against exact heat fields.

Loss per example and level, lambda(sigma) = sigma^2 (the paper), with the network's
output F = sigma * s_theta:

    points: mean over positions x ~ u_t (a uniform_share uniform)  |F_theta(x) - sigma grad log u_t(x)|^2
    dense:  sum over cells of ((1 - rho - delta) u_t + rho / HW + delta u'_t) |F_theta - sigma grad log u_t|^2

where rho = uniform_share and delta = distractor_share, u'_t the heat of another object on the
same image (the places a field that ignores the instruction would wrongly lead to).

plus obstacle_weight x the BCE of the auxiliary obstacle mask, goal_weight x that of the
grounding map (grounding_loss; lookalike_weight: clutter in an object's colour as hard
negatives) and, with the model's object head, object_weight x that of where any icon is
(object_loss). Batches are a deterministic function of (seed, rank, step), so --resume
continues the same stream, and `prefetch` of them are made ahead in a second process
(lhd.training.stream). Under torchrun (WORLD_SIZE > 1) the model is wrapped in
DistributedDataParallel (NCCL on CUDA, gloo on CPU); rank 0 writes checkpoints
and logs, and every rank records a checksum of its final weights in
DIR/ranks/rank<r>.json. Ctrl-C writes a checkpoint before exiting.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F_

from lhd.config import TrainConfig
from lhd.device import resolve_device
from lhd.geometry.readout import bilinear_grid
from lhd.heat.schedule import HeatSchedule
from lhd.io import atomic_write_text
from lhd.model.checkpoint import CheckpointError, load_checkpoint, load_optimizer_state, save_checkpoint
from lhd.model.unet import ScoreNet, count_parameters, gate_by_objects
from lhd.scenes.geometry import mask_symmetry, symmetry
from lhd.text.encoders import load_encoder
from lhd.training.batches import (AUGMENT_LEVELS, camera_augment, photometric, sample_positions, scene_augment_marked,
                                  training_instructions)
from lhd.training.data import DataError, generate, load_split
from lhd.training.stream import BatchStream


def learning_rate(cfg: TrainConfig, step: int) -> float:
    """Linear warm-up, then cosine decay to 10% of lr at cfg.steps."""
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    p = min(1.0, (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps))
    return cfg.lr * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * p)))


def field_at_grid_positions(field: torch.Tensor, pos: torch.Tensor) -> torch.Tensor:
    """Bilinear read-out of target fields (B, L, H, W, 2) at positions (B, L, M, 2) -> (B, L, M, 2),
    the same interpolation as ScoreNet.field_at (so targets and predictions are read alike)."""
    b, l_, h, w, _ = field.shape
    out = bilinear_grid(field.reshape(b * l_, h, w, 2).permute(0, 3, 1, 2), pos.reshape(b * l_, -1, 2))
    return out.permute(0, 2, 1).reshape(b, l_, -1, 2)


class Batcher:
    """Deterministic batches from the in-memory data split."""

    def __init__(self, cfg: TrainConfig, data: dict, text, texts_of_kind: list[np.ndarray]):
        self.cfg, self.data, self.text, self.texts_of_kind = cfg, data, text, texts_of_kind
        if cfg.augment in AUGMENT_LEVELS and AUGMENT_LEVELS[cfg.augment].fine_p > 0 and "fine" not in data:
            raise DataError(f"augment {cfg.augment!r} needs the data's fine pictures (lhd-data/3); "
                            "generate the data again")

    def __call__(self, rng: np.random.Generator, index: np.ndarray, augment: bool = True) -> dict[str, torch.Tensor]:
        cfg, d = self.cfg, self.data
        imgs, obst, fields, wts, dis, clean, looks, sharp, icons = [], [], [], [], [], [], [], [], []
        level = AUGMENT_LEVELS.get(cfg.augment)           # None: the paper's photometric augmentation
        for i in index:
            k = int(rng.integers(8)) if augment else 0
            levels = len(d["weights"][i])
            # the heat of another object on this image (a distractor), transformed with the example
            sib = int(d["sibling"][i]) if cfg.distractor_share > 0 else -1
            w = d["weights"][i] if sib < 0 else np.concatenate([d["weights"][i], d["weights"][sib]])
            image = d["image"][i]
            look = np.zeros(image.shape[:2], dtype=bool)
            clean.append(bool(augment and level and level.clean_p > 0 and rng.random() < level.clean_p))
            sharp.append(bool(augment and level and not clean[-1] and level.sharp_p > 0 and rng.random() < level.sharp_p))
            if augment and level and not clean[-1]:
                if not sharp[-1] and level.fine_p > 0 and rng.random() < level.fine_p:  # no draw otherwise: older runs repeat
                    image = d["fine"][i]
                image, look = scene_augment_marked(image, d["obstacles"][i], d["icons"][i], rng, level)
            im, ob, f, w = symmetry(k, image, d["obstacles"][i], d["field"][i], w)
            if cfg.lookalike_weight > 0:                # the look-alikes' pixels, transformed alike
                looks.append(mask_symmetry(k, look))
            if cfg.model.object_head:                   # every object's icon and halo, transformed alike
                icons.append(mask_symmetry(k, d["icons"][i] > 0))
            imgs.append(im), obst.append(ob), fields.append(f), wts.append(w[:levels])
            if cfg.distractor_share > 0:
                dis.append(w[levels:] if sib >= 0 else np.full_like(w, 1.0 / w[0].size))
        imgs = np.stack(imgs)
        if not augment or cfg.augment == "none":                # "none": the symmetry only
            image = imgs.astype(np.float32) / 255.0
        else:
            image = camera_augment(imgs, rng, level, np.array(sharp)) if level else photometric(imgs, rng)
            image[clean] = imgs[clean].astype(np.float32) / 255.0        # clean_p: as rendered
        weights = np.stack(wts).astype(np.float32)
        distractor = np.stack(dis).astype(np.float32) if dis else None
        text_id = np.array([rng.choice(self.texts_of_kind[int(d["kind"][i])]) for i in index])
        out = {"image": torch.from_numpy(image).permute(0, 3, 1, 2).contiguous(),   # one layout, made anywhere
               "obstacles": torch.from_numpy(np.stack(obst).astype(np.float32))[:, None],
               "field": torch.from_numpy(np.stack(fields).astype(np.float32)),
               "weights": torch.from_numpy(weights),
               "tokens": torch.from_numpy(self.text.tokens[text_id]),
               "mask": torch.from_numpy(self.text.mask[text_id]),
               "pooled": torch.from_numpy(self.text.pooled[text_id])}
        if cfg.objective == "points":
            out["pos"] = torch.from_numpy(sample_positions(weights, cfg.points_per_level, cfg.uniform_share, rng,
                                                           distractor, cfg.distractor_share))
        elif cfg.distractor_share > 0:
            out["distractor"] = torch.from_numpy(distractor)
        if looks:
            out["lookalikes"] = torch.from_numpy(np.stack(looks).astype(np.float32))[:, None]
        if icons:
            out["icons"] = torch.from_numpy(np.stack(icons).astype(np.float32))[:, None]
        return out


def dsm_loss(pred: torch.Tensor, target: torch.Tensor, pos: torch.Tensor | None = None,
             weights: torch.Tensor | None = None, uniform_share: float = 0.0, distractor: torch.Tensor | None = None,
             distractor_share: float = 0.0) -> torch.Tensor:
    """Denoising score matching with lambda(sigma) = sigma^2 (a scalar, the mean over examples and levels):

        lambda(sigma) |s_theta(x, sigma) - grad log u_t(x)|^2 = |F_theta(x) - sigma grad log u_t(x)|^2

    with F_theta = sigma s_theta the network's output and `target` the exact sigma grad log u_t
    on the grid, (B, L, H, W, 2). Points (`pos` (B, L, M, 2) in units, drawn from u_t and its
    uniform / distractor shares; `pred` (B, L, M, 2)): the mean over the positions of the error
    against the target read there. Dense (`pos` None; `pred` (B, L, H, W, 2)): the sum over cells
    weighted by (1 - rho - delta) u_t + rho / HW + delta u'_t, with `weights` u_t and `distractor`
    u'_t (B, L, H, W), rho = `uniform_share`, delta = `distractor_share`."""
    if pos is not None:
        return (pred - field_at_grid_positions(target, pos)).pow(2).sum(-1).mean()
    hw = pred.shape[2] * pred.shape[3]
    w = (1 - uniform_share - distractor_share) * weights + uniform_share / hw
    if distractor_share > 0:
        w = w + distractor_share * distractor
    return (w * (pred - target).pow(2).sum(-1)).sum((2, 3)).mean()


def losses(net, batch: dict[str, torch.Tensor], sigma: torch.Tensor, cfg: TrainConfig) -> dict[str, torch.Tensor]:
    """Field (DSM) loss, obstacle BCE, grounding BCE (and the object head's, with one) and their weighted
    total for one batch; `net` is the ScoreNet or its DistributedDataParallel wrapper (the forward must
    go through it)."""
    pos = batch.get("pos")
    pred, logits, goal, objects = net(batch["image"], batch["tokens"], batch["mask"], batch["pooled"], sigma, pos)
    field_loss = dsm_loss(pred, batch["field"], pos, batch["weights"], cfg.uniform_share, batch.get("distractor"),
                          cfg.distractor_share)
    obstacle_loss = F_.binary_cross_entropy_with_logits(logits, batch["obstacles"])
    target = goal_mask(batch["weights"])
    goal_loss = grounding_loss(gate_by_objects(goal, objects, fallback=False), target, batch.get("lookalikes"),
                               cfg.lookalike_weight)
    out = {"loss": field_loss + cfg.obstacle_weight * obstacle_loss + cfg.goal_weight * goal_loss,
           "field": field_loss, "obstacle": obstacle_loss, "goal": goal_loss}
    if objects is not None:
        out["object"] = object_loss(objects, object_mask(batch["icons"], target), batch.get("lookalikes"),
                                    cfg.lookalike_weight)
        out["loss"] = out["loss"] + cfg.object_weight * out["object"]
        if cfg.grounding_alone_weight > 0:          # the grounding before the gate, held to the same target
            out["grounding"] = grounding_loss(goal, target, batch.get("lookalikes"), cfg.lookalike_weight)
            out["loss"] = out["loss"] + cfg.goal_weight * cfg.grounding_alone_weight * out["grounding"]
    return out


GOAL_POS_WEIGHT = 20.0          # goal cells are ~0.5% of the map


def grounding_loss(goal_logits: torch.Tensor, target: torch.Tensor, lookalikes: torch.Tensor | None = None,
                   lookalike_weight: float = 0.0) -> torch.Tensor:
    """BCE of the goal logits (B, 1, H, W) against the goal mask, its positives GOAL_POS_WEIGHT times as
    heavy; with `lookalikes` (B, 1, H, W) 0/1, each look-alike pixel 1 + lookalike_weight times as heavy
    (hard negatives: what shares an object's colour but is not one)."""
    return hard_negative_bce(goal_logits, target, GOAL_POS_WEIGHT, lookalikes, lookalike_weight)


def hard_negative_bce(logits: torch.Tensor, target: torch.Tensor, pos_weight: float,
                      lookalikes: torch.Tensor | None, lookalike_weight: float) -> torch.Tensor:
    """BCE of logits (B, 1, H, W) against a 0/1 target, positives pos_weight times as heavy and each
    look-alike pixel off the target 1 + lookalike_weight times as heavy."""
    weight = None if lookalikes is None else 1.0 + lookalike_weight * lookalikes * (1.0 - target)
    return F_.binary_cross_entropy_with_logits(logits, target, weight=weight, pos_weight=torch.tensor(pos_weight))


OBJECT_POS_WEIGHT = 4.0         # icon cells are ~5% of the map


def object_loss(object_logits: torch.Tensor, target: torch.Tensor, lookalikes: torch.Tensor | None = None,
                lookalike_weight: float = 0.0) -> torch.Tensor:
    """BCE of the object head's logits (B, 1, H, W) against object_mask, positives OBJECT_POS_WEIGHT times
    as heavy, each look-alike pixel 1 + lookalike_weight times as heavy (a blob of an icon's colour is not
    an object)."""
    return hard_negative_bce(object_logits, target, OBJECT_POS_WEIGHT, lookalikes, lookalike_weight)


def object_mask(icons: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
    """(B, 1, H, W) the object head's target: every icon with its halo (`icons` 0/1), grown by one cell,
    and the instruction's goal mask (goal_mask): the grounding AND the object hold on every goal cell."""
    return torch.maximum(F_.max_pool2d(icons, 3, stride=1, padding=1), goal)


def goal_mask(weights: torch.Tensor) -> torch.Tensor:
    """(B, 1, H, W) cells near an instance of the instructed object: where the heat of the smallest
    level (sigma_min, under a cell) is above 1% of its peak, grown by one cell."""
    w0 = weights[:, :1]
    hot = (w0 > 0.01 * w0.amax(dim=(2, 3), keepdim=True)).float()
    return F_.max_pool2d(hot, 3, stride=1, padding=1)


@torch.no_grad()
def field_metrics(model: ScoreNet, batcher: Batcher, sigma: torch.Tensor, device, limit: int = 64) -> dict[str, float]:
    """On held-out layouts: the dense DSM error E_{u_t} |F - F*|^2 (the 'points' objective's
    expectation without the uniform share), and the u_t-weighted cosine between predicted and
    exact score directions, overall and on the lower half of the levels."""
    n = min(limit, len(batcher.data["kind"]))
    rng = np.random.default_rng(0)
    errs, coss, low, hits = [], [], [], []
    for s in range(0, n, 16):
        b = batcher(rng, np.arange(s, min(n, s + 16)), augment=False)
        b = {k: v.to(device) for k, v in b.items()}
        feats = model.encode(b["image"])
        pred = model.field(model.decode(feats, b["tokens"], b["mask"], b["pooled"]), sigma)
        goal = model.ground(feats, b["pooled"]) > 0
        target = goal_mask(b["weights"]) > 0
        hits.append(((goal & target).sum((1, 2, 3)).float() / (goal | target).sum((1, 2, 3)).clamp(min=1)).mean().item())
        w = b["weights"]
        errs.append((w * (pred - b["field"]).pow(2).sum(-1)).sum((2, 3)).mean().item())
        cos = F_.cosine_similarity(pred, b["field"], dim=-1, eps=1e-6)
        c = (w * cos).sum((2, 3))                                 # (B, L)
        coss.append(c.mean().item())
        low.append(c[:, : c.shape[1] // 2].mean().item())
    return {"val_field_error": float(np.mean(errs)), "val_cosine": float(np.mean(coss)),
            "val_cosine_low_levels": float(np.mean(low)), "val_goal_iou": float(np.mean(hits))}


def planning_check(model: ScoreNet, cfg: TrainConfig, cases: int, device) -> dict[str, float]:
    """Team success of the learned planner on `cases` 3-robot problems on unseen random layouts
    (layouts 10000.. of the unseen stream; the benchmark uses 0..)."""
    if cases < 1:
        return {}
    from lhd.planning.learned import LearnedFieldProvider
    from lhd.planning.heat_planner import HeatDiffusionPlanner
    from lhd.planning.problems import unseen_case
    provider = LearnedFieldProvider.from_model(model, cfg, device=device)
    planner = HeatDiffusionPlanner(provider)
    fams = [f for f in cfg.data.families if f != "empty"] or list(cfg.data.families)
    ok = [planner.plan(unseen_case(fams[i % len(fams)], 10_000 + i, 3, cfg.data.resolution, cfg.seed), seed=i).success
          for i in range(cases)]                       # (the scenes have geometry: starts are checked on it)
    model.train()
    return {"val_team_success": float(np.mean(ok))}


def checksum(model: torch.nn.Module) -> str:
    h = hashlib.sha256()
    for k, v in sorted(model.state_dict().items()):
        h.update(k.encode())
        h.update(v.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


@dataclass
class Run:
    """What the training loop holds between steps (rank 0 writes to `out`)."""
    cfg: TrainConfig
    out: Path
    dev: torch.device
    rank: int
    world: int
    say: Callable[[str], None]
    model: ScoreNet
    net: torch.nn.Module                  # the model, or its DistributedDataParallel wrapper
    opt: torch.optim.Optimizer
    batcher: Batcher
    val_batcher: Batcher
    sigma: torch.Tensor                   # (L,) noise levels on dev
    step: int
    metrics: dict = field(default_factory=dict)
    started: float = field(default_factory=time.time)
    last: tuple[float, int] = (0.0, 0)    # (time, step) of the last log line

    @property
    def distributed(self) -> bool:
        return self.world > 1


def init_distributed(device: str) -> tuple[torch.device, int, int]:
    """(device, rank, world size); under torchrun (WORLD_SIZE > 1) joins the process group
    (NCCL on CUDA, one GPU per LOCAL_RANK; gloo on CPU)."""
    world, rank = int(os.environ.get("WORLD_SIZE", "1")), int(os.environ.get("RANK", "0"))
    dev = resolve_device(device)
    if world > 1:
        import torch.distributed as dist
        if dev.type == "cuda":
            dev = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
            torch.cuda.set_device(dev)
        dist.init_process_group("nccl" if dev.type == "cuda" else "gloo")
    return dev, rank, world


def make_batchers(cfg: TrainConfig, data_dir, rank: int, distributed: bool, say) -> tuple[Batcher, Batcher]:
    """Train and validation batchers: the data set (generated by rank 0 if missing) and the encoded
    training instructions."""
    if rank == 0:
        generate(cfg, data_dir, log=say)
    if distributed:
        torch.distributed.barrier()
    train_data, val_data = load_split(cfg, "train", data_dir), load_split(cfg, "val", data_dir)
    encoder = load_encoder(cfg.model.text_encoder, cfg.model.max_tokens)
    if encoder.dim != cfg.model.text_dim:
        raise ValueError(f"text encoder {cfg.model.text_encoder!r} gives {encoder.dim}-d tokens, "
                         f"model.text_dim is {cfg.model.text_dim}")
    texts, kinds = training_instructions(wide=cfg.instructions == "wide")
    text = encoder.encode(texts)
    texts_of_kind = [np.nonzero(kinds == k)[0] for k in range(kinds.max() + 1)]
    return Batcher(cfg, train_data, text, texts_of_kind), Batcher(cfg, val_data, text, texts_of_kind)


def load_weights(model: ScoreNet, cfg: TrainConfig, path, what: str):
    """Load a checkpoint's weights into `model` (its model settings must be the config's). Fine-tuning
    ("start from") may change how the input is normalised and add the grounding keys' context branch or
    the object head to a checkpoint without them (both start as (nearly) the same function), nothing else."""
    ck = load_checkpoint(path)
    settings = ck.config.model
    grown = tuple(name for name in ("goal_context", "object_head")
                  if what == "start from" and getattr(settings, name) == 0 < getattr(cfg.model, name))
    if what == "start from":
        settings = replace(settings, input_norm=cfg.model.input_norm,
                           **{name: getattr(cfg.model, name) for name in grown})
    if settings != cfg.model:
        raise CheckpointError(f"cannot {what} {path}: its model settings differ from the config")
    missing, unexpected = model.load_state_dict(ck.model.state_dict(), strict=not grown)
    if unexpected or any(not k.startswith(tuple(f"{name}." for name in grown)) for k in missing):
        raise CheckpointError(f"cannot {what} {path}: its weights do not fit the config's model")
    return ck


def noise_levels(cfg: TrainConfig, dev: torch.device) -> torch.Tensor:
    """(L,) the HeatSchedule's sigmas, as the oracle and the learned provider use them (float32 on dev)."""
    return torch.tensor(HeatSchedule.from_config(cfg.heat).sigma, dtype=torch.float32, device=dev)


def setup(cfg: TrainConfig, out: Path, resume: bool, device: str, log, data_dir) -> Run:
    """Process group, data, model (fresh, fine-tuned from init_from, or resumed from out) and optimizer."""
    dev, rank, world = init_distributed(device)
    say = log if rank == 0 else (lambda *_: None)
    torch.manual_seed(cfg.seed)
    batcher, val_batcher = make_batchers(cfg, data_dir, rank, world > 1, say)
    model, start = ScoreNet(cfg.model), 0
    if cfg.init_from and not resume:
        init = load_weights(model, cfg, cfg.init_from, "start from")
        say(f"train: weights from {init.path} (step {init.step}); fresh optimizer from step 0")
    if resume:
        start = load_weights(model, cfg, out, "resume").step
    model.to(dev)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    if resume:
        load_optimizer_state(out, opt)
    net = torch.nn.parallel.DistributedDataParallel(model) if world > 1 else model
    run = Run(cfg, out, dev, rank, world, say, model, net, opt, batcher, val_batcher, noise_levels(cfg, dev), start)
    run.last = (run.started, start)
    say(f"train: {len(batcher.data['kind'])} examples, {count_parameters(model):,} parameters, objective "
        f"{cfg.objective}, device {dev}, world size {world}, steps {start} -> {cfg.steps}")
    if rank == 0:
        out.mkdir(parents=True, exist_ok=True)
    return run


def train_step(run: Run, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """One optimizer step on `batch` (the batch of (seed, rank, step), lhd.training.stream) at the
    scheduled learning rate; the losses."""
    cfg = run.cfg
    batch = {k: v.to(run.dev) for k, v in batch.items()}
    for g in run.opt.param_groups:
        g["lr"] = learning_rate(cfg, run.step)
    parts = losses(run.net, batch, run.sigma, cfg)          # through DDP's forward when distributed
    run.opt.zero_grad(set_to_none=True)
    parts["loss"].backward()
    torch.nn.utils.clip_grad_norm_(run.model.parameters(), cfg.grad_clip)
    run.opt.step()
    run.step += 1
    return parts


def append_history(run: Run, record: dict) -> None:
    with open(run.out / "history.jsonl", "a") as fh:
        fh.write(json.dumps(record) + "\n")


def log_step(run: Run, parts: dict[str, torch.Tensor]) -> None:
    """A progress line and a history record of the step just taken."""
    cfg, step, now = run.cfg, run.step, time.time()
    rate = (step - run.last[1]) / max(now - run.last[0], 1e-9)
    run.last = (now, step)
    eta = (cfg.steps - step) / max(rate, 1e-9)
    rec = {"step": step, **{k: v.item() for k, v in parts.items()}, "lr": learning_rate(cfg, step - 1),
           "elapsed_s": now - run.started}
    run.say(f"train: step {step}/{cfg.steps} loss {rec['loss']:.4f} (field {rec['field']:.4f}, obstacle "
            f"{rec['obstacle']:.4f}, goal {rec['goal']:.4f}" + (f", object {rec['object']:.4f}" if "object" in rec else "")
            + (f", grounding {rec['grounding']:.4f}" if "grounding" in rec else "") + f") {rate:.2f} it/s ETA {eta / 60:.1f} min")
    append_history(run, rec)


def validate(run: Run) -> None:
    """Held-out field metrics and a small planning check; kept in run.metrics (saved with checkpoints)."""
    run.model.eval()
    run.metrics = {"step": run.step, **field_metrics(run.model, run.val_batcher, run.sigma, run.dev),
                   **planning_check(run.model, run.cfg, run.cfg.validation_cases, run.dev)}
    run.model.train()
    run.say("train: validation " + ", ".join(f"{k} {v:.4f}" for k, v in run.metrics.items() if k != "step"))
    append_history(run, {"validation": run.metrics})


def checkpoint(run: Run, reason: str) -> None:
    """Rank 0 writes weights, config, optimizer and the last validation metrics to run.out."""
    if run.rank == 0:
        save_checkpoint(run.out, run.model, run.cfg, run.step, run.opt, run.metrics)
        run.say(f"train: checkpoint at step {run.step} ({reason}) -> {run.out}")


def finish(run: Run) -> None:
    """Every rank records a checksum of its final weights in out/ranks/rank<r>.json; leaves the group."""
    run.out.mkdir(parents=True, exist_ok=True)
    (run.out / "ranks").mkdir(exist_ok=True)
    atomic_write_text(run.out / "ranks" / f"rank{run.rank}.json",
                      json.dumps({"rank": run.rank, "world_size": run.world, "step": run.step,
                                  "checksum": checksum(run.model)}))
    if run.distributed:
        torch.distributed.barrier()
        torch.distributed.destroy_process_group()


def train(cfg: TrainConfig, out_dir: str | Path, resume: bool = False, device: str = "auto",
          log: Callable[[str], None] = print, data_dir: str | Path | None = None) -> Path:
    """Train (or resume) into out_dir; returns the checkpoint directory."""
    cfg = cfg.validate()
    run = setup(cfg, Path(out_dir), resume, device, log, data_dir)
    stream = BatchStream(cfg, run.batcher, run.rank, run.step, cfg.prefetch)
    try:
        while run.step < cfg.steps:
            if cfg.max_minutes is not None and time.time() - run.started > 60 * cfg.max_minutes:
                run.say(f"train: max_minutes={cfg.max_minutes} reached")
                break
            parts = train_step(run, stream.batch(run.step))
            if run.rank == 0 and (run.step % cfg.log_every == 0 or run.step == cfg.steps):
                log_step(run, parts)
            if run.rank == 0 and run.step % cfg.validate_every == 0:
                validate(run)
            if run.step % cfg.checkpoint_every == 0:
                checkpoint(run, "periodic")
    except KeyboardInterrupt:
        checkpoint(run, "interrupted")
        raise
    finally:
        stream.close()
    checkpoint(run, "end")
    finish(run)
    return run.out
