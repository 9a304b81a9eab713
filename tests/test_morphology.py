"""Generated MJCF: loads, is named as documented, and holds its prestressed rest pose under gravity."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from tensegrity_bench.generator import build
from tensegrity_bench.generator.build import (
    GenerationError,
    Morphology,
    SagWarning,
    cap_positions,
    generate,
    morphology_files,
)
from tensegrity_bench.generator.formfind import min_rod_clearance
from tensegrity_bench.generator.spec import load_spec

from .conftest import XEON_NUMERICS, morphology
from .test_cli import run_cli

ROOT = Path(__file__).resolve().parents[1]
HOLD_SECONDS = 5.0
SHAPE_TOLERANCE = 0.03  # relative change of any pairwise end-cap distance while held at home
CONTACT_SOFTNESS = 0.002  # m, penetration MuJoCo's soft contacts allow between touching geoms


def _load(morph: Morphology) -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_string(morph.xml)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    return model, data


def test_counts_and_names(morph: Morphology) -> None:
    n = morph.spec.bars
    model, _ = _load(morph)
    assert model.njnt == n and all(model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE for j in range(n))
    assert model.ntendon == 3 * n
    assert model.nu == 2 * n
    for i in range(n):
        assert model.body(f"rod_{i}").id > 0 and model.geom(f"rod_{i}").id >= 0
    for k in range(2 * n):
        assert model.site(f"cap_{k}").id >= 0 and model.geom(f"cap_{k}").id >= 0
    for name in ("home", *(f"rest_{k}" for k in range(len(morph.rest_qpos)))):
        assert model.key(name).id >= 0
    assert model.opt.timestep == pytest.approx(0.001)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert float(model.body_mass.sum()) == pytest.approx(4.0 * n)


def test_cables_only_pull(morph: Morphology) -> None:
    model, _ = _load(morph)
    for t in range(model.ntendon):
        low, high = model.tendon_lengthspring[t]
        if model.tendon_stiffness[t] > 0:
            assert low == 0 and high > 0, "passive cable needs a dead band below its rest length"
    for a in range(model.nu):
        assert model.actuator_forcelimited[a]
        assert model.actuator_forcerange[a][1] == 0, "an active cable must never push"
        assert model.actuator_ctrlrange[a].tolist() == pytest.approx([0.1, 0.8])


def test_holds_prestressed_rest_pose_under_gravity(morph: Morphology) -> None:
    model, data = _load(morph)
    n = morph.spec.bars
    home = cap_positions(model, data)
    rest_d = np.linalg.norm(home[:, None] - home[None], axis=-1)
    off = ~np.eye(2 * n, dtype=bool)
    passive = model.tendon_stiffness > 0
    steps = round(HOLD_SECONDS / model.opt.timestep)
    for _ in range(steps // 50):
        mujoco.mj_step(model, data, 50)
        assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
        caps = cap_positions(model, data)
        d = np.linalg.norm(caps[:, None] - caps[None], axis=-1)
        assert np.max(np.abs(d[off] - rest_d[off]) / rest_d[off]) < SHAPE_TOLERANCE
        assert np.all(data.ten_length[passive] > model.tendon_lengthspring[passive, 1]), "slack passive cable"
        assert np.all(data.actuator_force < 0), "slack active cable"
        assert caps[:, 2].min() > morph.spec.cap_radius - 0.01, "an end cap sank into the ground"
        assert min_rod_clearance(caps, n) > 2 * morph.spec.rod_radius - CONTACT_SOFTNESS, "rods interpenetrate"
    assert int(data.warning.number.sum()) == 0


def test_a_spec_that_sags_too_far_is_refused_and_one_near_it_warns(monkeypatch, capsys, tmp_path: Path) -> None:
    spec = load_spec()  # the 3-bar sags 1.9 % at home: limits below it stand in for a floppy robot
    with pytest.raises(GenerationError, match=r"sags 1\.9 % from its form-found shape under gravity \(limit 1 %\)"):
        generate(spec, sag_limit=0.01)
    monkeypatch.setattr(build, "SAG_WARN", 0.01)
    with pytest.warns(SagWarning, match=r"sags 1\.9 %"):
        generate(spec)
    assert run_cli(["generate", "--no-preview", "--out", str(tmp_path)], monkeypatch) == 0
    err = capsys.readouterr().err
    said = "the settled robot sags 1.9 % from its form-found shape under gravity"
    assert err == f"warning: prism3: {said} (warned above 1 %)\n"


def test_every_resting_pose_is_at_rest_on_the_ground() -> None:
    morph = morphology(3)
    model = mujoco.MjModel.from_xml_string(morph.xml)
    data = mujoco.MjData(model)
    for k in range(len(morph.rest_qpos)):
        mujoco.mj_resetDataKeyframe(model, data, model.key(f"rest_{k}").id)
        mujoco.mj_forward(model, data)
        before = cap_positions(model, data)
        mujoco.mj_step(model, data, 500)
        assert np.linalg.norm(cap_positions(model, data) - before, axis=1).max() < 0.01
        assert data.ncon >= 3


def test_graph_matches_mjcf(morph: Morphology) -> None:
    n = morph.spec.bars
    graph = morph.graph
    model, _ = _load(morph)
    assert graph["bars"] == n and len(graph["nodes"]) == 2 * n
    edges = graph["edges"]
    assert len(edges) == 8 * n
    kinds = [e["type"] for e in edges]
    assert kinds.count("rod") == 2 * n and kinds.count("passive") == 2 * n and kinds.count("active") == 4 * n
    directed = {(e["src"], e["dst"]) for e in edges}
    assert all((d, s) in directed for s, d in directed), "every member is two directed edges"
    assert graph["edge_index"] == [[e["src"] for e in edges], [e["dst"] for e in edges]]
    # Every active edge names an actuator that drives a tendon between the same two end caps.
    for e in edges:
        if e["type"] != "active":
            assert "actuator" not in e
            continue
        act = model.actuator(e["actuator"])
        tendon = act.trnid[0]
        adr = model.tendon_adr[tendon]
        sites = {model.site(int(model.wrap_objid[adr + w])).name for w in range(model.tendon_num[tendon])}
        if morph.spec.sites_on_axis:
            assert sites == {f"cap_{e['src']}", f"cap_{e['dst']}"}
        else:  # v1: each end on its own site of that cap, cap_{k}_to_{j}
            assert sites == {f"cap_{e['src']}_to_{e['dst']}", f"cap_{e['dst']}_to_{e['src']}"}
    assert graph["actuators"] == [model.actuator(a).name for a in range(model.nu)]
    assert [edges[i]["actuator"] for i in graph["active_edges"]] == graph["actuators"]


def test_generation_is_deterministic() -> None:
    from tensegrity_bench.generator.build import generate
    from tensegrity_bench.generator.spec import load_spec

    again = generate(load_spec(overrides={"bars": 3}))
    assert again.xml == morphology(3).xml
    assert again.graph == morphology(3).graph


@pytest.mark.parametrize("physics", ["v1", "v0"])
@pytest.mark.parametrize("bars", [3, 4, 5])
def test_committed_morphologies_match_the_generator(bars: int, physics: str) -> None:
    folder = ROOT / "morphologies" / ("" if physics == "v1" else physics)
    files = morphology_files(morphology(bars, physics), preview=False)
    for name, data in files.items():
        committed = folder / name
        if XEON_NUMERICS or not name.endswith(".xml"):
            assert committed.read_bytes() == data, f"{committed} is stale: run `make morphologies`"
        else:  # the other numerics class (conftest.XEON_NUMERICS) settles the keyframes to other last digits
            _assert_same_but_keyframes(committed.read_text(), data.decode(), committed)
    assert (folder / f"prism{bars}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    json.loads((folder / f"prism{bars}.graph.json").read_text())


NUMBER = re.compile(r"-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")
KEYFRAME_TOLERANCE = 0.05  # settled poses (m, quaternion units): 0.0165 the largest gap seen (v0 prism5)


def _assert_same_but_keyframes(committed: str, generated: str, path: Path) -> None:
    """Every line equal, except `<key>` lines: same text around numbers within KEYFRAME_TOLERANCE."""
    old, new = committed.splitlines(), generated.splitlines()
    assert len(old) == len(new), f"{path} is stale: run `make morphologies`"
    for a, b in zip(old, new, strict=True):
        if a == b:
            continue
        assert a.lstrip().startswith("<key "), f"{path} is stale outside its keyframes: {b.strip()[:60]}"
        assert NUMBER.split(a) == NUMBER.split(b), f"{path}: a keyframe changed shape: {b.strip()[:60]}"
        gap = np.abs(np.array(NUMBER.findall(a), float) - np.array(NUMBER.findall(b), float)).max()
        assert gap <= KEYFRAME_TOLERANCE, f"{path}: a keyframe moved by {gap:.3g}: {b.strip()[:60]}"


def test_v1_cable_sites_sit_on_the_cap_surface_facing_the_other_end() -> None:
    """docs/versions.md row 2: 0.0675 m off the rod axis, 0.668 m from the rod centre."""
    morph = morphology(3)
    model, data = _load(morph)
    for s in range(model.nsite):
        name = model.site(s).name
        if "_to_" not in name:
            continue
        cap, other = (int(x) for x in name.removeprefix("cap_").split("_to_"))
        local = model.site_pos[s]
        assert math.hypot(local[0], local[1]) == pytest.approx(0.0675, abs=1e-6)
        assert abs(local[2]) == pytest.approx(0.668, abs=1e-6)
        # At the settled pose the site lies on the side of the axis that faces the other end.
        rod = model.site_bodyid[s]
        axis = data.xmat[rod].reshape(3, 3)[:, 2]
        radial = data.site_xpos[s] - data.xpos[rod] - (data.site_xpos[s] - data.xpos[rod]) @ axis * axis
        toward = data.site_xpos[model.site(f"cap_{other}").id] - data.site_xpos[model.site(f"cap_{cap}").id]
        assert radial @ (toward - toward @ axis * axis) > 0
    assert model.nuser_actuator == 2 and np.allclose(model.actuator_user[:, :2], [0.17, 4.0])
    v0, _ = _load(morphology(3, "v0"))
    assert v0.nuser_actuator == 0 and not any("_to_" in v0.site(s).name for s in range(v0.nsite))


def test_a_generated_file_pair_loads_as_an_env_and_names_its_digest(tmp_path: Path) -> None:
    import gymnasium as gym

    from tensegrity_bench.generator.cache import MorphologyError, load_morphology, load_morphology_file

    for name, data in morphology_files(morphology(4), preview=False).items():
        (tmp_path / name).write_bytes(data)
    env = gym.make("tbench/Tracking-v1", morphology=tmp_path / "prism4.xml").unwrapped
    assert env.bars == 4 and env.morphology.source == str(tmp_path / "prism4.xml")
    if XEON_NUMERICS:  # elsewhere the generated keyframes differ in their last digits (conftest)
        assert env.morphology.digest == load_morphology(4).digest  # the same model as bars=4 loads
    assert load_morphology(4).source == "morphologies/prism4.xml"  # the committed files
    with pytest.raises(ValueError, match="bars=3 but morphology"):
        gym.make("tbench/Tracking-v1", bars=3, morphology=tmp_path / "prism4.xml")
    (tmp_path / "prism4.graph.json").write_text("{not json")
    with pytest.raises(MorphologyError, match="not valid JSON"):
        load_morphology_file(tmp_path / "prism4.xml")
    (tmp_path / "prism4.graph.json").unlink()
    with pytest.raises(MorphologyError, match=r"no prism4\.graph\.json beside it"):
        load_morphology_file(tmp_path / "prism4.xml")
    old = json.loads(morphology_files(morphology(4), preview=False)["prism4.graph.json"])
    del old["spec"]
    (tmp_path / "old.xml").write_text(morphology(4).xml)
    (tmp_path / "old.graph.json").write_text(json.dumps(old))
    with pytest.raises(MorphologyError, match="no spec in the graph"):
        load_morphology_file(tmp_path / "old.xml")


@pytest.mark.parametrize("bars", [3, 5])
def test_generate_mesh_writes_a_gltf_scene_trimesh_opens(bars: int, tmp_path: Path, monkeypatch) -> None:
    import trimesh

    from .test_cli import run_cli

    assert (
        run_cli(["generate", "--bars", str(bars), "--mesh", "--no-preview", "--out", str(tmp_path)], monkeypatch) == 0
    )
    scene = trimesh.load(tmp_path / f"prism{bars}.glb")
    model = mujoco.MjModel.from_xml_path(str(tmp_path / f"prism{bars}.xml"))
    names = set(scene.geometry)
    assert {f"rod_{i}" for i in range(bars)} <= names and {f"cap_{k}" for k in range(2 * bars)} <= names
    assert {n.rsplit("_", 1)[0] for n in names if n.startswith("cable_")} == {
        model.tendon(t).name for t in range(model.ntendon)
    }
    low, high = scene.bounds
    assert low[2] > -1e-3 and 0.3 < high[2] < 1.5  # on the ground, about a rod long
    assert all(g.is_watertight for n, g in scene.geometry.items() if n.startswith(("rod_", "cap_")))


def test_the_old_import_path_is_the_same_loader() -> None:
    import tensegrity_bench.generator.cache as new
    import tensegrity_bench.morphology as old

    assert old.load_morphology is new.load_morphology and old.MorphologyError is new.MorphologyError
    assert set(old.__all__) <= set(dir(new))


def test_mirror_builds_the_same_prism_with_the_other_handedness(tmp_path: Path, monkeypatch) -> None:
    import gymnasium as gym

    plain = morphology(3)
    mirror = generate(load_spec(overrides={"bars": 3}), mirror=True)
    np.testing.assert_array_equal(mirror.form.nodes, plain.form.nodes * [1.0, -1.0, 1.0])
    np.testing.assert_array_equal(mirror.form.force_density, plain.form.force_density)
    assert mirror.form.twist == -plain.form.twist
    caps = {}
    for name, morph in (("plain", plain), ("mirror", mirror)):
        model, data = _load(morph)
        caps[name] = cap_positions(model, data)
    dist = {k: np.linalg.norm(c[:, None] - c[None], axis=-1) for k, c in caps.items()}
    np.testing.assert_allclose(dist["mirror"], dist["plain"], atol=1e-3)  # the same settled shape ...

    def handedness(c: np.ndarray) -> float:  # sign of the volume spanned by caps 1-3 seen from cap 0
        return float(np.sign(np.linalg.det(c[1:4] - c[0])))

    assert handedness(caps["mirror"]) == -handedness(caps["plain"]) != 0  # ... as its mirror image
    assert mirror.graph["mirror"] is True and "mirror" not in plain.graph
    assert {k: v for k, v in mirror.graph.items() if k not in ("mirror", "nodes")} == {
        k: v for k, v in plain.graph.items() if k != "nodes"
    }
    assert run_cli(["generate", "--bars", "3", "--mirror", "--no-preview", "--out", str(tmp_path)], monkeypatch) == 0
    from tensegrity_bench.generator.cache import load_morphology

    env = gym.make("tbench/TurnCCW-v1", morphology=tmp_path / "prism3.xml").unwrapped
    assert env.morphology.graph["mirror"] is True and env.morphology.digest != load_morphology(3).digest
