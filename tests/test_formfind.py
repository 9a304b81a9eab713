"""Form-finding: a true self-equilibrium, cables in tension, rods in compression, for N = 3..12."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tensegrity_bench.generator.formfind import ACTIVE, PASSIVE, ROD, form_find, prism_members, segment_distance
from tensegrity_bench.generator.spec import MAX_BARS, MIN_BARS, load_spec


@pytest.mark.parametrize("bars", range(MIN_BARS, MAX_BARS + 1))
def test_prism_is_a_super_stable_self_equilibrium(bars: int) -> None:
    spec = load_spec(overrides={"bars": bars})
    form = form_find(spec)
    assert form.residual < 1e-9 * spec.prestress
    assert form.fd_nullity == 4  # PSD force-density matrix of nullity d + 1: super-stable
    assert form.fd_min_eig > 0
    kinds = np.array([m.kind for m in form.members])
    assert np.all(form.forces[kinds != ROD] > 0), "every cable pulls"
    assert np.all(form.forces[kinds == ROD] < 0), "every rod is compressed"
    assert np.allclose(form.lengths[kinds == ROD], spec.rod_length)
    assert math.isclose(abs(form.twist), math.pi / 2 + math.pi / bars)
    assert np.allclose(form.nodes.mean(axis=0), 0, atol=1e-12)


def test_independent_equilibrium_check_by_summing_member_forces() -> None:
    form = form_find(load_spec(overrides={"bars": 5}))
    net = np.zeros_like(form.nodes)
    for m, f, length in zip(form.members, form.forces, form.lengths, strict=True):
        unit = (form.nodes[m.b] - form.nodes[m.a]) / length
        net[m.a] += f * unit  # tension pulls a toward b
        net[m.b] -= f * unit
    assert np.abs(net).max() < 1e-9


@pytest.mark.parametrize("bars", [3, 4, 7])
def test_topology_matches_design(bars: int) -> None:
    members = prism_members(bars)
    n2 = 2 * bars
    as_set = {(m.a, m.b, m.kind) for m in members}
    for i in range(bars):
        assert (2 * i, 2 * i + 1, ROD) in as_set
        assert tuple(sorted((2 * i, (2 * i + 3) % n2))) + (PASSIVE,) in as_set
        assert tuple(sorted((2 * i, (2 * i + 2) % n2))) + (ACTIVE,) in as_set
        assert tuple(sorted((2 * i + 1, (2 * i + 3) % n2))) + (ACTIVE,) in as_set
    assert len(members) == 4 * bars == len(as_set)


def test_three_bar_matches_the_authors_cable_sets() -> None:
    members = prism_members(3)
    active = {(m.a, m.b) for m in members if m.kind == ACTIVE}
    passive = {(m.a, m.b) for m in members if m.kind == PASSIVE}
    assert active == {(0, 2), (2, 4), (0, 4), (1, 3), (3, 5), (1, 5)}
    assert passive == {(0, 3), (2, 5), (1, 4)}


def test_segment_distance() -> None:
    o, x, y = np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    assert segment_distance(o, x, o + [0, 0, 2], x + [0, 0, 2]) == pytest.approx(2)
    assert segment_distance(o, x, y + [0.5, 0, 0], y + [0.5, 3, 0]) == pytest.approx(1)
    assert segment_distance(o, x, np.array([2.0, -1, 0]), np.array([2.0, 1, 0])) == pytest.approx(1)


@pytest.mark.slow
@pytest.mark.parametrize("bars", range(MIN_BARS, MAX_BARS + 1))
def test_every_bar_count_generates_with_the_family_defaults(bars: int) -> None:
    from tensegrity_bench.generator.build import generate

    spec = load_spec(overrides={"bars": bars})
    morph = generate(spec)
    assert morph.summary["resting_faces"] >= bars  # N quads or 2N triangles, by the twist
    assert morph.summary["equilibrium_residual_N"] < 1e-9
    assert morph.summary["slack_cables"] == 0  # every cable taut in the settled home pose
    low, high = morph.summary["home_passive_tension_N"]
    assert 0.5 * spec.prestress < low <= high < 1.5 * spec.prestress  # the prestress is held under gravity
