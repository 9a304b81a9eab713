"""Shared fixtures: generated morphologies are cached per bar count for the whole session."""

from __future__ import annotations

import functools
import os
import tempfile

import pytest

from tensegrity_bench.generator.build import Morphology, generate
from tensegrity_bench.generator.spec import load_spec

# Third-party notices the tests cause on purpose, by message. Applied as marks, which outrank the
# command line, so `pytest -W error::DeprecationWarning` fails on every other deprecation.
EXPECTED_WARNINGS = (
    # Gymnasium, whenever an older id is made: the tests make the v0 ids on purpose.
    "ignore:.*is out of date. You should consider upgrading to version:DeprecationWarning",
)


# Which of the two numerics classes seen so far this machine is in. The committed models' settled
# poses and the recorded episodes that tests compare bit for bit were made on Intel Xeons with AMX,
# where numpy finds its AVX512_SPR target; elsewhere the same code on the same inputs differs in the
# last bits, which a settling simulation or a 200-step episode amplifies. The other class, seen on a
# 2-core AMD EPYC with AVX2 only (2026-12-20: the pre-v1 code and this one agree there bit for bit,
# and both differ from the Xeon recordings) and on a 2-core AMD EPYC with AVX-512 but no AVX512_SPR
# (2026-12-21: bit for bit the AVX2 recordings, so AVX-512 alone does not decide the class).
# Reproducibility is bit-exact within a class only.
try:
    from numpy._core._multiarray_umath import __cpu_features__ as CPU_FEATURES
except ImportError:  # numpy < 2 names the module numpy.core
    from numpy.core._multiarray_umath import __cpu_features__ as CPU_FEATURES
XEON_NUMERICS = bool(CPU_FEATURES.get("AVX512_SPR"))


def pytest_configure(config: pytest.Config) -> None:
    """A fresh morphology cache per test session (subprocesses inherit it): no test reads a user's."""
    os.environ["TBENCH_CACHE"] = tempfile.mkdtemp(prefix="tbench-cache-")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        for expected in EXPECTED_WARNINGS:
            item.add_marker(pytest.mark.filterwarnings(expected))


@functools.cache
def morphology(bars: int, physics: str = "v1") -> Morphology:
    """The default-family morphology with ``bars`` rods (generated once per test session)."""
    return generate(load_spec(overrides={"bars": bars}, physics=physics))


@pytest.fixture(
    params=[(3, "v1"), (4, "v1"), (5, "v1"), (8, "v1"), (3, "v0"), (8, "v0")], ids=lambda p: f"prism{p[0]}-{p[1]}"
)
def morph(request: pytest.FixtureRequest) -> Morphology:
    return morphology(*request.param)
