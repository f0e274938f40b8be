import json
import shutil

import pytest
import torch

from lhd.model.checkpoint import CheckpointError, load_checkpoint, save_checkpoint


def test_round_trip_weights_config_and_optimizer(tiny_run, tmp_path):
    cfg, run = tiny_run
    ck = load_checkpoint(run)
    model = ck.model
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3)
    model(torch.rand(1, 3, 32, 32), torch.randn(1, 4, 384), torch.ones(1, 4, dtype=torch.bool), torch.randn(1, 384),
          torch.tensor([0.1]))[0].sum().backward()
    opt.step()
    save_checkpoint(tmp_path / "c", model, cfg, 7, opt, {"val_cosine": 0.5})
    back = load_checkpoint(tmp_path / "c")
    assert back.step == 7 and back.config == cfg and back.metrics == {"val_cosine": 0.5}
    for k, v in model.state_dict().items():
        torch.testing.assert_close(back.model.state_dict()[k], v)
    from lhd.model.checkpoint import load_optimizer_state
    opt2 = torch.optim.AdamW(back.model.parameters(), lr=1e-3)
    load_optimizer_state(tmp_path / "c", opt2)
    s1, s2 = opt.state_dict()["state"], opt2.state_dict()["state"]
    assert set(s1) == set(s2)
    torch.testing.assert_close(s1[0]["exp_avg"], s2[0]["exp_avg"])
    assert b"pickle" not in (tmp_path / "c" / "model.safetensors").read_bytes()[:200]


def test_missing_truncated_and_mismatched_checkpoints(tiny_run, tmp_path):
    cfg, run = tiny_run
    with pytest.raises(CheckpointError, match="no checkpoint directory"):
        load_checkpoint(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(CheckpointError, match="config.json missing"):
        load_checkpoint(tmp_path / "empty")
    bad = tmp_path / "trunc"
    shutil.copytree(run, bad)
    data = (bad / "model.safetensors").read_bytes()
    (bad / "model.safetensors").write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        load_checkpoint(bad)
    (bad / "model.safetensors").unlink()
    with pytest.raises(CheckpointError, match="missing"):
        load_checkpoint(bad)
    # weights of another architecture under this config
    other = tmp_path / "other"
    shutil.copytree(run, other)
    meta = json.loads((other / "config.json").read_text())
    meta["train"]["model"]["channels"] = [8, 16, 24]
    (other / "config.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="do not match the model"):
        load_checkpoint(other)
    meta["format"] = "something-else"
    (other / "config.json").write_text(json.dumps(meta))
    with pytest.raises(CheckpointError, match="not an lhd checkpoint"):
        load_checkpoint(other)
    (other / "config.json").write_text("{not json")
    with pytest.raises(CheckpointError, match="unreadable"):
        load_checkpoint(other)
