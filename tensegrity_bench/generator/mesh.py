"""A triangle mesh of a morphology's home pose (trimesh): rods, end caps and cables, as a glTF scene.

``tbench generate --mesh`` writes it as ``prismN.glb`` beside the MJCF, for a glTF viewer or a CAD
check. Rods are capsules of the spec's rod radius between their end caps, caps spheres of the cap
radius, and every cable a thin cylinder along its tendon path (cap-surface sites in v1); colours as
in the PNG preview (rods orange, active cables red, passive cables blue). Geometry is in metres,
z up, at the settled ``home`` keyframe.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from tensegrity_bench._mujoco import mujoco

if TYPE_CHECKING:
    from tensegrity_bench.generator.build import Morphology

CABLE_RADIUS = 0.004  # m, drawn only
COLORS = {
    "rod": (199, 122, 30, 255),
    "cap": (40, 40, 40, 255),
    "active": (214, 32, 32, 255),
    "passive": (32, 80, 214, 255),
}


def _segment(trimesh: Any, a: np.ndarray, b: np.ndarray, radius: float, capsule: bool) -> Any:
    """A cylinder (or capsule) of ``radius`` from ``a`` to ``b``."""
    length = float(np.linalg.norm(b - a))
    shape = (
        trimesh.creation.capsule(height=length, radius=radius, count=[12, 12])
        if capsule
        else trimesh.creation.cylinder(radius=radius, height=length, sections=12)
    )
    # both are centred on the origin along z (the capsule's hemispheres extend past the ends)
    direction = (b - a) / length
    transform = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], direction)
    transform[:3, 3] = (a + b) / 2
    shape.apply_transform(transform)
    return shape


def mesh_scene(morph: Morphology) -> Any:
    """The home pose as a ``trimesh.Scene`` with one named node per rod, cap and cable."""
    import trimesh

    from tensegrity_bench.generator.build import cap_positions

    model = mujoco.MjModel.from_xml_string(morph.xml)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
    mujoco.mj_forward(model, data)
    caps = cap_positions(model, data)
    spec = morph.spec
    scene = trimesh.Scene()

    def add(name: str, shape: Any, color: tuple[int, int, int, int]) -> None:
        shape.visual.face_colors = color
        scene.add_geometry(shape, node_name=name, geom_name=name)

    for i in range(spec.bars):
        add(f"rod_{i}", _segment(trimesh, caps[2 * i], caps[2 * i + 1], spec.rod_radius, capsule=True), COLORS["rod"])
    for k, p in enumerate(caps):
        sphere = trimesh.creation.icosphere(subdivisions=2, radius=spec.cap_radius)
        sphere.apply_translation(p)
        add(f"cap_{k}", sphere, COLORS["cap"])
    actuated = {int(model.actuator_trnid[a, 0]) for a in range(model.nu)}
    for t in range(model.ntendon):
        adr, num = int(data.ten_wrapadr[t]), int(data.ten_wrapnum[t])
        points = data.wrap_xpos.reshape(-1, 3)[adr : adr + num]  # one 3-vector per wrap point
        kind = "active" if t in actuated else "passive"
        for j in range(len(points) - 1):
            if np.linalg.norm(points[j + 1] - points[j]) < 1e-9:  # a wrap marker, not a segment
                continue
            add(
                f"{model.tendon(t).name}_{j}",
                _segment(trimesh, points[j], points[j + 1], CABLE_RADIUS, False),
                COLORS[kind],
            )
    return scene


def mesh_glb(morph: Morphology) -> bytes:
    """The scene of :func:`mesh_scene` as binary glTF (``.glb``) bytes."""
    return bytes(mesh_scene(morph).export(file_type="glb"))
