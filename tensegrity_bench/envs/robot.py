"""The physics side of a task env: a generated MJCF model and the named quantities tasks read.

Knows geometry and state (end caps, CoM, yaw, cable commands); knows nothing of rewards.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from tensegrity_bench.generator.pose import yaw_matrix
from tensegrity_bench.morphology import LoadedMorphology


class Robot:
    """A MuJoCo model of an N-bar prism with vectorised accessors for its end caps."""

    def __init__(self, morph: LoadedMorphology) -> None:
        self.morph = morph
        self.spec = morph.spec
        self.bars = morph.spec.bars
        self.model = mujoco.MjModel.from_xml_string(morph.xml)
        self.data = mujoco.MjData(self.model)
        self.n_caps = 2 * self.bars
        self.n_act = self.model.nu
        self.cap_sites = np.array([self.model.site(f"cap_{k}").id for k in range(self.n_caps)])
        self.cap_bodies = self.model.site_bodyid[self.cap_sites]
        self.rest_keys = [
            self.model.key(k).id for k in range(self.model.nkey) if self.model.key(k).name.startswith("rest_")
        ]
        home = self.model.key("home").id
        self.nominal_length = self.model.key_ctrl[home].copy()  # l0 of the paper's control cost, m
        self.length_min, self.length_max = self.model.actuator_ctrlrange[:, 0], self.model.actuator_ctrlrange[:, 1]
        self.substeps = self.spec.substeps
        self.control_dt = self.spec.control_dt

    # --- state -------------------------------------------------------------------------------
    def caps(self) -> np.ndarray:
        """(2N, 3) end-cap positions, m (world)."""
        return self.data.site_xpos[self.cap_sites]

    def cap_velocities(self) -> np.ndarray:
        """(2N, 3) end-cap linear velocities, m/s (world): v_body + w x r for each cap."""
        qvel = self.data.qvel.reshape(self.bars, 6)
        body = self.cap_bodies - 1  # rod i is body i + 1, free joint i
        lin = qvel[body, :3]
        rot = self.data.xmat[self.cap_bodies].reshape(-1, 3, 3)
        omega = np.einsum("nij,nj->ni", rot, qvel[body, 3:])  # free-joint angular velocity is local
        offset = self.caps() - self.data.xpos[self.cap_bodies]
        return lin + np.cross(omega, offset)

    def com_xy(self) -> np.ndarray:
        """Centre of mass projected on the ground plane, m."""
        return self.data.subtree_com[0, :2].copy()

    def yaw(self) -> float:
        """Heading of the forward direction (lateral axis x up), rad in (-pi, pi]."""
        caps = self.caps()
        lat = caps[1::2].mean(axis=0) - caps[0::2].mean(axis=0)
        return math.atan2(-lat[0], lat[1])

    def is_finite(self) -> bool:
        """False once the simulation has produced NaN or inf."""
        return bool(np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel)))

    # --- actions -----------------------------------------------------------------------------
    def command_lengths(self, action: np.ndarray) -> np.ndarray:
        """Map actions in [-1, 1] linearly onto [length_min, length_max] (m), clipping outside values."""
        a = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        return self.length_min + (a + 1.0) * 0.5 * (self.length_max - self.length_min)

    def step(self, lengths: np.ndarray) -> None:
        """Hold the length commands for one control step (``substeps`` physics steps)."""
        self.data.ctrl[:] = lengths
        mujoco.mj_step(self.model, self.data, self.substeps)

    # --- reset -------------------------------------------------------------------------------
    def reset(self, rng: np.random.Generator, settle_steps: int) -> None:
        """A random settled resting face at a random heading, CoM over the origin, at rest."""
        key = int(rng.choice(self.rest_keys))
        mujoco.mj_resetDataKeyframe(self.model, self.data, key)
        qpos = self.data.qpos.reshape(self.bars, 7)
        turn = yaw_matrix(float(rng.uniform(-math.pi, math.pi)))
        com = qpos[:, :3].mean(axis=0)  # every rod has the same mass and a centred CoM
        pos = (qpos[:, :3] - [com[0], com[1], 0.0]) @ turn.T
        quat = np.empty(4)
        for i in range(self.bars):
            mujoco.mju_mat2Quat(quat, turn.ravel())
            mujoco.mju_mulQuat(qpos[i, 3:], quat.copy(), qpos[i, 3:].copy())
        qpos[:, :3] = pos
        mujoco.mj_forward(self.model, self.data)
        self.data.ctrl[:] = self.nominal_length
        mujoco.mj_step(self.model, self.data, settle_steps * self.substeps)
