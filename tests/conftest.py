"""Shared fixtures: generated morphologies are cached per bar count for the whole session."""

from __future__ import annotations

import functools
import os
import tempfile

import pytest

from tensegrity_bench.generator.build import Morphology, generate
from tensegrity_bench.generator.spec import load_spec


def pytest_configure(config: pytest.Config) -> None:
    """A fresh morphology cache per test session (subprocesses inherit it): no test reads a user's."""
    os.environ["TBENCH_CACHE"] = tempfile.mkdtemp(prefix="tbench-cache-")


@functools.cache
def morphology(bars: int, physics: str = "v1") -> Morphology:
    """The default-family morphology with ``bars`` rods (generated once per test session)."""
    return generate(load_spec(overrides={"bars": bars}, physics=physics))


@pytest.fixture(
    params=[(3, "v1"), (4, "v1"), (5, "v1"), (8, "v1"), (3, "v0"), (8, "v0")], ids=lambda p: f"prism{p[0]}-{p[1]}"
)
def morph(request: pytest.FixtureRequest) -> Morphology:
    return morphology(*request.param)
