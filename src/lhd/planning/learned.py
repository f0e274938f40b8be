"""The learned field provider: score fields from the raw image and the instructions alone.

Per plan call the network runs once per image (encoder, cached by image) and once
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

from lhd.config import TrainConfig
from lhd.model.checkpoint import load_checkpoint
from lhd.model.unet import ScoreNet
from lhd.geometry.clearance import GridClearance
from lhd.fields import ProviderCapabilities, ScoreFields
from lhd.heat.schedule import HeatSchedule
from lhd.scenes.tasks import ProblemError, Task, task_sources
from lhd.scenes.geometry import symmetry, symmetry_inverse
from lhd.scenes.instructions import InstructionError, parse_instruction
from lhd.scenes.scene import Scene
from lhd.text.encoders import load_encoder

SHIPPED_CHECKPOINT = Path(__file__).resolve().parent.parent / "checkpoints" / "minilm-64"
VIEW_SYMMETRIES = (0, 3, 5, 6, 1, 2, 4, 7)   # lhd.scenes.geometry.symmetry codes; the first 2 and 4 are groups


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
    """
    name = "learned"
    capabilities = ProviderCapabilities(exact_obstacles=False, estimated_obstacles=True, goal_regions=True,
                                        reachability=False, timings=True, warm_up=False)

    def __init__(self, checkpoint: str | Path | None = None, device: str = "cpu", cache_size: int = 8,
                 goal_gate: bool = True, views: int = 1):
        ck = load_checkpoint(checkpoint or SHIPPED_CHECKPOINT, device=device)
        self._setup(ck.model, ck.config, device, cache_size, goal_gate, views)
        self.checkpoint = ck.path

    @classmethod
    def from_model(cls, model: ScoreNet, config: TrainConfig, device="cpu", cache_size: int = 8,
                   goal_gate: bool = True, views: int = 1) -> "LearnedFieldProvider":
        self = cls.__new__(cls)
        self._setup(model, config, device, cache_size, goal_gate, views)
        self.checkpoint = None
        return self

    def _setup(self, model, config: TrainConfig, device, cache_size, goal_gate, views):
        if views not in (1, 2, 4, 8):
            raise ProblemError(f"views must be 1, 2, 4 or 8 (symmetries of the square), got {views}")
        self.goal_gate, self.views = goal_gate, views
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
        """What produced a result: the checkpoint, and the views when more than one."""
        return str(self.checkpoint) + (f" views={self.views}" if self.views > 1 else "")

    def _image_features(self, image: np.ndarray):
        key = hashlib.sha1(image.tobytes() + str(image.shape).encode()).hexdigest()
        if key not in self._images:
            h, w = image.shape[:2]
            f = 2 ** (len(self.config.model.channels) - 1)
            if h % f or w % f:
                raise ProblemError(f"the learned field needs an image whose sides divide by {f}, got {w}x{h}")
            x = torch.from_numpy(image.astype(np.float32) / 255.0).permute(2, 0, 1)[None].to(self.device)
            with torch.no_grad():
                feats = self.model.encode(x)
            obstacles = (feats.obstacle_logits[0, 0] > 0).cpu().numpy()
            self._images[key] = (feats, obstacles, GridClearance(obstacles))
            while len(self._images) > self.cache_size:
                self._images.popitem(last=False)
        self._images.move_to_end(key)
        return self._images[key]

    def obstacles(self, scene: Scene) -> np.ndarray:
        """(H, W) bool obstacle mask predicted from the scene's image."""
        return self._image_features(scene.image)[1]

    def clearance(self, scene: Scene) -> GridClearance:
        return self._image_features(scene.image)[2]

    def predict(self, image: np.ndarray, instructions: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For K instructions: F (L, K, H, W, 2) = sigma * score, the obstacle mask (H, W), and the
        grounding head's goal map (K, H, W) bool (cells the network places an instance of the
        instructed object on, goal logit > 0, grown by one cell). F and the goal logits are the
        mean over the provider's views, each mapped back to the image's frame."""
        t0 = time.perf_counter()
        feats_image, obstacles, _ = self._image_features(image)
        t1 = time.perf_counter()
        text = self.encoder.encode(list(instructions))
        t2 = time.perf_counter()
        tok = torch.from_numpy(text.tokens).to(self.device)
        mask = torch.from_numpy(text.mask).to(self.device)
        pooled = torch.from_numpy(text.pooled).to(self.device)
        h, w = image.shape[:2]
        none_h_w, none_l_h_w_2 = np.zeros((h, w)), np.zeros((0, 1, h, w, 2))
        f_sum, logit_sum = 0.0, 0.0
        for k in VIEW_SYMMETRIES[:self.views]:
            if k == 0:
                feats = feats_image                     # encoded above
            else:
                feats = self._image_features(symmetry(k, image, none_h_w, none_l_h_w_2, none_h_w)[0])[0]
            with torch.no_grad():
                per_text = feats.expand(torch.zeros(len(tok), dtype=torch.long))
                goal_logits = self.model.ground(per_text, pooled)            # (K, 1, H, W)
                basis = self.model.decode(per_text, tok, mask, pooled, goal_logits)
                f = self.model.field(basis, self._sigma_t)                    # (K, L, H, W, 2)
            _, _, f, logits = symmetry_inverse(k, image, none_h_w, f.cpu().numpy(), goal_logits[:, 0].cpu().numpy())
            f_sum, logit_sum = f_sum + f, logit_sum + logits
        goals = F_.max_pool2d(torch.from_numpy(logit_sum > 0).float()[:, None], 3, stride=1, padding=1)[:, 0] > 0
        out = np.ascontiguousarray((f_sum / self.views).transpose(1, 0, 2, 3, 4), dtype=np.float32)
        self.last_timings = {"image_encoder": t1 - t0, "text": t2 - t1, "network": time.perf_counter() - t2 + t1 - t0}
        return out, obstacles, goals.numpy()

    def fields(self, scene: Scene, tasks: Sequence[Task]) -> ScoreFields:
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
        f, obstacles, goals = self.predict(scene.image, texts)
        score = f / self.sigma.astype(np.float32)[:, None, None, None, None]
        sources = tuple(self._goal_candidates(scene, Task(instruction=t)) for t in texts)
        return ScoreFields(self.sigma, score, np.array(target), sources, None, None, obstacles,
                           goals if self.goal_gate else None)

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
