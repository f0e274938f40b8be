"""lhd.device.resolve_device: the `--device` choice of the command line and of training."""
import pytest
import torch

from lhd.device import resolve_device


def test_auto_takes_cuda_when_there_is_one_else_the_cpu(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto") == torch.device("cpu")
    assert resolve_device("cpu") == torch.device("cpu")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert resolve_device("auto") == torch.device("cuda")
    assert resolve_device("cuda") == torch.device("cuda")


def test_cuda_without_a_gpu_and_unknown_names_say_what_to_choose(monkeypatch):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(ValueError, match="--device cuda: no CUDA device is available here"):
        resolve_device("cuda")
    for name in ("tpu", "CPU", ""):
        with pytest.raises(ValueError, match=f"unknown device {name!r}; choose auto, cpu or cuda"):
            resolve_device(name)
