"""Generate one morphology: form-find, place on every resting face, settle under gravity, emit files.

``generate(spec)`` returns the MJCF text, the graph dict and a summary; ``write_morphology`` writes
them (plus a preview PNG) atomically: either every file of the morphology lands or none does.
"""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from tensegrity_bench._mujoco import mujoco
from tensegrity_bench.atomic import atomic_path
from tensegrity_bench.generator.formfind import (
    ACTIVE,
    PASSIVE,
    FormFound,
    form_find,
    min_rod_clearance,
    mirrored,
    nominal_setpoints,
    passive_rest_lengths,
)
from tensegrity_bench.generator.graph import build_graph
from tensegrity_bench.generator.mjcf import build_mjcf
from tensegrity_bench.generator.pose import place_on_face, resting_faces, rod_frames, rotation_to_quat
from tensegrity_bench.generator.spec import PrismSpec, SpecError

SETTLED_DRIFT = 1e-2  # m, largest end-cap drift over DRIFT_WINDOW accepted as "at rest" after settling
DRIFT_WINDOW = 1.0  # s
RELAX_CHUNK = 5  # physics steps between kinetic-energy checks while settling
QPOS_DECIMALS = 6  # keyframe qpos precision in the MJCF, also applied before it is stored
# Gravity sag: the largest relative change of an end-cap distance from the form-found shape to the
# settled home pose. The committed v1 models sag 1.9-23 %, v0's 8-12 bars 31-42 %.
SAG_WARN = 0.3  # above: SagWarning with the figure
SAG_LIMIT = 0.5  # above: GenerationError (the robot on the floor is no longer the prism that was form-found)


class GenerationError(RuntimeError):
    """The spec form-finds, but the simulated robot does not hold its shape (one-line message)."""


class SagWarning(UserWarning):
    """The settled robot sags more than SAG_WARN under gravity, but less than SAG_LIMIT."""


@dataclass
class Morphology:
    """Everything generated for one spec."""

    spec: PrismSpec
    form: FormFound
    xml: str
    graph: dict[str, Any]
    rest_qpos: list[np.ndarray]
    summary: dict[str, Any] = field(default_factory=dict)

    @property
    def name(self) -> str:
        """File stem, e.g. ``prism3``."""
        return f"prism{self.spec.bars}"


def cap_positions(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """(2N, 3) world positions of the end-cap sites ``cap_0 .. cap_{2N-1}``."""
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"cap_{k}") for k in range(2 * (model.nbody - 1))]
    return data.site_xpos[ids].copy()


def _settle(model: mujoco.MjModel, qpos: np.ndarray, setpoints: np.ndarray, seconds: float) -> tuple[np.ndarray, float]:
    """Settle a placement under gravity at nominal commands; returns (qpos, end-cap drift in m).

    Dynamic relaxation with kinetic damping (Barnes 1999, the standard way to form-find
    tensegrities): the model runs as written, and whenever its kinetic energy passes a peak every
    velocity is zeroed. That drains the energy of modes no cable damper reaches (prestress-stiffened
    mechanisms change no cable length to first order). The drift is then how far any end cap moves
    in DRIFT_WINDOW seconds of free motion (measured on the caps, since a rod's spin about its own
    axis moves nothing).
    """
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    data.act[:] = setpoints
    data.ctrl[:] = setpoints
    momentum = np.zeros(model.nv)
    previous = 0.0
    for _ in range(max(1, round(seconds / (RELAX_CHUNK * model.opt.timestep)))):
        mujoco.mj_step(model, data, RELAX_CHUNK)
        mujoco.mj_mulM(model, data, momentum, data.qvel)
        energy = 0.5 * float(momentum @ data.qvel)
        if energy < previous:
            data.qvel[:] = 0.0
            energy = 0.0
        previous = energy
    data.qvel[:] = 0.0
    mujoco.mj_forward(model, data)
    if not np.all(np.isfinite(data.qpos)):
        raise GenerationError("the robot blew up while settling (non-finite state); raise prestress or lower timestep")
    settled = data.qpos.copy()
    before = cap_positions(model, data)
    mujoco.mj_step(model, data, round(DRIFT_WINDOW / model.opt.timestep))
    drift = float(np.linalg.norm(cap_positions(model, data) - before, axis=1).max())
    return settled, drift


def _frames_like(
    placed: np.ndarray, reference: np.ndarray, reference_quat: np.ndarray, spec: PrismSpec
) -> tuple[np.ndarray, np.ndarray]:
    """Rod frames of a placement: the reference placement's frames moved by the same rigid motion.

    Off-axis cable sites are fixed in each rod's frame, so the frame's spin about the rod axis must
    follow the placement. Cables on the axis (v0) leave the spin free: those keep the smallest
    rotation of :func:`rod_frames`, as v0 models always had.
    """
    pos, quat = rod_frames(placed, spec.bars)
    if spec.sites_on_axis:
        return pos, quat
    a, b = reference - reference.mean(axis=0), placed - placed.mean(axis=0)
    u, _, vt = np.linalg.svd(b.T @ a)  # Kabsch: the rotation taking reference onto placed
    turn = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
    for i in range(spec.bars):
        rot = np.empty(9)
        mujoco.mju_quat2Mat(rot, reference_quat[i])
        quat[i] = rotation_to_quat(turn @ rot.reshape(3, 3))
    return pos, quat


def generate(spec: PrismSpec, sag_limit: float = SAG_LIMIT, mirror: bool = False) -> Morphology:
    """Form-find ``spec``, settle it on each resting face and build its MJCF and graph.

    ``mirror`` builds the mirror image of the form-found prism (the other handedness,
    :func:`~tensegrity_bench.generator.formfind.mirrored`); its graph JSON says ``"mirror": true``.

    Warns:
        SagWarning: gravity deforms the settled robot by more than SAG_WARN (the figure is in the message).

    Raises:
        SpecError: the spec has no valid rest shape (rods too short, rods touching, ...).
        GenerationError: the simulated shape does not settle, or sags more than ``sag_limit``.
    """
    form = mirrored(form_find(spec)) if mirror else form_find(spec)
    clearance = min_rod_clearance(form.nodes, spec.bars)
    if clearance <= 2 * spec.rod_radius:
        raise SpecError(
            f"rods touch in the rest shape (axis gap {clearance:.4f} m <= 2 x rod_radius); lower rod_radius"
        )
    rest = passive_rest_lengths(spec, form)[[m.kind == PASSIVE for m in form.members]]
    if rest.min() <= 0:
        stretch = spec.prestress / spec.passive_stiffness
        raise SpecError(
            f"prestress / passive_stiffness = {stretch:.3f} m stretches the cross cables past their own length "
            f"(rest length {rest.min():.3f} m <= 0); lower prestress or raise passive_stiffness"
        )
    setpoints = nominal_setpoints(spec, form)
    if not np.all((setpoints > spec.active_length_min) & (setpoints < spec.active_length_max)):
        raise SpecError(
            f"nominal active lengths {np.round(setpoints, 4).tolist()} m fall outside "
            f"[{spec.active_length_min}, {spec.active_length_max}]; change active_rest_length or the range"
        )
    active_tension = float(form.forces[[m.kind == ACTIVE for m in form.members]].max())
    if active_tension >= spec.servo_force_max:
        raise SpecError(f"ring tension {active_tension:.1f} N exceeds servo_force_max {spec.servo_force_max} N")

    faces = resting_faces(form.nodes)
    placements = [place_on_face(form.nodes, normal, spec.cap_radius) for normal in faces]
    pos0, quat0 = rod_frames(placements[0], spec.bars)
    model = mujoco.MjModel.from_xml_string(build_mjcf(spec, form, pos0, quat0))

    rest_qpos: list[np.ndarray] = []
    worst_drift = 0.0
    for placed in placements:
        pos, quat = _frames_like(placed, placements[0], quat0, spec)
        qpos = np.concatenate([np.concatenate([p, q]) for p, q in zip(pos, quat, strict=True)])
        settled, drift = _settle(model, qpos, setpoints, spec.settle_time)
        worst_drift = max(worst_drift, drift)
        rest_qpos.append(np.round(settled, QPOS_DECIMALS))
    if worst_drift > SETTLED_DRIFT:
        raise GenerationError(
            f"the settled robot still moves (an end cap drifts {worst_drift * 1000:.1f} mm in {DRIFT_WINDOW} s, "
            f"limit {SETTLED_DRIFT * 1000:.0f} mm); raise settle_time or prestress"
        )

    keyframes = [("home", rest_qpos[0])] + [(f"rest_{k}", q) for k, q in enumerate(rest_qpos)]
    xml = build_mjcf(spec, form, pos0, quat0, keyframes)
    graph = build_graph(spec, form)
    if mirror:  # only then: the default graph JSON, and so every committed digest, stays as it was
        graph["mirror"] = True
    morph = Morphology(spec, form, xml, graph, rest_qpos)
    morph.summary = _summary(morph, clearance)
    if morph.summary["slack_cables"]:
        raise GenerationError(
            f"{morph.summary['slack_cables']} cable(s) slack in the settled home pose; raise prestress"
        )
    sag = morph.summary["home_shape_error"]
    said = f"the settled robot sags {100 * sag:.1f} % from its form-found shape under gravity"
    if sag > sag_limit:
        raise GenerationError(f"{said} (limit {100 * sag_limit:.0f} %); raise prestress or passive_stiffness")
    if sag > SAG_WARN:  # (at most sag_limit here)
        warnings.warn(f"{said} (warned above {100 * SAG_WARN:.0f} %)", SagWarning, stacklevel=2)
    return morph


def _summary(morph: Morphology, clearance: float) -> dict[str, Any]:
    spec, form = morph.spec, morph.form
    model = mujoco.MjModel.from_xml_string(morph.xml)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, 0)
    mujoco.mj_forward(model, data)
    caps = cap_positions(model, data)
    rest_d = np.linalg.norm(form.nodes[:, None] - form.nodes[None], axis=-1)
    home_d = np.linalg.norm(caps[:, None] - caps[None], axis=-1)
    off = ~np.eye(len(caps), dtype=bool)
    kinds = np.array([m.kind for m in form.members])
    passive = model.tendon_stiffness > 0
    stretch = data.ten_length[passive] - model.tendon_lengthspring[passive, 1]
    held = model.tendon_stiffness[passive] * np.maximum(stretch, 0.0)  # N, pull of each cross cable at home
    return {
        "bars": spec.bars,
        "nodes": 2 * spec.bars,
        "rods": int(np.sum(kinds == "rod")),
        "active_cables": int(np.sum(kinds == ACTIVE)),
        "passive_cables": int(np.sum(kinds == PASSIVE)),
        "directed_edges": len(morph.graph["edges"]),
        "mass_kg": float(model.body_mass.sum()),
        "passive_tension_N": float(form.forces[kinds == PASSIVE].mean()),
        "active_tension_N": float(form.forces[kinds == ACTIVE].mean()),
        "rod_compression_N": float(-form.forces[kinds == "rod"].mean()),
        "equilibrium_residual_N": form.residual,
        "force_density_nullity": form.fd_nullity,
        "resting_faces": len(morph.rest_qpos),
        "rod_clearance_m": clearance,
        "home_shape_error": float(np.max(np.abs(home_d[off] - rest_d[off]) / rest_d[off])),
        "home_passive_tension_N": (float(held.min()), float(held.max())),
        "slack_cables": int(np.sum(stretch <= 0) + np.sum(data.actuator_force >= 0)),
    }


def morphology_files(morph: Morphology, preview: bool = True, mesh: bool = False) -> dict[str, bytes]:
    """File name -> bytes: ``prismN.xml``, ``prismN.graph.json``, the PNG preview and (``mesh``) ``prismN.glb``."""
    files = {
        f"{morph.name}.xml": morph.xml.encode(),
        f"{morph.name}.graph.json": (json.dumps(morph.graph, indent=1) + "\n").encode(),
    }
    if preview:
        from tensegrity_bench.generator.preview import preview_png

        files[f"{morph.name}.png"] = preview_png(morph)
    if mesh:
        from tensegrity_bench.generator.mesh import mesh_glb

        files[f"{morph.name}.glb"] = mesh_glb(morph)
    return files


def write_morphology(morph: Morphology, out_dir: Path, preview: bool = True, mesh: bool = False) -> list[Path]:
    """Write the morphology's files into ``out_dir`` (created if needed); returns their paths.

    Every file is rendered in memory first and each lands by an atomic rename, so a failure leaves
    no half-written file behind.
    """
    files = morphology_files(morph, preview, mesh)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, data in files.items():
        with atomic_path(out_dir / name) as tmp:
            tmp.write_bytes(data)
        paths.append(out_dir / name)
    return paths
