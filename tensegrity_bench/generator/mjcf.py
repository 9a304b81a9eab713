"""MJCF writer: a self-contained, deterministic MuJoCo scene (ground + robot) for a form-found prism.

Names are fixed so that tasks, tests and the hardware twin can rely on them: bodies and capsules
``rod_{i}``, end-cap spheres and sites ``cap_{k}``, motor housings ``housing_{k}``, tendons
``cable_{a}_{b}``, actuators ``motor_{a}_{b}`` and end-cap velocity sensors ``cap_{k}_vel``.
Cables only pull:

* passive cross cable: spatial tendon with ``springlength="0 L0"``, a dead band below the rest length
  L0, so the spring pulls when stretched and is silent when slack;
* active ring cable: a length servo (``general`` actuator on the tendon) whose force range is
  ``[-Fmax, 0]``: it can pull the cable shorter but never push, with a first-order filter on the
  length command (the paper's low-pass filtered actions).
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence

import numpy as np

from tensegrity_bench._mujoco import mujoco
from tensegrity_bench.generator.formfind import (
    ACTIVE,
    PASSIVE,
    FormFound,
    cable_site,
    nominal_setpoints,
    passive_rest_lengths,
)
from tensegrity_bench.generator.spec import PrismSpec

HOUSING_RADIUS = 0.045  # m, motor housing cylinder radius (visual and inertia only)
HOUSING_HALF_HEIGHT = 0.04  # m
ROD_RGBA = "0.85 0.55 0.2 1"
CAP_RGBA = "0.15 0.15 0.15 1"
ACTIVE_RGBA = "0.9 0.15 0.15 1"
PASSIVE_RGBA = "0.15 0.35 0.9 1"


def num(x: float) -> str:
    """Format a float with at most 6 decimals, no trailing zeros, never ``-0``."""
    text = f"{float(x):.6f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def nums(xs: Sequence[float] | np.ndarray) -> str:
    """Space-separated :func:`num` of each value."""
    return " ".join(num(x) for x in np.asarray(xs, dtype=float).ravel())


def _sub(parent: ET.Element, tag: str, **attrs: str) -> ET.Element:
    return ET.SubElement(parent, tag, {k.rstrip("_"): v for k, v in attrs.items()})


def build_mjcf(
    spec: PrismSpec,
    form: FormFound,
    rod_pos: np.ndarray,
    rod_quat: np.ndarray,
    keyframes: Sequence[tuple[str, np.ndarray]] = (),
) -> str:
    """The scene as XML text.

    Args:
        spec: physical parameters.
        form: the form-found shape (members, rest lengths, forces).
        rod_pos: (N, 3) body positions of the default pose (qpos0), m.
        rod_quat: (N, 4) body quaternions (w, x, y, z) of the default pose.
        keyframes: (name, qpos) pairs; each also gets the nominal ctrl and filter state.
    """
    n = spec.bars
    half = spec.rod_length / 2
    root = ET.Element("mujoco", model=f"tbench_prism{n}")
    _sub(root, "compiler", angle="radian", autolimits="true")
    _sub(
        root,
        "option",
        timestep=num(spec.timestep),
        integrator="implicitfast",
        solver="Newton",
        cone="elliptic",
        iterations="100",
    )
    speed_limit = spec.motor_noload_speed > 0
    if speed_limit:  # per-actuator (no-load speed, force floor) of the torque-speed limit
        _sub(root, "size", memory="4M", nuser_actuator="2")
    else:
        _sub(root, "size", memory="4M")
    _sub(root, "statistic", center="0 0 0.4", extent="2")
    visual = _sub(root, "visual")
    _sub(visual, "global", offwidth="1280", offheight="720")
    _sub(visual, "quality", shadowsize="2048")

    default = _sub(root, "default")
    _sub(default, "geom", condim="6", friction=nums(spec.friction))
    _sub(default, "site", size="0.02", rgba="1 1 1 0")
    asset = _sub(root, "asset")
    _sub(
        asset,
        "texture",
        name="grid",
        type="2d",
        builtin="checker",
        rgb1="0.82 0.84 0.86",
        rgb2="0.68 0.71 0.74",
        width="512",
        height="512",
        mark="edge",
        markrgb="0.5 0.5 0.5",
    )
    _sub(
        asset,
        "texture",
        name="sky",
        type="skybox",
        builtin="gradient",
        rgb1="0.6 0.75 0.9",
        rgb2="1 1 1",
        width="256",
        height="256",
    )
    _sub(asset, "material", name="ground", texture="grid", texrepeat="1 1", texuniform="true", reflectance="0.05")

    world = _sub(root, "worldbody")
    # Scene: ground, light and a camera that follows the robot's centre of mass.
    _sub(world, "geom", name="floor", type="plane", size="0 0 0.05", material="ground")
    _sub(world, "light", name="sun", pos="0 0 6", dir="0 0 -1", directional="true", castshadow="true")
    _sub(world, "camera", name="track", mode="trackcom", pos="0 -3.2 1.9", xyaxes="1 0 0 0 0.5 0.866")

    # Robot: one free body per rod, local z from cap 2i to cap 2i+1.
    site_of = cable_site_names(form) if not spec.sites_on_axis else {}
    caps_world = _caps_of_frames(rod_pos, rod_quat, half)
    for i in range(n):
        body = _sub(world, "body", name=f"rod_{i}", pos=nums(rod_pos[i]), quat=nums(rod_quat[i]))
        _sub(body, "freejoint", name=f"rod_{i}")
        _sub(
            body,
            "geom",
            name=f"rod_{i}",
            type="capsule",
            fromto=f"0 0 {num(-half)} 0 0 {num(half)}",
            size=num(spec.rod_radius),
            mass=num(spec.rod_mass),
            rgba=ROD_RGBA,
        )
        for k, z in ((2 * i, -half), (2 * i + 1, half)):
            _sub(
                body,
                "geom",
                name=f"cap_{k}",
                type="sphere",
                pos=f"0 0 {num(z)}",
                size=num(spec.cap_radius),
                mass=num(spec.cap_mass),
                rgba=CAP_RGBA,
            )
            inset = z - np.sign(z) * spec.motor_inset
            _sub(
                body,
                "geom",
                name=f"housing_{k}",
                type="cylinder",
                pos=f"0 0 {num(inset)}",
                size=f"{num(HOUSING_RADIUS)} {num(HOUSING_HALF_HEIGHT)}",
                mass=num(spec.motor_mass),
                contype="0",
                conaffinity="0",
                rgba=CAP_RGBA,
            )
            _sub(body, "site", name=f"cap_{k}", pos=f"0 0 {num(z)}")
        rot = _quat_to_mat(rod_quat[i])
        for (cap, other), site in site_of.items():
            if cap // 2 == i:
                local = rot.T @ (cable_site(spec, caps_world, cap, other) - rod_pos[i])
                _sub(body, "site", name=site, pos=nums(local))

    tendon = _sub(root, "tendon")
    actuator = _sub(root, "actuator")
    setpoints = nominal_setpoints(spec, form)
    rest = passive_rest_lengths(spec, form)
    kp, kv = spec.servo_gain, spec.servo_damping
    for idx, m in enumerate(form.members):
        if m.kind == PASSIVE:
            cable = _sub(
                tendon,
                "spatial",
                name=m.cable_name,
                stiffness=num(spec.passive_stiffness),
                damping=num(spec.passive_damping),
                springlength=f"0 {num(rest[idx])}",
                width="0.008",
                rgba=PASSIVE_RGBA,
            )
        elif m.kind == ACTIVE:
            cable = _sub(tendon, "spatial", name=m.cable_name, width="0.008", rgba=ACTIVE_RGBA)
        else:
            continue
        _sub(cable, "site", site=site_of.get((m.a, m.b), f"cap_{m.a}"))
        _sub(cable, "site", site=site_of.get((m.b, m.a), f"cap_{m.b}"))
    for m in form.members:
        if m.kind == ACTIVE:
            limit = {"user": f"{num(spec.motor_noload_speed)} {num(spec.motor_force_floor)}"} if speed_limit else {}
            _sub(
                actuator,
                "general",
                name=m.motor_name,
                tendon=m.cable_name,
                dyntype="filterexact",
                dynprm=num(spec.servo_filter_tau),
                gaintype="fixed",
                gainprm=num(kp),
                biastype="affine",
                biasprm=f"0 {num(-kp)} {num(-kv)}",
                ctrlrange=f"{num(spec.active_length_min)} {num(spec.active_length_max)}",
                forcerange=f"{num(-spec.servo_force_max)} 0",
                **limit,
            )

    # End-cap velocities, world frame, computed by MuJoCo in the velocity stage (3 values per cap).
    sensor = _sub(root, "sensor")
    for k in range(2 * n):
        _sub(sensor, "framelinvel", name=f"cap_{k}_vel", objtype="site", objname=f"cap_{k}")

    if keyframes:
        keys = _sub(root, "keyframe")
        for name, qpos in keyframes:
            _sub(keys, "key", name=name, qpos=nums(qpos), act=nums(setpoints), ctrl=nums(setpoints))

    ET.indent(root, space="  ")
    variant = "" if speed_limit or not spec.sites_on_axis else " --physics v0"
    command = f"tbench generate --bars {n}{variant}"
    header = f"<!-- tensegrity_bench prism{n}: generated by `{command}`; do not edit by hand. -->\n"
    return header + ET.tostring(root, encoding="unicode") + "\n"


def cable_site_names(form: FormFound) -> dict[tuple[int, int], str]:
    """Site name of each cable end, keyed (cap, other cap): ``cap_{k}_to_{j}``."""
    return {
        (cap, other): f"cap_{cap}_to_{other}"
        for m in form.members
        if m.kind in (ACTIVE, PASSIVE)
        for cap, other in ((m.a, m.b), (m.b, m.a))
    }


def _quat_to_mat(quat: np.ndarray) -> np.ndarray:
    out = np.empty(9)
    mujoco.mju_quat2Mat(out, np.asarray(quat, dtype=float))
    return out.reshape(3, 3)


def _caps_of_frames(rod_pos: np.ndarray, rod_quat: np.ndarray, half: float) -> np.ndarray:
    """(2N, 3) cap centres of rods at ``rod_pos`` / ``rod_quat`` (local z from cap 2i to 2i+1)."""
    caps = np.zeros((2 * len(rod_pos), 3))
    for i, (pos, quat) in enumerate(zip(rod_pos, rod_quat, strict=True)):
        axis = _quat_to_mat(quat)[:, 2]
        caps[2 * i], caps[2 * i + 1] = pos - half * axis, pos + half * axis
    return caps
