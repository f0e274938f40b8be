"""Training of a trajectory model (`lhd baselines train`): DDPM epsilon prediction on expert data.

Each step draws batch_size trajectories and a step k uniformly, noises them (schedule.add_noise)
and regresses epsilon (MSE). Augmentation: one of the 8 symmetries of the square per example
(applied to the map image and the waypoints alike) and, for a joint model, a random robot order.
The layouts of the last val_fraction of the shards are held out for a validation loss. Progress
lines with an ETA; checkpoints (safetensors + JSON, lhd.model.checkpoint) every checkpoint_every
steps, at the end and on Ctrl-C / SIGTERM; `resume=True` continues from the checkpoint in out_dir.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from lhd.baselines.diffusion.data import load
from lhd.baselines.diffusion.model import TrajectoryUNet
from lhd.baselines.diffusion.schedule import DDPMSchedule
from lhd.config import TrajectoryTrainConfig
from lhd.model.checkpoint import (CheckpointError, load_model, load_optimizer_state, load_weights_into,
                                  read_config, save_checkpoint)
from lhd.training.loop import learning_rate

CHECKPOINT_FORMAT = "lhd-trajectory-checkpoint/1"


def symmetry(image: np.ndarray, traj: np.ndarray, s: int) -> tuple[np.ndarray, np.ndarray]:
    """Symmetry s in 0..7 of the square applied to an image (H, W, 3) (row 0 at y = +1) and to
    waypoints (..., 2): bit 0 mirrors x, bit 1 mirrors y, bit 2 transposes ((x, y) -> (-y, -x))."""
    traj = traj.copy()
    if s & 1:
        image, traj[..., 0] = image[:, ::-1], -traj[..., 0]
    if s & 2:
        image, traj[..., 1] = image[::-1], -traj[..., 1]
    if s & 4:
        image, traj = image.transpose(1, 0, 2), np.stack([-traj[..., 1], -traj[..., 0]], -1)
    return np.ascontiguousarray(image), traj


def ends_of(traj: torch.Tensor) -> torch.Tensor:
    """(B, N, 4) start and goal of trajectories (B, K, N, 2)."""
    return torch.cat([traj[:, 0], traj[:, -1]], dim=-1)


def batch(data: dict, index: np.ndarray, rng: np.random.Generator, augment: bool) -> dict[str, torch.Tensor]:
    images, trajs = [], []
    for i in index:
        im, tr = data["images"][i], data["trajectories"][i]
        if augment:
            im, tr = symmetry(im, tr, int(rng.integers(8)))
            tr = tr[:, rng.permutation(tr.shape[1])]
        images.append(im)
        trajs.append(tr)
    return {"image": torch.from_numpy(np.stack(images)), "traj": torch.from_numpy(np.stack(trajs)).float()}


def loss(model: TrajectoryUNet, schedule: DDPMSchedule, b: dict, gen: torch.Generator) -> torch.Tensor:
    """Epsilon-prediction MSE at steps drawn uniformly."""
    x0 = b["traj"]
    k = torch.randint(0, schedule.steps, (len(x0),), generator=gen)
    eps = torch.randn(x0.shape, generator=gen)
    pred = model(schedule.add_noise(x0, eps, k), k, b["image"], ends_of(x0))
    return torch.mean((pred - eps) ** 2)


def load_trajectory_model(directory: str | Path, device: str = "cpu") -> tuple[TrajectoryUNet, TrajectoryTrainConfig, dict]:
    """(model in eval mode, its config, its config.json) of a trajectory checkpoint."""
    return load_model(directory, CHECKPOINT_FORMAT, TrajectoryTrainConfig, TrajectoryUNet, device)


def _split(data: dict, cfg: TrajectoryTrainConfig) -> tuple[np.ndarray, np.ndarray]:
    shards = data["shard"]
    n_val = int(round(cfg.val_fraction * (shards.max() + 1)))
    val = shards > shards.max() - n_val if n_val else np.zeros(len(shards), bool)
    return np.flatnonzero(~val), np.flatnonzero(val)


def validation_loss(model, schedule, data, index) -> float:
    if not len(index):
        return float("nan")
    gen, rng = torch.Generator().manual_seed(1234), np.random.default_rng(1234)
    model.eval()
    with torch.no_grad():
        parts = [loss(model, schedule, batch(data, index[i:i + 256], rng, False), gen).item()
                 for i in range(0, min(len(index), 1024), 256)]
    model.train()
    return float(np.mean(parts))


def train(cfg: TrajectoryTrainConfig, data_dir: str | Path, out_dir: str | Path, resume: bool = False,
          log=print) -> Path:
    """Train (or resume) a trajectory model into out_dir; returns out_dir."""
    cfg = cfg.validate()
    out = Path(out_dir)
    data = load(data_dir, cfg.data, cfg.model.horizon, cfg.model.robots)
    train_idx, val_idx = _split(data, cfg)
    torch.manual_seed(cfg.seed)
    model, schedule = TrajectoryUNet(cfg.model), DDPMSchedule(cfg.model)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    step, metrics = 0, {}
    if resume:
        meta = read_config(out, CHECKPOINT_FORMAT)
        if TrajectoryTrainConfig.from_dict(meta["train"]) != cfg:
            raise CheckpointError(f"{out} was trained with another config; resume it with its own")
        load_weights_into(model, out)
        load_optimizer_state(out, opt)
        step, metrics = int(meta["step"]), dict(meta.get("metrics", {}))
    log(f"baselines train: {cfg.model.robots}-robot model, {sum(p.numel() for p in model.parameters())} "
        f"parameters, {len(train_idx)} training / {len(val_idx)} validation trajectories, step {step}/{cfg.steps}",
        file=sys.stderr)
    rng = np.random.default_rng([cfg.seed, step])
    gen = torch.Generator().manual_seed(cfg.seed * 1_000_003 + step)
    last, started = (time.time(), step), time.time()

    def save(reason: str) -> None:
        save_checkpoint(out, model, cfg, step, opt, metrics, fmt=CHECKPOINT_FORMAT)
        log(f"baselines train: checkpoint at step {step} ({reason}) -> {out}", file=sys.stderr)

    model.train()
    try:
        while step < cfg.steps:
            for g in opt.param_groups:
                g["lr"] = learning_rate(cfg, step)
            value = loss(model, schedule, batch(data, rng.choice(train_idx, cfg.batch_size), rng, True), gen)
            opt.zero_grad(set_to_none=True)
            value.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            step += 1
            if step % cfg.log_every == 0 or step == cfg.steps:
                now = time.time()
                rate = (step - last[1]) / max(now - last[0], 1e-9)
                last = (now, step)
                metrics = {"step": step, "loss": value.item(),
                           "val_loss": validation_loss(model, schedule, data, val_idx)}
                log(f"baselines train: step {step}/{cfg.steps} loss {metrics['loss']:.4f} val {metrics['val_loss']:.4f} "
                    f"{rate:.1f} it/s ETA {(cfg.steps - step) / max(rate, 1e-9) / 60:.1f} min", file=sys.stderr)
                out.mkdir(parents=True, exist_ok=True)
                with open(out / "history.jsonl", "a") as fh:
                    fh.write(json.dumps({**metrics, "elapsed_s": now - started}) + "\n")
            if step % cfg.checkpoint_every == 0:
                save("periodic")
    except KeyboardInterrupt:
        save("interrupted")
        raise
    if step % cfg.checkpoint_every:
        save("end")
    return out
