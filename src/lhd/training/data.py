"""Training examples: random layouts x object kinds with exact heat score targets.

One example = (image, object kind, field targets at every level, heat weights at
every level, obstacle mask, icon footprints: 1 icon, 2 its halo, and a second
picture of the same scene, `fine`: rendered at 160-320 pixels a side, another render
seed, area-averaged onto the same grid, so that wall edges and icons fall across cells
as in a camera picture read through the working grid). Targets are the oracle's exact fields, stored as
F = sigma * score (dimensionless, the network's output scale), capped at
|F| <= field_cap; weights are u_t normalised per level (where the heat is: the
paper draws training positions from u_t).

Held out, always: the benchmark variants (a generated layout equal to one is
rejected), the validation layouts (a separate seed stream, "val"), and the
paraphrases of lhd.scenes.instructions.HELD_OUT_PARAPHRASES (the trainer only
draws TEMPLATES).

Examples are written in shards (`train-00003.npz`, `val-00000.npz`) atomically;
generation skips shards already on disk (resume), runs shards in parallel
processes, prints progress, and is deterministic for a seed: layout i of a split
always comes from default_rng([seed, split, i]).
"""
from __future__ import annotations

import io
import json
import multiprocessing as mp
import time
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from lhd.config import DataConfig, TrainConfig
from lhd.io import atomic_write_bytes, atomic_write_text
from lhd.heat.oracle import OracleFieldProvider
from lhd.scenes.families import NUM_VARIANTS, random_boxes, variant_boxes
from lhd.scenes.geometry import boxes_array
from lhd.scenes.objects import CATALOGUE
from lhd.scenes.pockets import sealed_layout
from lhd.scenes.picture import resample_image
from lhd.scenes.render import icon_footprint, render
from lhd.scenes.scene import SceneError, make_scene, place_objects

SPLITS = {"train": 0, "val": 1}
KIND_INDEX = {k.name: i for i, k in enumerate(CATALOGUE)}
DATA_FORMAT = "lhd-data/3"      # 2: adds "icons" (the objects' icon footprints, for scene augmentation); 3: "fine"
FINE_SIDES = (160, 320)         # the fine picture's side in pixels (uniform, per layout)


class DataError(ValueError):
    """A data set that is missing, corrupt or made with other settings."""


@dataclass(frozen=True)
class Layout:
    """One generated layout: its scene and the object kinds that get targets."""
    scene: object
    kinds: tuple[str, ...]
    family: str
    sealed: bool


def _benchmark_bounds() -> list[np.ndarray]:
    from lhd.scenes.families import FAMILIES
    return [np.round(boxes_array(variant_boxes(f, v)), 6) for f in FAMILIES if f != "empty"
            for v in range(NUM_VARIANTS)]


_BENCH = None


def is_benchmark_layout(boxes) -> bool:
    global _BENCH
    if _BENCH is None:
        _BENCH = _benchmark_bounds()
    b = np.round(boxes_array(boxes), 6)
    return any(b.shape == x.shape and np.array_equal(b, x) for x in _BENCH)


def make_layout(cfg: DataConfig, seed: int, split: str, index: int) -> Layout:
    """Layout `index` of `split`: a random family layout, 1..max_objects objects (some kind
    twice with duplicate_prob, one copy sealed in a pocket with sealed_prob)."""
    rng = np.random.default_rng([seed, SPLITS[split], index])
    w = np.asarray(cfg.family_weights, dtype=float)
    for _ in range(50):
        family = str(rng.choice(cfg.families, p=w / w.sum()))
        boxes = random_boxes(family, rng)
        if is_benchmark_layout(boxes):
            continue
        n = int(rng.integers(1, cfg.max_objects + 1))
        order = rng.permutation(len(CATALOGUE))
        kinds = [CATALOGUE[i].name for i in order[:n]]
        try:
            if rng.random() < cfg.duplicate_prob:
                dup = kinds[0]
                if rng.random() < cfg.sealed_prob / max(cfg.duplicate_prob, 1e-9):
                    boxes, objects = sealed_layout(boxes, dup, kinds[1:], rng)
                    sealed = True
                else:
                    objects = place_objects(boxes, kinds + [dup], rng)
                    sealed = False
                first = [dup]
            else:
                objects = place_objects(boxes, kinds, rng)
                sealed, first = False, []
        except SceneError:
            continue                                   # too crowded: draw another layout
        rest = [k for k in rng.permutation(sorted({o.kind for o in objects})) if k not in first]
        targets = tuple((first + rest)[:cfg.kinds_per_layout])
        scene = make_scene(boxes, (cfg.resolution, cfg.resolution), objects, f"{family}-{split}-{index}",
                           seed=int(rng.integers(1 << 31)))
        return Layout(scene, targets, family, sealed)
    raise SceneError(f"could not generate layout {index} of {split}")


def fine_picture(scene, rng: np.random.Generator) -> np.ndarray:
    """(H, W, 3) uint8: `scene` rendered at a random side in FINE_SIDES pixels (a render seed of its
    own) and area-averaged onto the scene's grid: partial walls and icons blended into the floor."""
    h, w = scene.shape
    side = int(rng.integers(FINE_SIDES[0], FINE_SIDES[1] + 1))
    fine = render(scene.boxes, scene.objects, (side * h // max(h, w), side * w // max(h, w)),
                  seed=int(rng.integers(1 << 31)))
    return resample_image(fine, (h, w))


def example_targets(provider: OracleFieldProvider, layout: Layout, field_cap: float) -> dict[str, np.ndarray]:
    """Exact targets of every (layout, kind): F (K, L, H, W, 2) float16, weights (K, L, H, W) float16."""
    scene = layout.scene
    sources = [np.array([o.position for o in scene.instances(k)]) for k in layout.kinds]
    u, score, _ = provider.solve_heat(scene, sources)                     # (L, K, H, W), (L, K, H, W, 2)
    sigma = provider.schedule.sigma.astype(np.float32)
    f = score * sigma[:, None, None, None, None]
    n = np.linalg.norm(f, axis=-1, keepdims=True)
    f = f * np.minimum(1.0, field_cap / np.maximum(n, 1e-12))
    wts = u / np.maximum(u.sum(axis=(2, 3), keepdims=True), 1e-300)
    return {"field": np.moveaxis(f, 1, 0).astype(np.float16), "weights": np.moveaxis(wts, 1, 0).astype(np.float16)}


def build_shard(cfg: TrainConfig, split: str, shard: int) -> dict[str, np.ndarray]:
    """All examples of one shard as arrays (n examples)."""
    dc = cfg.data
    provider = OracleFieldProvider(cfg.heat, cfg.robot, cache_size=1)
    total = dc.layouts if split == "train" else dc.validation_layouts
    cols: dict[str, list] = {k: [] for k in ("image", "fine", "obstacles", "icons", "field", "weights", "kind",
                                             "layout", "sealed")}
    for i in range(shard * dc.shard_size, min(total, (shard + 1) * dc.shard_size)):
        layout = make_layout(dc, cfg.seed, split, i)
        t = example_targets(provider, layout, cfg.model.field_cap)
        fine = fine_picture(layout.scene, np.random.default_rng([cfg.seed, SPLITS[split], i, 3]))
        for j, k in enumerate(layout.kinds):
            cols["image"].append(layout.scene.image)
            cols["fine"].append(fine)
            cols["obstacles"].append(layout.scene.mask)
            cols["icons"].append(icon_footprint(layout.scene.objects, layout.scene.shape))
            cols["field"].append(t["field"][j])
            cols["weights"].append(t["weights"][j])
            cols["kind"].append(KIND_INDEX[k])
            cols["layout"].append(i)
            cols["sealed"].append(layout.sealed and j == 0)
        provider._solvers.clear()
    return {k: np.stack(v) for k, v in cols.items()}


def data_signature(cfg: TrainConfig) -> dict:
    """What the cached data depends on; a data dir made with other settings is refused."""
    d = cfg.to_dict()
    return {"format": DATA_FORMAT, "seed": cfg.seed, "data": d["data"], "heat": d["heat"], "robot": d["robot"],
            "field_cap": cfg.model.field_cap}


def shard_path(data_dir: Path, split: str, shard: int) -> Path:
    return Path(data_dir) / f"{split}-{shard:05d}.npz"


def num_shards(cfg: TrainConfig, split: str) -> int:
    total = cfg.data.layouts if split == "train" else cfg.data.validation_layouts
    return -(-total // cfg.data.shard_size)


def _check_signature(cfg: TrainConfig, data_dir: Path) -> None:
    sig_file = data_dir / "data.json"
    sig = data_signature(cfg)
    if sig_file.exists():
        try:
            old = json.loads(sig_file.read_text())
        except (OSError, json.JSONDecodeError) as e:
            raise DataError(f"{sig_file} is unreadable ({e}); delete the data dir to regenerate") from None
        if old != sig:
            raise DataError(f"{data_dir} holds data made with other settings (seed, data, heat or robot); "
                            "choose another data_dir or delete it")
    else:
        atomic_write_text(sig_file, json.dumps(sig, indent=1))


def _write_shard(job) -> tuple[str, int, int]:
    cfg_dict, data_dir, split, shard = job
    cfg = TrainConfig.from_dict(cfg_dict)
    arrays = build_shard(cfg, split, shard)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    atomic_write_bytes(shard_path(Path(data_dir), split, shard), buf.getvalue())
    return split, shard, len(arrays["kind"])


def generate(cfg: TrainConfig, data_dir: str | Path | None = None, workers: int | None = None,
             log: Callable[[str], None] = print) -> Path:
    """Write every missing shard of both splits (resumable: existing shards are kept)."""
    data_dir = Path(data_dir or cfg.data_dir)
    data_dir.mkdir(parents=True, exist_ok=True)
    _check_signature(cfg, data_dir)
    jobs = [(cfg.to_dict(), str(data_dir), split, s) for split in ("val", "train")
            for s in range(num_shards(cfg, split)) if not shard_path(data_dir, split, s).exists()]
    total = sum(num_shards(cfg, s) for s in SPLITS)
    if not jobs:
        log(f"data: {total} shards already in {data_dir}")
        return data_dir
    log(f"data: generating {len(jobs)} of {total} shards in {data_dir} "
        f"({cfg.data.layouts} train + {cfg.data.validation_layouts} validation layouts)")
    workers = max(1, min(workers or cfg.data.workers, len(jobs)))
    t0, done = time.time(), 0
    ctx = mp.get_context("spawn") if workers > 1 else None
    pool = ctx.Pool(workers) if ctx else None
    try:
        it = pool.imap_unordered(_write_shard, jobs) if pool else map(_write_shard, jobs)
        for split, shard, n in it:
            done += 1
            el = time.time() - t0
            log(f"data: [{done}/{len(jobs)}] {split} shard {shard} ({n} examples)  "
                f"{el:.0f}s elapsed, ETA {el / done * (len(jobs) - done):.0f}s")
    finally:
        if pool:
            pool.terminate()
            pool.join()
    return data_dir


def load_split(cfg: TrainConfig, split: str, data_dir: str | Path | None = None) -> dict[str, np.ndarray]:
    """All shards of a split in memory, concatenated."""
    data_dir = Path(data_dir or cfg.data_dir)
    parts = []
    for s in range(num_shards(cfg, split)):
        p = shard_path(data_dir, split, s)
        if not p.exists():
            raise DataError(f"missing data shard {p}; run `lhd data --config ...` (or `lhd train`) to generate it")
        try:
            with np.load(p) as z:
                parts.append({k: z[k] for k in z.files})
        except (OSError, ValueError, zlib.error, EOFError) as e:
            raise DataError(f"data shard {p} is corrupt ({e}); delete it and generate again") from None
    data = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    data["sibling"] = siblings(data["layout"])
    return data


def siblings(layout: np.ndarray) -> np.ndarray:
    """(n,) for each example the index of another example of the same layout (another object
    kind on the same image), or -1 where the layout has a single example."""
    out = np.full(len(layout), -1, dtype=np.int64)
    order = np.argsort(layout, kind="stable")
    sorted_layout = layout[order]
    starts = np.flatnonzero(np.r_[True, sorted_layout[1:] != sorted_layout[:-1]])
    ends = np.r_[starts[1:], len(layout)]
    for a, b in zip(starts, ends):
        if b - a > 1:
            group = order[a:b]
            out[group] = np.roll(group, -1)
    return out
