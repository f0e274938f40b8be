"""Checkpoints: safetensors weights + a JSON config (never pickles), written atomically.

A checkpoint directory holds
    model.safetensors      the ScoreNet weights (float32)
    config.json            {"format", "train": TrainConfig dict, "step", "metrics", "parameters"}
    optimizer.safetensors  optimizer tensors (exp_avg, exp_avg_sq per parameter), for --resume
    optimizer.json         optimizer scalars (step counts, param groups)
"""
from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import torch

from lhd.config import ConfigError, TrainConfig
from lhd.io import atomic_write_bytes, atomic_write_text
from lhd.model.unet import ScoreNet

CHECKPOINT_FORMAT = "lhd-checkpoint/1"
WEIGHTS, CONFIG, OPT_TENSORS, OPT_STATE = "model.safetensors", "config.json", "optimizer.safetensors", "optimizer.json"


class CheckpointError(ValueError):
    """A checkpoint that is missing, truncated, corrupt or does not fit the model."""


def weights_fingerprint(directory: str | Path) -> str:
    """16 hex digits of a SHA-256 over every model.safetensors and config.json under `directory`
    (their relative paths and bytes, sorted): the same for a copy of the same weights anywhere, another
    for a retrained checkpoint under the same name. "missing" where there are none."""
    d = Path(directory)
    files = sorted(f for name in (WEIGHTS, CONFIG) for f in d.rglob(name)) if d.is_dir() else []
    if not files:
        return "missing"
    h = hashlib.sha256()
    for f in files:
        h.update(f.relative_to(d).as_posix().encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:16]


@dataclass
class Checkpoint:
    model: ScoreNet
    config: TrainConfig
    step: int
    metrics: dict = field(default_factory=dict)
    path: Path | None = None


def _save_tensors(path: Path, tensors: dict[str, torch.Tensor]) -> None:
    from safetensors.torch import save
    atomic_write_bytes(path, save({k: v.detach().contiguous().cpu() for k, v in tensors.items()}))


def _load_tensors(path: Path) -> dict[str, torch.Tensor]:
    from safetensors.torch import load
    if not path.is_file():
        raise CheckpointError(f"checkpoint file {path} is missing")
    try:
        return load(path.read_bytes())
    except Exception as e:                                    # safetensors raises its own error types
        raise CheckpointError(f"checkpoint file {path} is truncated or corrupt ({e})") from None


def save_checkpoint(directory: str | Path, model: torch.nn.Module, config, step: int,
                    optimizer: torch.optim.Optimizer | None = None, metrics: dict | None = None,
                    fmt: str = CHECKPOINT_FORMAT) -> Path:
    """Write (or overwrite) a checkpoint; each file is replaced atomically, the config last.
    config: any config with to_dict() (TrainConfig here; the baselines' TrajectoryTrainConfig),
    recorded with the format name `fmt` that its loader checks."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    _save_tensors(d / WEIGHTS, dict(model.state_dict()))
    if optimizer is not None:
        state = optimizer.state_dict()
        tensors, scalars = {}, {"param_groups": state["param_groups"], "state": {}}
        for pid, st in state["state"].items():
            scalars["state"][str(pid)] = {}
            for k, v in st.items():
                if torch.is_tensor(v) and v.ndim > 0:
                    tensors[f"{pid}.{k}"] = v
                else:
                    scalars["state"][str(pid)][k] = float(v)
        _save_tensors(d / OPT_TENSORS, tensors)
        atomic_write_text(d / OPT_STATE, json.dumps(scalars))
    n = sum(p.numel() for p in model.parameters())
    atomic_write_text(d / CONFIG, json.dumps({"format": fmt, "train": config.to_dict(), "step": step,
                                              "metrics": metrics or {}, "parameters": n}, indent=1))
    return d


def read_config(directory: str | Path, fmt: str = CHECKPOINT_FORMAT) -> dict:
    """The parsed config.json of a checkpoint directory of format `fmt`; CheckpointError otherwise."""
    d = Path(directory)
    if not d.is_dir():
        raise CheckpointError(f"no checkpoint directory at {d}")
    cfg_file = d / CONFIG
    if not cfg_file.is_file():
        raise CheckpointError(f"{d} is not an lhd checkpoint ({CONFIG} missing)")
    try:
        meta = json.loads(cfg_file.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CheckpointError(f"checkpoint config {cfg_file} is unreadable ({e})") from None
    if not isinstance(meta, dict) or meta.get("format") != fmt:
        raise CheckpointError(f"{cfg_file} is not an lhd checkpoint config (format "
                              f"{meta.get('format') if isinstance(meta, dict) else None!r}, expected {fmt!r})")
    return meta


def load_weights_into(model: torch.nn.Module, directory: str | Path) -> None:
    """Load model.safetensors of `directory` into `model`, naming any tensor that does not fit."""
    d = Path(directory)
    state = _load_tensors(d / WEIGHTS)
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    extra = sorted(set(state) - set(own))
    wrong = sorted(k for k in set(own) & set(state) if own[k].shape != state[k].shape)
    if missing or extra or wrong:
        parts = []
        if missing:
            parts.append(f"missing {len(missing)} tensors (e.g. {missing[0]})")
        if extra:
            parts.append(f"{len(extra)} unexpected tensors (e.g. {extra[0]})")
        if wrong:
            k = wrong[0]
            parts.append(f"{len(wrong)} with other shapes (e.g. {k}: {tuple(state[k].shape)} vs {tuple(own[k].shape)})")
        raise CheckpointError(f"weights in {d / WEIGHTS} do not match the model of its config: " + "; ".join(parts))
    model.load_state_dict(state)


def load_model(directory: str | Path, fmt: str, config_cls, build, device: str = "cpu"):
    """(model in eval mode, its validated config, config.json) of a checkpoint of format `fmt`
    whose config is a `config_cls` and whose model is build(config.model)."""
    d = Path(directory)
    meta = read_config(d, fmt)
    try:
        cfg = config_cls.from_dict(meta["train"]).validate()
    except (KeyError, ConfigError) as e:
        raise CheckpointError(f"checkpoint config {d / CONFIG} is invalid: {e}") from None
    model = build(cfg.model)
    load_weights_into(model, d)
    return model.to(device).eval(), cfg, meta


def load_checkpoint(directory: str | Path, device: str = "cpu") -> Checkpoint:
    """Model (eval mode), config and step of a checkpoint; CheckpointError names what is wrong."""
    model, cfg, meta = load_model(directory, CHECKPOINT_FORMAT, TrainConfig, ScoreNet, device)
    return Checkpoint(model, cfg, int(meta.get("step", 0)), dict(meta.get("metrics", {})), Path(directory))


def load_optimizer_state(directory: str | Path, optimizer: torch.optim.Optimizer) -> None:
    d = Path(directory)
    if not (d / OPT_STATE).is_file():
        raise CheckpointError(f"cannot resume: {d / OPT_STATE} is missing")
    tensors = _load_tensors(d / OPT_TENSORS)
    try:
        scalars = json.loads((d / OPT_STATE).read_text())
        state = {}
        for pid, st in scalars["state"].items():
            entry = {k: torch.tensor(v) for k, v in st.items()}
            for name, t in tensors.items():
                p, _, k = name.partition(".")
                if p == pid:
                    entry[k] = t
            state[int(pid)] = entry
        optimizer.load_state_dict({"state": state, "param_groups": scalars["param_groups"]})
    except (KeyError, ValueError, json.JSONDecodeError) as e:
        raise CheckpointError(f"optimizer state in {d} is corrupt or does not match the model ({e})") from None
