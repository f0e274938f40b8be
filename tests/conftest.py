import functools

import pytest

from lhd.planning.fields import OracleFieldProvider
from lhd.planning.interface import Task
from lhd.scenes.families import NUM_VARIANTS
from lhd.scenes.scene import benchmark_scene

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
