"""The learned field provider: score fields from the raw image and the instructions alone.

The network reads the scene's picture at its working grid (the longer side as many cells as its
training maps, lhd.scenes.picture: any picture size and aspect, resampled with area averaging, padded
to sides that divide by 8) and its fields, obstacle and goal maps are resampled back to the scene's
grid. Per plan call the network runs once per image (encoder, cached by image) and once
per distinct instruction (decoder + read-out of every level in one pass), never per
Langevin step. The scene's mask and goal positions, when it has them, are not read
here: they only validate the plan afterwards. The network's own obstacle prediction
serves the sampler's safety shield and the start check, and its grounding map decides
where a robot may count as arrived.
"""
from __future__ import annotations

import hashlib
from dataclasses import replace
import time
from collections import OrderedDict
from pathlib import Path
from typing import Sequence

import numpy as np
import torch
import torch.nn.functional as F_
from scipy import ndimage

from lhd.config import VIEWS, TrainConfig
from lhd.model.checkpoint import load_checkpoint
from lhd.model.unet import ScoreNet
from lhd.geometry.clearance import GridClearance
from lhd.fields import ProviderCapabilities, ScoreFields
from lhd.heat.schedule import HeatSchedule
from lhd.scenes.tasks import ProblemError, Task, task_sources
from lhd.scenes.geometry import symmetry, symmetry_inverse
from lhd.scenes.instructions import InstructionError, parse_instruction
from lhd.geometry.grid import cell_centres, half_extent
from lhd.scenes.picture import DEBLUR_SIGMAS, flat_field as flatten_light, richardson_lucy, working_image
from lhd.scenes.scene import Scene
from lhd.text.encoders import load_encoder

def resample_grid(values: torch.Tensor, shape: tuple[int, int], mode: str = "bilinear") -> torch.Tensor:
    """(N, C, h, w) values on a grid -> (N, C, H, W) on the grid `shape`, read at its cell centres in
    workspace units (lhd.geometry.grid; the two grids share the workspace's centre and may differ by
    a cell at its border); bilinear between cell centres, the border cells held beyond them."""
    an, bn = half_extent(values.shape[-2:])
    c = torch.from_numpy(cell_centres(tuple(shape)).astype(np.float32))
    grid = torch.stack([c[..., 0] / an, -c[..., 1] / bn], -1)[None].expand(len(values), -1, -1, -1)
    return F_.grid_sample(values, grid.to(values.dtype), mode=mode, padding_mode="border", align_corners=False)


PACKAGED_CHECKPOINTS = Path(__file__).resolve().parent.parent / "checkpoints"
ROBUST_CHECKPOINT = PACKAGED_CHECKPOINTS / "minilm-64-robust"      # camera pictures: light, texture, clutter, size
SHIPPED_CHECKPOINT = ROBUST_CHECKPOINT                              # the default (since 2026-12-24)
CLEAN_CHECKPOINT = PACKAGED_CHECKPOINTS / "minilm-64"              # the default before: clean renders only
VIEW_SYMMETRIES = (0, 3, 5, 6, 1, 2, 4, 7)   # lhd.scenes.geometry.symmetry codes; the first 2 and 4 are groups
DEBLUR_MARGIN = 0.8          # a deconvolution is read only when its obstacle entropy is under this share of the image's
DEBLUR_FROM = 0.008          # nats: an image whose obstacle entropy is under this is sharp (no deconvolution tried)
REGION_FLOOR = 0.5           # a goal region whose peak logit is under this share of its instruction's strongest: dropped
OBSTACLE_WEAK = -1.0         # obstacle logit: a cell beside a predicted obstacle is one too from this (cautious_obstacles)


def checkpoint_path(checkpoint: str | Path | None) -> Path:
    """A checkpoint directory: the shipped default for None; a path as given when it exists; else the
    name of a checkpoint packaged with lhd ("minilm-64", "minilm-64-robust", "minilm-64-noaug",
    "minilm-64-object")."""
    if checkpoint is None:
        return SHIPPED_CHECKPOINT
    path = Path(checkpoint)
    packaged = PACKAGED_CHECKPOINTS / str(checkpoint)
    return packaged if not path.exists() and len(path.parts) == 1 and packaged.is_dir() else path


def image_key(image: np.ndarray) -> str:
    """The provider's cache key of a working-grid image: its bytes and shape."""
    return hashlib.sha1(image.tobytes() + str(image.shape).encode()).hexdigest()


def obstacle_entropy(logits: torch.Tensor) -> float:
    """Mean binary entropy (nats) of the obstacle head's cells from their (h, w) logits: 0 where the head
    is certain. A blurred picture leaves it unsure along every wall (the blur test: 0.020 on the image as
    it is, 0.011 deconvolved by 0.9 px; a sharp render 0.004, deconvolved 0.006-0.013)."""
    p = torch.sigmoid(logits.float())
    return float(-(p * torch.log(p.clamp_min(1e-9)) + (1 - p) * torch.log((1 - p).clamp_min(1e-9))).mean())


def cautious_obstacles(logits: np.ndarray, weak: float = OBSTACLE_WEAK) -> np.ndarray:
    """(H, W) obstacle-head logits -> (H, W) bool obstacle map: every cell over 0, and every cell over
    `weak` that is 4-adjacent to one (hysteresis, one step). A wall's edge cell that the picture covers
    only in part (a picture of another size: its walls off the working grid's lines) is read at logits
    between -0.2 and -4.8; taken as free, it let a robot cut a wall's end by 4 mm. Measured with minilm-64-robust
    (docs/vision.md): on the held-out renders the step adds 582 wall cells and 10 free ones."""
    strong = logits > 0
    return strong | (ndimage.binary_dilation(strong, structure=ndimage.generate_binary_structure(2, 1))
                     & (logits > weak))


def strong_regions(logits: np.ndarray, floor: float = REGION_FLOOR) -> np.ndarray:
    """(K, H, W) goal logits -> (K, H, W) bool: per instruction, the connected regions of logit > 0
    whose peak logit is at least `floor` times the peak of its strongest region (floor 0: every
    region). The grounding head marks the instructed object's instances strongly and what merely
    shares its colour (clutter, texture) weakly: under the harder Clutter, 50 of 55 such regions
    peak under half their instruction's strongest, and 1 of 107 instance regions does."""
    out = logits > 0
    if floor <= 0:
        return out
    for k in range(len(logits)):
        labels, count = ndimage.label(out[k])
        if count > 1:
            peaks = ndimage.maximum(logits[k], labels, np.arange(1, count + 1))
            out[k] &= ~np.isin(labels, np.flatnonzero(peaks < floor * peaks.max()) + 1)
    return out


class LearnedFieldProvider:
    """Score fields from the ScoreNet: score = F / sigma at the training levels.

    goal_gate: a robot counts as arrived only on the grounding head's goal map of its
    instruction (ScoreFields.goal_regions), not wherever the field is small: the learned
    field also has small values in doors and at aisle ends, where a robot taken for
    arrived stops, yields to every other robot and blocks the passage.

    views: test-time augmentation. The network, trained on all 8 symmetries of the square,
    also runs on the image turned by 180 degrees (views=2) or by every quarter turn
    (views=4, 8 adds the mirror images); fields and goal logits are mapped back and averaged.
    Costs one network pass per view and instruction.

    region_floor: the grounding map keeps, per instruction, only the regions whose peak goal logit
    is at least this share of the strongest one's (strong_regions; 0 keeps every region).

    flat_field: divide the picture's uneven light (a lamp spot, a vignette) out of the working-grid
    image before the network reads it (lhd.scenes.picture.flat_field): training's light augmentation is
    linear ramps and smooth gain fields, far milder than a lamp's spot. False feeds the image as it is.

    deblur: undo a camera's blur blindly (sharpest): the working-grid image and its Richardson-Lucy
    deconvolutions by each of DEBLUR_SIGMAS go through the encoder, and the network reads the one
    whose obstacle map it is most certain of (the lowest mean binary entropy, obstacle_entropy), a
    deconvolution only when it beats the image as it is by DEBLUR_MARGIN. False feeds the image as it is.

    obstacle_weak: the obstacle map (the shield's, the start check's, the coordination's) holds the cells
    the obstacle head reads over 0 and those over this logit beside them (cautious_obstacles); 0 reads
    the head at 0 alone.
    """
    name = "learned"
    capabilities = ProviderCapabilities(exact_obstacles=False, estimated_obstacles=True, goal_regions=True,
                                        reachability=False, timings=True, warm_up=False)

    def __init__(self, checkpoint: str | Path | None = None, device: str = "cpu", cache_size: int = 8,
                 goal_gate: bool = True, views: int = 1, region_floor: float = REGION_FLOOR, flat_field: bool = True,
                 deblur: bool = True, obstacle_weak: float = OBSTACLE_WEAK):
        ck = load_checkpoint(checkpoint_path(checkpoint), device=device)
        self._setup(ck.model, ck.config, device, cache_size, goal_gate, views, region_floor, flat_field, deblur,
                    obstacle_weak)
        self.checkpoint = ck.path

    @classmethod
    def from_model(cls, model: ScoreNet, config: TrainConfig, device="cpu", cache_size: int = 8,
                   goal_gate: bool = True, views: int = 1, region_floor: float = REGION_FLOOR,
                   flat_field: bool = True, deblur: bool = True, obstacle_weak: float = OBSTACLE_WEAK
                   ) -> "LearnedFieldProvider":
        self = cls.__new__(cls)
        self._setup(model, config, device, cache_size, goal_gate, views, region_floor, flat_field, deblur,
                    obstacle_weak)
        self.checkpoint = None
        return self

    def _setup(self, model, config: TrainConfig, device, cache_size, goal_gate, views, region_floor, flat_field,
               deblur, obstacle_weak):
        if views not in VIEWS:
            raise ProblemError(f"views must be 1, 2, 4 or 8 (symmetries of the square), got {views}")
        if not 0.0 <= region_floor < 1.0:
            raise ProblemError(f"region_floor must lie in [0, 1), got {region_floor}")
        if not obstacle_weak <= 0.0:
            raise ProblemError(f"obstacle_weak is an obstacle logit at most 0, got {obstacle_weak}")
        self.obstacle_weak = float(obstacle_weak)
        self.goal_gate, self.views, self.region_floor = goal_gate, views, float(region_floor)
        self.flat_field, self.deblur = bool(flat_field), bool(deblur)
        self.last_deblur_px = 0.0                    # the deconvolution the last network_image chose (px)
        self.capabilities = replace(type(self).capabilities, goal_regions=goal_gate)
        self.model, self.config = model.eval(), config
        self.device = torch.device(device)
        self.encoder = load_encoder(config.model.text_encoder, config.model.max_tokens)
        self.sigma = HeatSchedule.from_config(config.heat).sigma
        self._sigma_t = torch.tensor(self.sigma, dtype=torch.float32, device=self.device)
        self._images: OrderedDict = OrderedDict()
        self.cache_size = cache_size
        self.last_timings: dict[str, float] = {}

    def warm_up(self, scene: Scene) -> None:
        """Nothing per map: the image is encoded (and cached) on its first fields() call."""

    @property
    def tag(self) -> str:
        """What produced a result: the checkpoint, the views when more than one, a region floor
        other than the default, the flat field and the deblurring when off, an obstacle_weak other than the
        default."""
        return (str(self.checkpoint) + (f" views={self.views}" if self.views > 1 else "")
                + (f" region_floor={self.region_floor:g}" if self.region_floor != REGION_FLOOR else "")
                + (f" obstacle_weak={self.obstacle_weak:g}" if self.obstacle_weak != OBSTACLE_WEAK else "")
                + ("" if self.flat_field else " flat_field=off") + ("" if self.deblur else " deblur=off"))

    @property
    def working_side(self) -> int:
        """Cells on the longer side of the grid the network reads (its training maps' side)."""
        return self.config.data.resolution

    def network_image(self, image: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """The picture (h, w, 3) uint8 of a scene whose grid is `shape`, on the network's working grid of
        that workspace (lhd.scenes.picture.working_image; area averaging), its light flattened when
        `flat_field` (lhd.scenes.picture.flat_field), deblurred when `deblur` (sharpest)."""
        net = working_image(image, shape, self.working_side)
        net = flatten_light(net) if self.flat_field else net
        return self.sharpest(net) if self.deblur else net

    def sharpest(self, image: np.ndarray) -> np.ndarray:
        """The working-grid image (h, w, 3) uint8 or its Richardson-Lucy deconvolution by one of
        DEBLUR_SIGMAS (px), whichever the obstacle head reads with the lowest obstacle_entropy; a
        deconvolution must beat the image as it is by DEBLUR_MARGIN (sets last_deblur_px). A sharp picture
        comes back as it is: deconvolving it adds ringing, and the head grows less certain. One the head
        reads with an entropy under DEBLUR_FROM is not searched (the renders: under 0.007; blurred 1.2 px:
        0.006-0.022), so a sharp picture costs no more encoder passes."""
        best, best_sigma = image, 0.0
        best_h = obstacle_entropy(self._obstacle_logits(image))
        self.last_deblur_px = 0.0
        if best_h < DEBLUR_FROM:
            return image
        best_h *= DEBLUR_MARGIN
        for sigma in DEBLUR_SIGMAS:
            candidate = richardson_lucy(image, sigma)
            h = obstacle_entropy(self._obstacle_logits(candidate))
            if h < best_h:
                best, best_sigma, best_h = candidate, sigma, h
        self.last_deblur_px = best_sigma
        return best

    def _obstacle_logits(self, image: np.ndarray) -> torch.Tensor:
        """(h, w) obstacle-head logits of a working-grid image (encoded once, cached with its features)."""
        self._image_features(image)
        return self._images[image_key(image)][3]

    def _image_features(self, image: np.ndarray):
        """(features, obstacle mask, its clearance) of a working-grid image (h, w, 3) uint8; the encoder
        runs on it padded (edge pixels repeated, symmetrically) to sides that divide by 2^(levels-1),
        the mask is cropped back to (h, w)."""
        key = image_key(image)
        if key not in self._images:
            top, bottom, left, right = self._padding(image.shape[:2])
            padded = np.pad(image, ((top, bottom), (left, right), (0, 0)), mode="edge")
            x = torch.from_numpy(padded.astype(np.float32) / 255.0).permute(2, 0, 1)[None].to(self.device)
            with torch.no_grad():
                feats = self.model.encode(x)
            logits = feats.obstacle_logits[0, 0, top:top + image.shape[0], left:left + image.shape[1]]
            obstacles = cautious_obstacles(logits.cpu().numpy(), self.obstacle_weak)
            self._images[key] = (feats, obstacles, GridClearance(obstacles), logits, {})   # {}: other grids
            while len(self._images) > self.cache_size:
                self._images.popitem(last=False)
        self._images.move_to_end(key)
        return self._images[key][:3]

    def _padding(self, shape: tuple[int, int]) -> tuple[int, int, int, int]:
        """(top, bottom, left, right) cells that bring (H, W) to multiples of 2^(levels-1)."""
        f = 2 ** (len(self.config.model.channels) - 1)
        ph, pw = -shape[0] % f, -shape[1] % f
        return ph // 2, ph - ph // 2, pw // 2, pw - pw // 2

    def _grid_obstacles(self, net: np.ndarray, shape: tuple[int, int]):
        """(obstacle mask, clearance) on the scene's grid `shape` from the working-grid image `net`
        (network_image): the obstacle head's logits resampled (bilinear) from the working grid, > 0, and
        the cells cautious_obstacles added there, taken whole (nearest)."""
        feats, obstacles, clearance = self._image_features(net)
        shape = tuple(shape)
        if obstacles.shape == shape:
            return obstacles, clearance
        *_, logits, on_grids = self._images[image_key(net)]
        if shape not in on_grids:                     # computed once per image and grid
            logits = logits.float()
            added = torch.from_numpy(obstacles & ~(logits > 0).cpu().numpy()).float()
            mask = ((resample_grid(logits[None, None], shape)[0, 0] > 0)
                    | (resample_grid(added[None, None], shape, mode="nearest")[0, 0] > 0)).cpu().numpy()
            on_grids[shape] = (mask, GridClearance(mask))
        return on_grids[shape]

    def obstacles(self, scene: Scene) -> np.ndarray:
        """(H, W) bool obstacle mask predicted from the scene's image, on the scene's grid."""
        return self._grid_obstacles(self.network_image(scene.image, scene.shape), scene.shape)[0]

    def clearance(self, scene: Scene) -> GridClearance:
        return self._grid_obstacles(self.network_image(scene.image, scene.shape), scene.shape)[1]

    def predict(self, image: np.ndarray, instructions: Sequence[str],
                shape: tuple[int, int] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(F, obstacles, goal map) of predict_with_logits."""
        return self.predict_with_logits(image, instructions, shape)[:3]

    def ground(self, image: np.ndarray, instructions: Sequence[str], shape: tuple[int, int] | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
        """The grounding head alone, for K instructions: (goal map (K, H, W) bool, mean goal logits
        (K, H, W)) on `shape`, as predict_with_logits gives them, without decoding the score field (a
        baseline's goal extraction)."""
        _, _, goals, logits = self.predict_with_logits(image, instructions, shape, field=False)
        return goals, logits

    def predict_with_logits(self, image: np.ndarray, instructions: Sequence[str], shape: tuple[int, int] | None = None,
                            field: bool = True) -> tuple[np.ndarray | None, np.ndarray, np.ndarray, np.ndarray]:
        """For K instructions, on the grid `shape` (H, W) (default the image's; the image may have any
        size of that aspect): F (L, K, H, W, 2) = sigma * score, the obstacle mask (H, W), and the
        grounding head's goal map (K, H, W) bool (cells the network places an instance of the
        instructed object on, goal logit > 0, its weak regions dropped (strong_regions), grown by one
        working-grid cell). The network reads the
        image at its working grid (network_image); F and the goal logits are the mean over the
        provider's views, each mapped back to the image's frame, then resampled to `shape`. Fourth: the
        mean goal logits (K, H, W) on `shape`. field=False: the field is not decoded and F is None."""
        shape = tuple(image.shape[:2]) if shape is None else tuple(shape)
        t0 = time.perf_counter()
        net = self.network_image(image, shape)
        feats_image, _, _ = self._image_features(net)
        obstacles = self._grid_obstacles(net, shape)[0]
        t1 = time.perf_counter()
        text = self.encoder.encode(list(instructions))
        t2 = time.perf_counter()
        tok = torch.from_numpy(text.tokens).to(self.device)
        mask = torch.from_numpy(text.mask).to(self.device)
        pooled = torch.from_numpy(text.pooled).to(self.device)
        h, w = net.shape[:2]
        none_h_w, none_l_h_w_2 = np.zeros((h, w)), np.zeros((0, 1, h, w, 2))
        f_sum, logit_sum = 0.0, 0.0
        for k in VIEW_SYMMETRIES[:self.views]:
            view = net if k == 0 else symmetry(k, net, none_h_w, none_l_h_w_2, none_h_w)[0]
            feats = feats_image if k == 0 else self._image_features(view)[0]
            top, _, left, _ = self._padding(view.shape[:2])
            crop = (slice(None), slice(None), slice(top, top + view.shape[0]), slice(left, left + view.shape[1]))
            with torch.no_grad():
                per_text = feats.expand(torch.zeros(len(tok), dtype=torch.long))
                goal_logits = self.model.ground(per_text, pooled)            # (K, 1, Hp, Wp)
                if field:
                    basis = self.model.decode(per_text, tok, mask, pooled, goal_logits)
                    f = self.model.field(basis, self._sigma_t)[crop].cpu().numpy()  # (K, L, h, w, 2)
                else:                                                        # an empty field in the view's frame
                    f = np.zeros((0, 1, *view.shape[:2], 2))
            _, _, f, logits = symmetry_inverse(k, view, none_h_w, f, goal_logits[crop][:, 0].cpu().numpy())
            f_sum, logit_sum = f_sum + f, logit_sum + logits
        goals = F_.max_pool2d(torch.from_numpy(strong_regions(logit_sum, self.region_floor)).float()[:, None], 3,
                              stride=1, padding=1)[:, 0]
        f_mean = torch.from_numpy(np.ascontiguousarray(f_sum / self.views, dtype=np.float32)) if field else None
        logits = torch.from_numpy(np.ascontiguousarray(logit_sum / self.views, dtype=np.float32))
        if (h, w) != shape:
            if field:
                k_, l_ = f_mean.shape[:2]
                f_mean = resample_grid(f_mean.permute(0, 1, 4, 2, 3).reshape(k_, l_ * 2, h, w), shape)
                f_mean = f_mean.reshape(k_, l_, 2, *shape).permute(0, 1, 3, 4, 2)
            goals = resample_grid(goals[:, None], shape, mode="nearest")[:, 0]
            logits = resample_grid(logits[:, None], shape)[:, 0]
        out = np.ascontiguousarray(f_mean.numpy().transpose(1, 0, 2, 3, 4)) if field else None
        self.last_timings = {"image_encoder": t1 - t0, "text": t2 - t1, "network": time.perf_counter() - t2 + t1 - t0}
        return out, obstacles, goals.numpy() > 0, logits.numpy()

    def fields(self, scene: Scene, tasks: Sequence[Task], levels: int | None = None) -> ScoreFields:
        """(every level: the network predicts them in one pass, whatever `levels` asks)"""
        labels: dict[str, int] = {}
        texts: list[str] = []
        target = []
        for t in tasks:
            if t.instruction is None:
                raise ProblemError("the learned field follows instructions; a goal given as coordinates needs "
                                   "--field oracle")
            if t.instruction not in labels:
                labels[t.instruction] = len(texts)
                texts.append(t.instruction)
            target.append(labels[t.instruction])
        f, obstacles, goals, logits = self.predict_with_logits(scene.image, texts, scene.shape)
        score = f / self.sigma.astype(np.float32)[:, None, None, None, None]
        sources = tuple(self._goal_candidates(scene, Task(instruction=t)) for t in texts)
        return ScoreFields(self.sigma, score, np.array(target), sources, None, None, obstacles,
                           goals if self.goal_gate else None, logits)

    @staticmethod
    def _goal_candidates(scene: Scene, task: Task) -> np.ndarray:
        """The instances the plan is validated against, when the scene knows its objects (else (0, 2))."""
        if not scene.objects:
            try:
                parse_instruction(task.instruction)          # a nonsense instruction is still an error
            except InstructionError as e:
                raise ProblemError(str(e)) from None
            return np.zeros((0, 2))
        return task_sources(scene, task)
