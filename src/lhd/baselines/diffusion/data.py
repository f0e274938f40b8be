"""Expert trajectories for the trajectory-diffusion baselines, cached in shards.

Layout i comes from default_rng([seed, 3, i]) (seed stream 3: apart from the score network's
training and validation streams 0 and 1 and the unseen test layouts' stream 2); a layout equal to
a benchmark variant is rejected. On each layout, one team per size in `teams` is drawn with the
benchmark's own case protocol (lhd.planning.problems.case_on_boxes) and planned by lhd's oracle
planner; a team is kept only when validate_plan passes every robot. Per team size N a shard holds

    images_N  (M, H, W, 3) uint8   the rendered map with the team's objects
    joint_N   (M, K, N, 2) float32 the team's trajectory at K times evenly spaced on its clock
    single_N  (M, K, N, 2) float32 each robot's own path at K points evenly spaced in arc length
    family_N  (M,) int16           index into cfg.families

(K = horizon). The joint model (DM, SMD) learns joint_N; the single-robot model (MPD, MMD)
learns every robot of single_N. Shards (`expert-00003.npz`) are written atomically, generation
skips shards already on disk (resume) and prints progress.
"""
from __future__ import annotations

import io
import json
import sys
import time
from pathlib import Path

import numpy as np

from lhd.config import ExpertDataConfig
from lhd.io import atomic_write_bytes, atomic_write_text

STREAM = 3                      # the seed stream of the baselines' expert layouts
DATA_FORMAT = "lhd-expert/1"


class ExpertDataError(ValueError):
    """Expert data that is missing or was made with other settings."""


def resample_by_time(times: np.ndarray, states: np.ndarray, k: int) -> np.ndarray:
    """States (T, N, 2) on times (T,) -> (k, N, 2) at k times evenly spaced from 0 to the end."""
    t = np.linspace(times[0], times[-1], k)
    n = states.shape[1]
    return np.stack([np.stack([np.interp(t, times, states[:, i, a]) for a in range(2)], -1) for i in range(n)], 1)


def resample_by_length(path: np.ndarray, k: int) -> np.ndarray:
    """A polyline (T, 2) -> (k, 2) points evenly spaced in arc length, start and end kept."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] < 1e-9:
        return np.repeat(path[:1], k, axis=0)
    u = np.linspace(0.0, s[-1], k)
    return np.stack([np.interp(u, s, path[:, a]) for a in range(2)], -1)


def layout_boxes(cfg: ExpertDataConfig, index: int) -> tuple[str, list, np.random.Generator]:
    """(family, boxes, rng) of expert layout `index`; the rng goes on to draw the teams."""
    from lhd.scenes.families import random_boxes
    from lhd.training.data import is_benchmark_layout
    rng = np.random.default_rng([cfg.seed, STREAM, index])
    w = np.asarray(cfg.family_weights, float)
    while True:
        family = cfg.families[int(rng.choice(len(w), p=w / w.sum()))]
        boxes = random_boxes(family, rng)
        if family == "empty" or not is_benchmark_layout(boxes):
            return family, boxes, rng


def expert_teams(cfg: ExpertDataConfig, index: int, planner, horizon: int) -> dict[int, dict]:
    """The kept teams of layout `index`: {N: {"image", "joint", "single"}} (see the module doc)."""
    from lhd.planning.problems import case_on_boxes
    from lhd.scenes.scene import SceneError
    family, boxes, rng = layout_boxes(cfg, index)
    out = {}
    for n in cfg.teams:
        try:
            problem = case_on_boxes(boxes, n, rng, cfg.resolution, f"expert-{index}", image_seed=index)
        except SceneError:                          # a layout too tight for n robots
            continue
        plan = planner.plan(problem, seed=index)
        if not plan.success:
            continue
        times, states = plan.times(), plan.positions()
        out[n] = {"image": problem.scene.image, "family": cfg.families.index(family),
                  "joint": resample_by_time(times, states, horizon),
                  "single": np.stack([resample_by_length(states[:, i], horizon) for i in range(n)], 1)}
    return out


def shard_path(data_dir: Path, shard: int) -> Path:
    return Path(data_dir) / f"expert-{shard:05d}.npz"


def build_shard(cfg: ExpertDataConfig, shard: int, horizon: int, planner) -> dict[str, np.ndarray]:
    """The arrays of one shard (layouts shard * shard_size ...)."""
    lo, hi = shard * cfg.shard_size, min((shard + 1) * cfg.shard_size, cfg.layouts)
    rows: dict[int, list] = {n: [] for n in cfg.teams}
    for index in range(lo, hi):
        for n, team in expert_teams(cfg, index, planner, horizon).items():
            rows[n].append(team)
    arrays = {}
    for n, teams in rows.items():
        arrays[f"images_{n}"] = np.array([t["image"] for t in teams], np.uint8).reshape(
            -1, cfg.resolution, cfg.resolution, 3)
        for key in ("joint", "single"):
            arrays[f"{key}_{n}"] = np.array([t[key] for t in teams], np.float32).reshape(-1, horizon, n, 2)
        arrays[f"family_{n}"] = np.array([t["family"] for t in teams], np.int16)
    return arrays


def _signature(cfg: ExpertDataConfig, horizon: int) -> dict:
    from lhd.config import _as_dict
    return {"format": DATA_FORMAT, "data": _as_dict(cfg), "horizon": horizon}


def generate(cfg: ExpertDataConfig, data_dir: str | Path, horizon: int = 64, log=print) -> Path:
    """Write (or complete) the expert data set in data_dir; returns data_dir."""
    from lhd.planning.heat_planner import HeatDiffusionPlanner
    cfg = cfg.validate()
    d = Path(data_dir)
    d.mkdir(parents=True, exist_ok=True)
    sig_file, sig = d / "expert.json", _signature(cfg, horizon)
    if sig_file.exists() and json.loads(sig_file.read_text()) != sig:
        raise ExpertDataError(f"{d} holds expert data made with other settings; use another directory")
    atomic_write_text(sig_file, json.dumps(sig, indent=1))
    planner = HeatDiffusionPlanner()               # lhd's oracle planner: the expert
    shards = -(-cfg.layouts // cfg.shard_size)
    t0, done = time.perf_counter(), 0
    for shard in range(shards):
        path = shard_path(d, shard)
        if path.exists():
            continue
        arrays = build_shard(cfg, shard, horizon, planner)
        buf = io.BytesIO()
        np.savez_compressed(buf, **arrays)
        atomic_write_bytes(path, buf.getvalue())
        done += 1
        rate = (time.perf_counter() - t0) / done
        kept = ", ".join(f"N={n}: {len(arrays[f'family_{n}'])}" for n in cfg.teams)
        log(f"expert data: shard {shard + 1}/{shards} ({kept} teams kept), "
            f"ETA {rate * sum(not shard_path(d, s).exists() for s in range(shards)):.0f} s", file=sys.stderr)
    return d


def load(data_dir: str | Path, cfg: ExpertDataConfig, horizon: int, robots: int) -> dict[str, np.ndarray]:
    """Images (M, H, W, 3), trajectories (M, K, n, 2) and layout index (M,) for a model of `robots`
    robots: the joint teams of that size, or for robots == 1 every robot of every team on its own."""
    d = Path(data_dir)
    sig_file = d / "expert.json"
    if not sig_file.exists():
        raise ExpertDataError(f"no expert data in {d}: make it with `lhd baselines data --out {d}`")
    if json.loads(sig_file.read_text()) != _signature(cfg, horizon):
        raise ExpertDataError(f"the expert data in {d} was made with other settings than this config")
    shards = -(-cfg.layouts // cfg.shard_size)
    missing = [s for s in range(shards) if not shard_path(d, s).exists()]
    if missing:
        raise ExpertDataError(f"{len(missing)} of {shards} expert shards missing in {d}: "
                              f"complete them with `lhd baselines data --out {d}`")
    images, trajs, group = [], [], []
    for s in range(shards):
        with np.load(shard_path(d, s)) as z:
            for n in cfg.teams if robots == 1 else (robots,):
                im, tr = z[f"images_{n}"], z[f"{'single' if robots == 1 else 'joint'}_{n}"]
                if robots == 1:                      # each robot on its own, with its team's image
                    im = np.repeat(im, n, axis=0)
                    tr = tr.transpose(0, 2, 1, 3).reshape(-1, horizon, 1, 2)
                images.append(im)
                trajs.append(tr)
                group.append(np.full(len(tr), s))
    return {"images": np.concatenate(images), "trajectories": np.concatenate(trajs),
            "shard": np.concatenate(group)}
