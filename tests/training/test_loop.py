import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from lhd.model.checkpoint import CheckpointError, load_checkpoint
from lhd.model.unet import ScoreNet
from lhd.training.loop import GOAL_POS_WEIGHT, checksum, dsm_loss, goal_mask, learning_rate, load_weights, losses, train
from tests.conftest import tiny_train_config

ROOT = Path(__file__).resolve().parents[2]


def test_training_writes_checkpoint_history_and_validation(tiny_run):
    cfg, run = tiny_run
    for f in ("model.safetensors", "config.json", "optimizer.safetensors", "optimizer.json", "history.jsonl"):
        assert (run / f).is_file(), f
    ck = load_checkpoint(run)
    assert ck.step == 4 and ck.config == cfg
    hist = [json.loads(line) for line in (run / "history.jsonl").read_text().splitlines()]
    assert [h["step"] for h in hist if "step" in h] == [1, 2, 3, 4]
    val = [h["validation"] for h in hist if "validation" in h]
    assert val and {"val_field_error", "val_cosine", "val_team_success"} <= set(val[0])
    assert ck.metrics["val_field_error"] == val[-1]["val_field_error"]


def test_resume_continues_the_same_run(tmp_path):
    """4 steps in one go == 2 steps, stop, --resume to 4 (batches are a function of the step), and the
    same whether the batches are made ahead in a second process (prefetch, the default) or not."""
    cfg = tiny_train_config(tmp_path, validation_cases=0, validate_every=100)
    assert cfg.prefetch > 0
    train(replace(cfg, prefetch=0), tmp_path / "straight", device="cpu", log=lambda *_: None)
    train(replace(cfg, steps=2), tmp_path / "split", device="cpu", log=lambda *_: None)
    assert load_checkpoint(tmp_path / "split").step == 2
    train(cfg, tmp_path / "split", resume=True, device="cpu", log=lambda *_: None)
    a, b = load_checkpoint(tmp_path / "straight"), load_checkpoint(tmp_path / "split")
    assert b.step == 4
    for k, v in a.model.state_dict().items():
        torch.testing.assert_close(v, b.model.state_dict()[k], rtol=1e-5, atol=1e-6)
    # and training did change the weights
    c = tiny_train_config(tmp_path)
    fresh = load_checkpoint(tmp_path / "straight").model
    torch.manual_seed(c.seed)
    from lhd.model.unet import ScoreNet
    assert checksum(ScoreNet(c.model)) != checksum(fresh)


def test_a_failing_batch_process_stops_the_training_with_its_error(tmp_path, monkeypatch):
    import lhd.training.loop as loop

    def broken(self, rng, index, augment=True):
        raise ValueError("no such picture")
    cfg = tiny_train_config(tmp_path, validation_cases=0, validate_every=100)
    monkeypatch.setattr(loop.Batcher, "__call__", broken)
    with pytest.raises(RuntimeError, match="the batch process failed(.|\n)*no such picture"):
        train(cfg, tmp_path / "run", device="cpu", log=lambda *_: None)


def test_loss_formulas():
    class Fake(torch.nn.Module):
        def __init__(self, pred_grid):
            super().__init__()
            self.pred_grid = pred_grid

        def forward(self, image, tokens, mask, pooled, sigma, pos=None):
            from lhd.training.loop import field_at_grid_positions
            f = self.pred_grid if pos is None else field_at_grid_positions(self.pred_grid, pos)
            return f, torch.zeros(len(image), 1, 4, 4), torch.zeros(len(image), 1, 4, 4), None

    cfg = tiny_train_config(Path("/tmp"))
    g = torch.Generator().manual_seed(0)
    target = torch.randn(2, 3, 4, 4, 2, generator=g)
    pred = target + 0.5                                     # |pred - target|^2 = 0.5 everywhere
    w = torch.rand(2, 3, 4, 4, generator=g)
    w = w / w.sum((2, 3), keepdim=True)
    batch = {"image": torch.zeros(2, 3, 4, 4), "tokens": None, "mask": None, "pooled": None, "field": target,
             "weights": w, "obstacles": torch.zeros(2, 1, 4, 4)}
    dense = losses(Fake(pred), batch, torch.ones(3), replace(cfg, objective="dense"))
    assert dense["field"].item() == pytest.approx(0.5, rel=1e-5)
    assert dense["obstacle"].item() == pytest.approx(np.log(2), rel=1e-5)
    batch["pos"] = torch.rand(2, 3, 9, 2, generator=g) * 2 - 1
    pts = losses(Fake(pred), batch, torch.ones(3), cfg)
    assert pts["field"].item() == pytest.approx(0.5, rel=1e-5)
    mask = goal_mask(w)
    n_pos = mask.sum().item()
    expect_goal = np.log(2) * (GOAL_POS_WEIGHT * n_pos + (mask.numel() - n_pos)) / mask.numel()
    assert pts["goal"].item() == pytest.approx(expect_goal, rel=1e-5)
    assert pts["loss"].item() == pytest.approx(0.5 + cfg.obstacle_weight * np.log(2) + cfg.goal_weight * expect_goal,
                                               rel=1e-5)
    assert losses(Fake(target), batch, torch.ones(3), cfg)["field"].item() == pytest.approx(0.0, abs=1e-10)
    # dense with a distractor share: the error where the other object's heat is counts with weight delta
    err = torch.zeros(2, 3, 4, 4)
    err[:, :, 0, 0] = 1.0                                    # wrong only in cell (0, 0)
    dis = torch.zeros(2, 3, 4, 4)
    dis[:, :, 0, 0] = 1.0                                    # ... where the distractor's heat is
    batch2 = {**batch, "distractor": dis}
    del batch2["pos"]
    dc = replace(cfg, objective="dense", uniform_share=0.25, distractor_share=0.25)
    pred2 = target + torch.sqrt(err / 2)[..., None]
    expect = ((0.5 * w[:, :, 0, 0] + 0.25 / 16 + 0.25)).mean().item()
    assert losses(Fake(pred2), batch2, torch.ones(3), dc)["field"].item() == pytest.approx(expect, rel=1e-5)


def test_dsm_loss_is_the_sigma_squared_weighted_score_error():
    """lambda(sigma) = sigma^2: with F = sigma s_theta and target sigma grad log u_t, the dense loss is
    the u_t-weighted sum over cells of sigma^2 |s_theta - grad log u_t|^2, averaged over examples
    and levels; the points loss is the mean over positions of the error read there."""
    g = torch.Generator().manual_seed(1)
    sigma = torch.tensor([0.02, 0.1, 1.0])[None, :, None, None, None]          # (1, L, 1, 1, 1)
    s_theta, grad_log_u = torch.randn(2, 3, 4, 4, 2, generator=g), torch.randn(2, 3, 4, 4, 2, generator=g)
    w = torch.rand(2, 3, 4, 4, generator=g)
    w = w / w.sum((2, 3), keepdim=True)
    expect = (w * sigma[..., 0] ** 2 * (s_theta - grad_log_u).pow(2).sum(-1)).sum((2, 3)).mean()
    got = dsm_loss(sigma * s_theta, sigma * grad_log_u, weights=w)
    torch.testing.assert_close(got, expect)
    # a uniform share rho spreads weight rho / HW over every cell
    err = (sigma * (s_theta - grad_log_u)).pow(2).sum(-1)
    torch.testing.assert_close(dsm_loss(sigma * s_theta, sigma * grad_log_u, weights=w, uniform_share=0.5),
                               (0.5 * w * err + 0.5 / 16 * err).sum((2, 3)).mean())
    # points: positions at the cell centres read the grid exactly
    rows, cols = torch.meshgrid(torch.arange(4), torch.arange(4), indexing="ij")
    centres = torch.stack([-1 + (cols + 0.5) / 2, 1 - (rows + 0.5) / 2], -1).reshape(1, 1, 16, 2).expand(2, 3, 16, 2)
    target = sigma * grad_log_u
    pred = (sigma * s_theta).reshape(2, 3, 16, 2)
    torch.testing.assert_close(dsm_loss(pred, target, pos=centres), err.mean())


def test_fine_tuning_starts_from_the_given_weights(tiny_run, tmp_path):
    cfg, run = tiny_run
    ft = replace(cfg, steps=1, init_from=str(run), lr=1e-12, warmup_steps=1, validation_cases=0, distractor_share=0.1)
    train(ft, tmp_path / "ft", device="cpu", log=lambda *_: None)
    a, b = load_checkpoint(run).model.state_dict(), load_checkpoint(tmp_path / "ft")
    assert b.step == 1 and b.config.init_from == str(run)
    for k, v in a.items():                                    # one step at lr ~ 0 from those weights
        torch.testing.assert_close(v, b.model.state_dict()[k], rtol=1e-4, atol=1e-6)
    from lhd.model.checkpoint import CheckpointError
    other = replace(ft, model=replace(cfg.model, head_width=8))
    with pytest.raises(CheckpointError, match="model settings differ"):
        train(other, tmp_path / "bad", device="cpu", log=lambda *_: None)


def test_learning_rate_warmup_and_decay(tmp_path):
    cfg = tiny_train_config(tmp_path, steps=100, warmup_steps=10, lr=1e-3)
    assert learning_rate(cfg, 0) == pytest.approx(1e-4)
    assert learning_rate(cfg, 9) == pytest.approx(1e-3)
    assert learning_rate(cfg, 100) == pytest.approx(1e-4)
    assert learning_rate(cfg, 50) < learning_rate(cfg, 20)


@pytest.mark.slow
def test_two_process_distributed_run_ends_with_identical_weights(tmp_path):
    cfg = tiny_train_config(tmp_path, validation_cases=0, validate_every=100, steps=3)
    (tmp_path / "cfg.json").write_text(json.dumps(cfg.to_dict()))
    env = dict(os.environ, OMP_NUM_THREADS="1")
    torchrun = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2"]
    p = subprocess.run(torchrun + ["-m", "lhd.cli.main", "train", "--config", str(tmp_path / "cfg.json"),
                                   "--out", str(tmp_path / "ddp"), "--device", "cpu"],
                       capture_output=True, text=True, env=env, cwd=ROOT, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    ranks = [json.loads((tmp_path / "ddp" / "ranks" / f"rank{r}.json").read_text()) for r in (0, 1)]
    assert [r["world_size"] for r in ranks] == [2, 2] and [r["step"] for r in ranks] == [3, 3]
    assert ranks[0]["checksum"] == ranks[1]["checksum"]
    assert checksum(load_checkpoint(tmp_path / "ddp").model) == ranks[0]["checksum"]


def test_grounding_loss_weighs_the_lookalikes_as_hard_negatives():
    """Logits high on a look-alike pixel cost 1 + lookalike_weight times what they cost elsewhere on the
    floor; weight 0 (or no mask) is the plain BCE with the goal cells GOAL_POS_WEIGHT times as heavy."""
    import torch
    import torch.nn.functional as F_
    from lhd.training.loop import GOAL_POS_WEIGHT, grounding_loss
    target = torch.zeros(1, 1, 4, 4)
    target[0, 0, 0, 0] = 1.0
    look = torch.zeros(1, 1, 4, 4)
    look[0, 0, 3, 3] = 1.0
    plain = F_.binary_cross_entropy_with_logits(torch.zeros(1, 1, 4, 4), target,
                                                pos_weight=torch.tensor(GOAL_POS_WEIGHT))
    assert torch.isclose(grounding_loss(torch.zeros(1, 1, 4, 4), target), plain)
    assert torch.isclose(grounding_loss(torch.zeros(1, 1, 4, 4), target, look, 0.0), plain)
    on_look, on_floor = torch.full((1, 1, 4, 4), -5.0), torch.full((1, 1, 4, 4), -5.0)
    on_look[0, 0, 3, 3] = 5.0
    on_floor[0, 0, 2, 3] = 5.0
    base = grounding_loss(torch.full((1, 1, 4, 4), -5.0), target, look, 9.0)
    extra_look = grounding_loss(on_look, target, look, 9.0) - base
    extra_floor = grounding_loss(on_floor, target, look, 9.0) - base
    assert torch.isclose(extra_look, 10.0 * extra_floor, rtol=1e-3)
    with pytest.raises(Exception, match="lookalike_weight"):
        from lhd.config import TrainConfig
        TrainConfig(lookalike_weight=1.0).validate()             # the paper's augment draws no look-alikes


def test_goal_mask_marks_the_cells_of_the_instances():
    w = torch.zeros(1, 2, 8, 8)
    w[0, 0, 2, 3], w[0, 0, 6, 6] = 0.7, 0.3          # two instances at the smallest level
    w[0, 0, 0, 0] = 0.001                            # a trace below 1% of the peak: not a goal
    w[0, 1] = 1 / 64
    m = goal_mask(w)[0, 0]
    assert m[2, 3] == 1 and m[1, 2] == 1 and m[6, 6] == 1 and m[4, 4] == 0
    assert m.sum() == 18                             # a 3x3 block around each


def _default_sigint():
    """In the child before exec: SIGINT back to its default, so that Python turns it into
    KeyboardInterrupt even when this test runs in a background job (which ignores SIGINT)."""
    import signal
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_ctrl_c_writes_a_checkpoint_and_says_how_to_resume(tmp_path, sig):
    """Ctrl-C, or a scheduler's SIGTERM: the trainer checkpoints, exits 130 and says how to resume."""
    import signal
    import time
    cfg = tiny_train_config(tmp_path, steps=100000, validation_cases=0, validate_every=100000,
                            checkpoint_every=100000)
    (tmp_path / "cfg.json").write_text(json.dumps(cfg.to_dict()))
    # output to files, not pipes: a full pipe would block the trainer in a write while the test waits
    with open(tmp_path / "out.txt", "w") as fo, open(tmp_path / "err.txt", "w") as fe:
        proc = subprocess.Popen([sys.executable, "-m", "lhd.cli.main", "train", "--config", str(tmp_path / "cfg.json"),
                                 "--out", str(tmp_path / "run"), "--device", "cpu"], cwd=ROOT, stdout=fo, stderr=fe,
                                text=True, preexec_fn=_default_sigint)
        hist = tmp_path / "run" / "history.jsonl"
        t0 = time.time()
        while not (hist.exists() and len(hist.read_text().splitlines()) >= 3):
            assert proc.poll() is None and time.time() - t0 < 120, (tmp_path / "err.txt").read_text()
            time.sleep(0.2)
        proc.send_signal(getattr(signal, sig))
        proc.wait(timeout=120)
    err = (tmp_path / "err.txt").read_text()
    assert proc.returncode == 130, err[-2000:]
    assert "resume with: lhd train --resume" in err
    ck = load_checkpoint(tmp_path / "run")
    assert ck.step >= 3


def test_fine_tuning_may_change_the_input_normalisation_only(tiny_run, tmp_path):
    cfg, run = tiny_run
    ft = replace(cfg, steps=1, init_from=str(run), validation_cases=0, augment="robust",
                 model=replace(cfg.model, input_norm="image"))
    train(ft, tmp_path / "ft", device="cpu", log=lambda *_: None)
    assert load_checkpoint(tmp_path / "ft").config.model.input_norm == "image"
    with pytest.raises(CheckpointError, match="model settings differ"):       # resuming is exact
        train(replace(ft, model=cfg.model), tmp_path / "ft", resume=True, device="cpu", log=lambda *_: None)


def test_fine_tuning_may_add_the_goal_context_branch_and_starts_from_the_same_function(tiny_run, tmp_path):
    cfg, run = tiny_run
    grown = replace(cfg, steps=1, init_from=str(run), validation_cases=0, model=replace(cfg.model, goal_context=8))
    model = ScoreNet(grown.model)
    load_weights(model, grown, run, "start from")
    base = load_checkpoint(run).model
    img = torch.rand(1, 3, 16, 16)
    with torch.no_grad():
        torch.testing.assert_close(model.encode(img).goal_keys, base.encode(img).goal_keys)
    train(grown, tmp_path / "ft", device="cpu", log=lambda *_: None)
    assert load_checkpoint(tmp_path / "ft").config.model.goal_context == 8
    with pytest.raises(CheckpointError, match="model settings differ"):        # never the other way round
        load_weights(ScoreNet(cfg.model), replace(cfg, init_from=str(tmp_path / "ft")), tmp_path / "ft", "start from")


def test_the_object_head_is_trained_on_every_icon_of_the_picture_turned_with_it(tiny_run, tmp_path):
    """With model.object_head the batch carries every object's icon (and halo), under the same one of
    the 8 symmetries as the picture, the loss has an object term, and fine-tuning may grow the head."""
    from lhd.scenes.geometry import symmetry
    from lhd.training.loop import grounding_loss, make_batchers, noise_levels, object_loss, object_mask
    cfg, run = tiny_run
    grown = replace(cfg, steps=2, init_from=str(run), validation_cases=0, model=replace(cfg.model, object_head=8),
                    augment="none")
    batcher, _ = make_batchers(grown, grown.data_dir, 0, False, lambda *_: None)
    d = batcher.data
    for seed in range(4):
        b = batcher(np.random.default_rng(seed), np.arange(4))
        for j in range(4):
            icons = b["icons"][j, 0].numpy() > 0
            assert icons.any()
            img = (b["image"][j].permute(1, 2, 0).numpy() * 255).round().astype(np.uint8)
            stored, stored_icons = d["image"][j], d["icons"][j] > 0
            none = np.zeros((0, *stored_icons.shape))
            turned = [symmetry(k, stored, stored_icons, none[..., None].repeat(2, -1), none) for k in range(8)]
            fits = [np.array_equal(im, img) and np.array_equal(ic, icons) for im, ic, _, _ in turned]
            assert any(fits)
    b = batcher(np.random.default_rng(0), np.arange(4))
    goal = goal_mask(b["weights"])
    target = object_mask(b["icons"], goal)
    assert (target >= goal).all() and (target >= b["icons"]).all()
    confident = torch.where(target > 0, 8.0, -8.0)
    assert object_loss(confident, target) < 0.01 < object_loss(-confident, target)
    model = ScoreNet(grown.model)
    load_weights(model, grown, run, "start from")
    parts = losses(model, b, noise_levels(grown, torch.device("cpu")), grown)
    assert "object" in parts and parts["object"] > 0 and "grounding" not in parts
    torch.testing.assert_close(parts["loss"], parts["field"] + grown.obstacle_weight * parts["obstacle"]
                               + grown.goal_weight * parts["goal"] + grown.object_weight * parts["object"])
    # grounding_alone_weight: the grounding before the gate has its own term; the gated one is unchanged
    with torch.no_grad():
        torch.nn.init.constant_(model.object_head[-1].bias, -4.0)  # a gate that vetoes: the two maps differ
        alone = losses(model, b, noise_levels(grown, torch.device("cpu")), replace(grown, grounding_alone_weight=0.5))
        gated = losses(model, b, noise_levels(grown, torch.device("cpu")), grown)
        raw = model.grounding(model.encode(b["image"]), b["pooled"])
    torch.testing.assert_close(alone["goal"], gated["goal"])
    torch.testing.assert_close(alone["grounding"], grounding_loss(raw, goal, b.get("lookalikes"), grown.lookalike_weight))
    assert abs(alone["grounding"] - alone["goal"]) > 1e-3
    torch.testing.assert_close(alone["loss"], gated["loss"] + grown.goal_weight * 0.5 * alone["grounding"])
    train(grown, tmp_path / "ft", device="cpu", log=lambda *_: None)
    assert load_checkpoint(tmp_path / "ft").config.model.object_head == 8
