"""The physics side of a task env: a generated MJCF model and the named quantities tasks read.

Knows geometry and state (end caps, CoM, yaw, cable commands); knows nothing of rewards.

Stepping follows the ``mj_step1`` / ``mj_step2`` split (as dm_control does): a control step sets
the command, finishes the pending physics step with ``mj_step2``, runs the remaining substeps and
ends with ``mj_step1``. So after every control step the derived quantities (site positions, CoM,
velocity sensors) belong to the current ``qpos``/``qvel`` rather than to the state one physics step
earlier, at no extra cost.

Motors with a torque-speed limit (v1 models: actuator ``user`` = no-load speed v0 in m/s, force
floor in N) pull at most ``Fmax * (1 + v / v0)`` while reeling in at speed -v, never less than the
floor, and the full ``Fmax`` at rest or paying out (docs/versions.md row 3). MuJoCo has no native
velocity-dependent force range (``forcerange`` is a constant clamp, and a clamp of a clamp is not a
sum of affine actuator terms), so before every physics step the robot sets the lower force limit
from the actuator velocities of the current state: the authors' per-substep update, on the state
that step integrates from, four numpy ufuncs per substep.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import math
from collections.abc import Iterator
from typing import Any, ClassVar, Protocol

import numpy as np

from tensegrity_bench._mujoco import mujoco
from tensegrity_bench.envs.geometry import ActionMap, CapFrame
from tensegrity_bench.generator.cache import LoadedMorphology
from tensegrity_bench.generator.pose import yaw_matrix

STATE = mujoco.mjtState.mjSTATE_INTEGRATION  # everything the next physics step depends on

# MuJoCo warnings that mean the simulation became unstable (it resets itself when they fire).
INSTABILITY_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQPOS,
)


class TorqueSpeedLimit:
    """The motors' torque-speed limit of a model (actuator ``user`` = no-load speed, force floor).

    The lower force limit of each actuator is max(-Fmax, min(-floor, -Fmax (1 + v / v0))), v its
    length rate: the authors' per-substep update (docs/versions.md row 3), applied here before every
    physics step from the velocities of the state that step integrates from.
    """

    def __init__(self, speed: np.ndarray, floor: np.ndarray, fmax: np.ndarray) -> None:
        if np.any(speed <= 0):
            raise ValueError("a torque-speed limit needs a positive no-load speed on every actuator")
        self.slope, self.low, self.high = -fmax / speed, -fmax, -floor
        self._out = np.empty(len(speed))

    @classmethod
    def of(cls, model: mujoco.MjModel) -> TorqueSpeedLimit | None:
        """The model's limit, or None when its actuators carry none (v0 models)."""
        if model.nuser_actuator < 2 or not np.any(model.actuator_user[:, 0] > 0):
            return None
        user = model.actuator_user
        return cls(user[:, 0].copy(), user[:, 1].copy(), -model.actuator_forcerange[:, 0].copy())

    def apply(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Set the lower force limits from ``data``'s actuator velocities (after ``mj_step1``)."""
        self._set(data.actuator_velocity, model.actuator_forcerange[:, 0])

    def _set(self, velocity: np.ndarray, lower: np.ndarray) -> None:
        out = self._out  # four ufuncs into a scratch buffer: np.clip's overhead is larger
        np.multiply(velocity, self.slope, out=out)
        np.add(out, self.low, out=out)
        np.maximum(out, self.low, out=out)
        np.minimum(out, self.high, out=lower)

    def step(self, model: mujoco.MjModel, data: mujoco.MjData, substeps: int) -> None:
        """``substeps`` physics steps from a state after ``mj_step1``, the limit set before each.

        The velocity and force-limit arrays are views of MuJoCo's buffers, fetched once: each
        fetch builds a new numpy view (~1.2 µs a substep for the two, beside ~3 µs for the ufuncs).
        """
        velocity, lower = data.actuator_velocity, model.actuator_forcerange[:, 0]
        step1, step2 = mujoco.mj_step1, mujoco.mj_step2
        for _ in range(substeps):
            self._set(velocity, lower)
            step2(model, data)
            step1(model, data)

    def release(self, model: mujoco.MjModel) -> None:
        """Put the constant force range back (-Fmax, 0)."""
        model.actuator_forcerange[:, 0] = self.low


@functools.lru_cache(maxsize=16)
def _compiled(xml: str) -> mujoco.MjModel:
    """Compile each MJCF once per process (10 ms); robots take copies (0.3 ms)."""
    return mujoco.MjModel.from_xml_string(xml)


def _options(opt: mujoco.MjOption) -> dict[str, Any]:
    """Every array and number field of a model's options, copied."""
    values: dict[str, Any] = {}
    for name in dir(opt):
        value = None if name.startswith("_") else getattr(opt, name)
        if isinstance(value, np.ndarray):
            values[name] = value.copy()
        elif isinstance(value, (int, float)):
            values[name] = value
    return values


def _set_options(opt: mujoco.MjOption, values: dict[str, Any]) -> None:
    """Write :func:`_options` values back into a model's options."""
    for name, value in values.items():
        if isinstance(value, np.ndarray):
            getattr(opt, name)[...] = value
        else:
            setattr(opt, name, value)


class RobotObserver(Protocol):
    """What :meth:`Robot.observed` calls: at each reset (before placing), around each control step."""

    def on_reset(self, robot: Robot) -> None: ...

    def before_step(self, robot: Robot, lengths: np.ndarray) -> None: ...

    def after_step(self, robot: Robot) -> None: ...


class Robot(CapFrame):
    """A MuJoCo model of an N-bar prism with vectorised accessors for its end caps."""

    observers: ClassVar[list[RobotObserver]] = []  # see observed()

    def __init__(self, morph: LoadedMorphology, heading_sign: float = 1.0) -> None:
        super().__init__(morph.spec.bars)
        self.morph = morph
        self.spec = morph.spec
        self.bars = morph.spec.bars
        self.model = copy.copy(_compiled(morph.xml))  # each robot owns its model: perturbations edit it
        self.data = mujoco.MjData(self.model)
        self.n_caps = 2 * self.bars
        self.n_act = self.model.nu
        self.cap_sites = np.array([self.model.site(f"cap_{k}").id for k in range(self.n_caps)])
        first = int(self.cap_sites[0])
        contiguous = np.array_equal(self.cap_sites, np.arange(first, first + self.n_caps))
        # A slice of site_xpos is a live view (no copy); generated models keep the cap sites in order.
        self._cap_index: slice | np.ndarray = slice(first, first + self.n_caps) if contiguous else self.cap_sites
        vel_adr = [self.model.sensor_adr[self.model.sensor(f"cap_{k}_vel").id] for k in range(self.n_caps)]
        self.vel_slice = slice(vel_adr[0], vel_adr[0] + 3 * self.n_caps)  # cap velocities in sensordata
        if vel_adr != list(range(vel_adr[0], vel_adr[0] + 3 * self.n_caps, 3)):
            raise ValueError("cap velocity sensors must be contiguous and in cap order")
        self.rest_keys = [
            self.model.key(k).id for k in range(self.model.nkey) if self.model.key(k).name.startswith("rest_")
        ]
        home = self.model.key("home").id
        self.nominal_length = self.model.key_ctrl[home].copy()  # l0 of the paper's control cost, m
        self.length_min, self.length_max = self.model.actuator_ctrlrange[:, 0], self.model.actuator_ctrlrange[:, 1]
        self.actions = ActionMap(self.length_min, self.length_max)
        self.nominal_tendon_stiffness = self.model.tendon_stiffness.copy()  # N/m, perturbations scale it
        self.graph = morph.graph
        members = morph.graph["edges"][0::2]  # edges come in (a -> b, b -> a) pairs: one per member
        self.passive_tendons = np.array(
            [self.model.tendon(e["tendon"]).id for e in members if e["type"] == "passive"], dtype=int
        )  # the cross cables, from the graph: what stiffness perturbations edit
        # The graph's member distances without touching the caps: a cable's is its MuJoCo tendon
        # length where the tendon runs cap to cap (v0), a rod's is constant.
        self._member_distance = np.zeros(len(members))
        for k, edge in enumerate(members):
            if "tendon" not in edge:
                a, b = (self.model.site(f"cap_{n}") for n in (edge["src"], edge["dst"]))
                if a.bodyid != b.bodyid:
                    raise ValueError(f"rod edge {edge['id']} joins caps on different bodies")
                self._member_distance[k] = np.linalg.norm(self.model.site_pos[a.id] - self.model.site_pos[b.id])
        self._cable_members = np.array([k for k, e in enumerate(members) if "tendon" in e])
        self._cable_tendons = np.array([self.model.tendon(members[k]["tendon"]).id for k in self._cable_members])
        self._cables_on_caps = morph.spec.sites_on_axis  # tendon length = cap-to-cap distance
        self._cable_ends = np.array([(members[k]["src"], members[k]["dst"]) for k in self._cable_members])
        self.nominal_gravity = self.model.opt.gravity.copy()
        # Every field a perturbation (or a user) may edit, live view beside its pristine value: a
        # reset puts all of them back, whatever was edited (0.7 ms at 3 bars beside a 20 ms v1 reset).
        pristine = copy.copy(self.model)
        self._model_fields: list[tuple[np.ndarray, np.ndarray]] = []
        for name in dir(self.model):
            live = None if name.startswith("_") else getattr(self.model, name)
            if isinstance(live, np.ndarray) and live.size and live.flags.writeable:
                self._model_fields.append((live, getattr(pristine, name)))
        self._pristine_options = _options(pristine.opt)
        self.heading_sign = heading_sign  # +1: v0's heading; -1: the authors' (v1), v0's + pi
        self._speed_limit = TorqueSpeedLimit.of(self.model)
        self._warnings = self.data.warning.number  # live view of MuJoCo's warning counters
        codes = sorted(int(w) for w in INSTABILITY_WARNINGS)
        if codes != list(range(codes[0], codes[-1] + 1)):
            raise RuntimeError("MuJoCo's instability warnings are no longer contiguous")
        self._instability = slice(codes[0], codes[-1] + 1)  # a view: cheaper than fancy indexing
        self.substeps = self.spec.substeps
        self.control_dt = self.spec.control_dt

    @property
    def has_torque_speed_limit(self) -> bool:
        """Whether the motors' pull falls with reel-in speed (v1 models)."""
        return self._speed_limit is not None

    # --- state -------------------------------------------------------------------------------
    def caps(self) -> np.ndarray:
        """(2N, 3) end-cap positions, m (world): a live view of MuJoCo's state; copy it to keep it."""
        return self.data.site_xpos[self._cap_index]

    def cap_velocities(self) -> np.ndarray:
        """(2N, 3) end-cap linear velocities, m/s (world), from the ``cap_k_vel`` sensors."""
        return self.data.sensordata[self.vel_slice].reshape(self.n_caps, 3)

    def com_xy(self) -> np.ndarray:
        """Centre of mass projected on the ground plane, m."""
        return self.data.subtree_com[0, :2].copy()

    def speeds(self) -> np.ndarray:
        """Joint velocities (m/s and rad/s): what a task's stop-termination reads (a live view)."""
        return self.data.qvel

    def member_distances(self, caps: np.ndarray) -> np.ndarray:
        """(M,) cap-to-cap distance of each graph member (edge pair), m; a buffer reused every call."""
        distance = self._member_distance
        if self._cables_on_caps:
            distance[self._cable_members] = self.data.ten_length[self._cable_tendons]
        else:  # cables end on off-axis sites (v1): the contract's distance is still cap to cap
            ends = caps[self._cable_ends]
            distance[self._cable_members] = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
        return distance

    def failure(self, max_speed: float) -> str | None:
        """Why the simulation can no longer be trusted, or None.

        MuJoCo resets the state itself when it diverges (and counts a warning); a NaN, or a joint
        velocity vector longer than ``max_speed`` (m/s and rad/s), is a blow-up it did not catch.
        """
        if np.count_nonzero(self._warnings[self._instability]):
            return "non-finite state"
        qvel = self.data.qvel
        speed_sq = float(np.dot(qvel, qvel))  # one call, NaN-propagating: this runs every control step
        if not speed_sq <= max_speed * max_speed:
            return "non-finite state" if math.isnan(speed_sq) else "blow-up"
        return None

    # --- actions -----------------------------------------------------------------------------
    def command_lengths(self, action: np.ndarray) -> np.ndarray:
        """Map actions in [-1, 1] linearly onto [length_min, length_max] (m), clipping; NaN stays NaN."""
        return self.actions.lengths(action)

    def action_for_lengths(self, lengths: np.ndarray) -> np.ndarray:
        """The action in [-1, 1] that commands ``lengths`` (m): the inverse of command_lengths."""
        return self.actions.action(lengths)

    def step(self, lengths: np.ndarray) -> None:
        """Hold the length commands for one control step (``substeps`` physics steps)."""
        for observer in Robot.observers:
            observer.before_step(self, lengths)
        self.data.ctrl[:] = lengths
        if self._speed_limit is not None:
            self._speed_limit.step(self.model, self.data, self.substeps)
        else:
            mujoco.mj_step2(self.model, self.data)
            if self.substeps > 1:
                mujoco.mj_step(self.model, self.data, self.substeps - 1)
            mujoco.mj_step1(self.model, self.data)
        for observer in Robot.observers:
            observer.after_step(self)

    @classmethod
    @contextlib.contextmanager
    def observed(cls, observer: RobotObserver) -> Iterator[None]:
        """Show every robot's resets and control steps inside the block to ``observer`` (this process only).

        For instruments that need the physics boundary itself (``tbench bench-eval`` records the
        episodes it replays with bare MuJoCo); an env and a task need none of it.
        """
        cls.observers.append(observer)
        try:
            yield
        finally:
            cls.observers.remove(observer)

    def physics_step(self) -> None:
        """One physics step (the motors' torque-speed limit set first), from and to a state after ``mj_step1``.

        For a caller that runs the physics at its own pace (the digital twin, 1 ms at a time).
        """
        if self._speed_limit is not None:
            self._speed_limit.apply(self.model, self.data)
        mujoco.mj_step2(self.model, self.data)
        mujoco.mj_step1(self.model, self.data)

    def active_lengths(self) -> np.ndarray:
        """(A,) actual active cable lengths, m, site to site (what the servos measure)."""
        return self.data.actuator_length.copy()

    # --- state -------------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        """The physics (MuJoCo's integration state) and every model field edited since the robot was built."""
        state = np.empty(mujoco.mj_stateSize(self.model, STATE))
        mujoco.mj_getState(self.model, self.data, state, STATE)
        edited = {
            k: live.copy()
            for k, (live, pristine) in enumerate(self._model_fields)
            if not np.array_equal(live, pristine)
        }
        return {"physics": state, "model": edited, "opt": _options(self.model.opt)}

    def set_state(self, state: dict[str, Any]) -> None:
        """Put the robot back in a :meth:`get_state` (of a robot of the same model), derived quantities included.

        Stepping on from here is bit-identical to stepping on from where the state was taken.
        """
        self.restore_model()
        for k, value in state["model"].items():
            self._model_fields[k][0][...] = value
        _set_options(self.model.opt, state["opt"])
        mujoco.mj_setState(self.model, self.data, state["physics"], STATE)
        mujoco.mj_step1(self.model, self.data)  # every control step ends with it (see module docstring)

    # --- reset -------------------------------------------------------------------------------
    def restore_model(self) -> None:
        """Undo every model edit since the robot was built: every array field and every option."""
        for live, pristine in self._model_fields:
            live[...] = pristine
        _set_options(self.model.opt, self._pristine_options)

    def reset(self, rng: np.random.Generator, settle_steps: int, settle_lengths: np.ndarray | None = None) -> None:
        """A random settled resting face at a random heading, CoM over the origin, at rest.

        The robot then holds ``settle_lengths`` (default: the nominal lengths) for ``settle_steps``
        control steps, so contacts and any model edits take hold before the first observation.
        """
        for observer in Robot.observers:
            observer.on_reset(self)
        hold = self.nominal_length if settle_lengths is None else settle_lengths
        key = int(rng.choice(self.rest_keys))
        mujoco.mj_resetDataKeyframe(self.model, self.data, key)
        qpos = self.data.qpos.reshape(self.bars, 7)
        turn = yaw_matrix(float(rng.uniform(-math.pi, math.pi)))
        com = qpos[:, :3].mean(axis=0)  # every rod has the same mass and a centred CoM
        qpos[:, :3] = (qpos[:, :3] - [com[0], com[1], 0.0]) @ turn.T
        turn_quat = np.empty(4)
        mujoco.mju_mat2Quat(turn_quat, turn.ravel())
        for i in range(self.bars):
            mujoco.mju_mulQuat(qpos[i, 3:], turn_quat, qpos[i, 3:].copy())
        self.data.ctrl[:] = hold
        mujoco.mj_step1(self.model, self.data)
        for _ in range(settle_steps):
            self.step(hold)
