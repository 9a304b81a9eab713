"""Shared fixtures: generated morphologies are cached per bar count for the whole session."""

from __future__ import annotations

import functools

import pytest

from tensegrity_bench.generator.build import Morphology, generate
from tensegrity_bench.generator.spec import load_spec


@functools.cache
def morphology(bars: int) -> Morphology:
    """The default-family morphology with ``bars`` rods (generated once per test session)."""
    return generate(load_spec(overrides={"bars": bars}))


@pytest.fixture(params=[3, 4, 5, 8], ids=lambda n: f"prism{n}")
def morph(request: pytest.FixtureRequest) -> Morphology:
    return morphology(request.param)
