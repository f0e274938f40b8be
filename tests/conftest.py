import functools
import os
import shutil
import tempfile

# One thread for torch and BLAS, here and in every subprocess a test starts (set before they load):
# with two threads on two cores, a second busy process makes every parallel region wait for a
# descheduled thread, and a 4 s test took over 2 minutes. One thread also fixes the float order of
# the network's reductions, so the reference plans replay to the bit on any core count.
for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ[_var] = "1"

# The tests never read or write the user's embedding cache (~/.cache/lhd): every run starts with an
# empty one, as a fresh machine (CI) does, so no result depends on what this machine encoded before.
os.environ["LHD_CACHE_DIR"] = _CACHE = tempfile.mkdtemp(prefix="lhd-test-cache-")

import pytest  # noqa: E402
import torch  # noqa: E402

from lhd.heat.oracle import OracleFieldProvider  # noqa: E402
from lhd.planning.interface import Task  # noqa: E402
from lhd.scenes.families import NUM_VARIANTS  # noqa: E402
from lhd.scenes.scene import benchmark_scene  # noqa: E402

torch.set_num_threads(1)


def pytest_sessionfinish(session, exitstatus):
    shutil.rmtree(_CACHE, ignore_errors=True)

BENCHMARK_FAMILIES = ("drop_region", "conveyor", "room", "shelf")


@functools.lru_cache(maxsize=None)
def apple_fields(family: str, variant: int):
    """(scene, ScoreFields) for 'go to the apple' on a benchmark variant (shared across tests)."""
    scene = benchmark_scene(family, variant)
    provider = OracleFieldProvider()
    return scene, provider.fields(scene, [Task(instruction="go to the apple")])


ALL_VARIANTS = [(f, v) for f in BENCHMARK_FAMILIES for v in range(NUM_VARIANTS)]


@pytest.fixture
def tmp_out(tmp_path):
    return tmp_path


def tiny_train_config(tmp_dir, **over):
    """A tiny, fast training config (32x32, 6 levels, a few layouts) for tests."""
    from dataclasses import replace
    from lhd.config import DataConfig, HeatConfig, ModelConfig, TrainConfig
    cfg = TrainConfig(model=ModelConfig(channels=(8, 16, 16), head_width=16, embed_dim=16, heads=2),
                      data=DataConfig(layouts=4, kinds_per_layout=1, resolution=32, validation_layouts=2,
                                      shard_size=2, workers=1),
                      heat=HeatConfig(num_levels=6), data_dir=str(tmp_dir / "data"), batch_size=2, steps=4,
                      checkpoint_every=2, validate_every=4, validation_cases=1, log_every=1, warmup_steps=2)
    return replace(cfg, **over)


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """(config, checkpoint dir) of a tiny model trained for 4 steps (shared by the tests)."""
    from lhd.training.loop import train
    d = tmp_path_factory.mktemp("tiny")
    cfg = tiny_train_config(d)
    train(cfg, d / "run", device="cpu", log=lambda *_: None)
    return cfg, d / "run"
