"""TaskEnv: the one env step of every tbench task, over any robot (simulated or physical).

A robot (:class:`RobotInterface`) knows geometry, state and actuation and nothing of rewards: the
MuJoCo :class:`~tensegrity_bench.envs.robot.Robot` and the CAN + MoCap
:class:`~tensegrity_bench.hardware.robot.HardwareRobot` both implement it. The env on top maps
actions to cable lengths, applies perturbations, computes the task's reward and ``info`` and builds
the observation, once for both, so a reward change can never differ between simulation and
hardware (a test steps both on one recorded state stream and compares reward and ``info``).
"""

from __future__ import annotations

import inspect
import math
import warnings
from collections.abc import Sequence
from typing import Any, Protocol

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tensegrity_bench.envs.geometry import ActionMap, heading
from tensegrity_bench.envs.observation import NODE_DIM, observation_from_caps, observation_space, zero_observation
from tensegrity_bench.envs.perturbations import Perturbation, parse_perturbations
from tensegrity_bench.envs.tasks import TASK_DIM, Task, make_task, task_versions
from tensegrity_bench.envs.versions import ENV_VERSIONS, LATEST_VERSION, EnvVersion
from tensegrity_bench.generator.graph import EDGE_TYPES, edge_arrays

BLOW_UP_SPEED = 500.0  # m/s or rad/s: beyond any real motion (a rod spinning on its axis downhill stays under it)


class RobotInterface(Protocol):
    """What an env needs of a robot: state in the world frame (m, m/s), cable lengths (m), a step."""

    n_caps: int
    n_act: int
    control_dt: float  # s per control step, from the model
    heading_sign: float  # +1: v0's heading; -1: the authors' (v1)
    nominal_length: np.ndarray  # (A,) l0 of the control cost: the model's ``home`` keyframe
    length_min: np.ndarray  # (A,) commanded length range
    length_max: np.ndarray
    graph: dict[str, Any]  # the morphology's graph JSON

    def caps(self) -> np.ndarray:
        """(2N, 3) end-cap positions; may be a live view: copy it to keep it."""
        ...

    def cap_velocities(self) -> np.ndarray:
        """(2N, 3) end-cap velocities."""
        ...

    def centroid_and_lateral(self, caps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centroid of ``caps`` and the (unnormalised) lateral axis, left to right polygon."""
        ...

    def yaw(self, caps: np.ndarray) -> float:
        """Heading of the forward direction of ``caps``, rad in (-pi, pi] (the robot's heading sign)."""
        ...

    def com_xy(self) -> np.ndarray:
        """Centre of mass on the ground plane (a fresh array)."""
        ...

    def speeds(self) -> np.ndarray:
        """Joint speeds (m/s, rad/s) for a task's stop-termination."""
        ...

    def active_lengths(self) -> np.ndarray:
        """(A,) actual active cable lengths as the servos measure them (a fresh array)."""
        ...

    def member_distances(self, caps: np.ndarray) -> np.ndarray:
        """(M,) cap-to-cap distance of each graph member (edge pair)."""
        ...

    def step(self, lengths: np.ndarray) -> None:
        """Command ``lengths`` for one control step and return once its end state is known."""
        ...

    def failure(self, max_speed: float) -> str | None:
        """Why the episode cannot go on (non-finite state, blow-up, a tripped watchdog), or None."""
        ...

    def restore_model(self) -> None:
        """Undo every model edit (a physical robot has none)."""
        ...

    def reset(self, rng: np.random.Generator, settle_steps: int, settle_lengths: np.ndarray | None = None) -> None:
        """Start an episode: place (simulation) or find (hardware) the robot, at rest."""
        ...


def resolve_version(task: str, version: int | None) -> tuple[int, EnvVersion]:
    """The task version (default: its latest registered) and the robot version it runs on."""
    number = task_versions(task)[-1] if version is None else int(version)
    return number, ENV_VERSIONS[min(number, LATEST_VERSION)]


def _hook_takes_env(method: Any) -> bool:
    """Whether a perturbation hook is written against the old ``(env, ...)`` signature."""
    params = list(inspect.signature(method).parameters)  # of the bound method: no self
    return bool(params) and params[0] == "env"


class TaskEnv(gym.Env[Any, np.ndarray]):
    """One task on one robot: action mapping, perturbations, reward, ``info`` and observation."""

    def __init__(
        self,
        robot: RobotInterface,
        task: str,
        version: int | None = None,
        obs_mode: str = "flat",
        perturbations: Sequence[Any] | None = None,
        **task_kwargs: Any,
    ) -> None:
        if obs_mode not in ("flat", "graph"):
            raise ValueError(f"obs_mode must be 'flat' or 'graph', got {obs_mode!r}")
        self.version, self.env_version = resolve_version(task, version)
        self.task: Task = make_task(task, self.version, **task_kwargs)
        self.robot = robot
        self.task.dt = robot.control_dt
        self.obs_mode = obs_mode
        self.perturbations = parse_perturbations(perturbations)
        self._legacy_hooks = self._check_hooks()
        self.actions = ActionMap(robot.length_min, robot.length_max)
        self.edge_index, self.edge_type, self.active_edges = edge_arrays(robot.graph)
        if not np.array_equal(self.edge_index[:, 1::2], self.edge_index[::-1, 0::2]):
            raise ValueError("graph edges must come in (a -> b, b -> a) pairs")
        self._edge_onehot = np.eye(len(EDGE_TYPES), dtype=np.float32)[self.edge_type]
        n_caps = robot.n_caps
        self.action_space = spaces.Box(-1.0, 1.0, shape=(robot.n_act,), dtype=np.float32)
        self.observation_space = observation_space(obs_mode, n_caps, self.edge_index.shape[1])
        self._yaw, self._t, self._com = 0.0, 0.0, np.zeros(2)
        self._n3 = 3 * n_caps
        self._flat_buf = np.zeros(6 * n_caps + TASK_DIM, dtype=np.float32)
        self._rel_view = self._flat_buf[: self._n3].reshape(n_caps, 3)
        self._vel_view = self._flat_buf[self._n3 : 2 * self._n3].reshape(n_caps, 3)
        self._edge_buf = np.concatenate([np.zeros((len(self.edge_type), 1), np.float32), self._edge_onehot], axis=1)
        self._observed_caps_move = any(
            type(p).observe_caps is not Perturbation.observe_caps for p in self.perturbations
        )

    def _check_hooks(self) -> set[tuple[int, str]]:
        """Hooks still written as ``reset(env, rng)`` / ``before_step(env, t)``: passed the env, with a warning."""
        legacy = set()
        for k, pert in enumerate(self.perturbations):
            for hook in ("reset", "before_step"):
                if _hook_takes_env(getattr(pert, hook)):
                    legacy.add((k, hook))
                    warnings.warn(
                        f"perturbation {pert.name or type(pert).__name__}: hook {hook}(env, ...) is deprecated; "
                        f"it receives the robot now ({hook}(robot, ...)); the env is passed for one release",
                        DeprecationWarning,
                        stacklevel=4,
                    )
        return legacy

    def _hook_target(self, k: int, hook: str) -> Any:
        return self if (k, hook) in self._legacy_hooks else self.robot

    # --- observation -------------------------------------------------------------------------
    def _observe(self, caps: np.ndarray, com_xy: np.ndarray, centroid: np.ndarray | None = None) -> Any:
        """Observation from the true end caps (``centroid``: theirs, if the caller has it already)."""
        task = self.task.task_vector(com_xy)
        if self._observed_caps_move:  # the policy sees other caps than the robot's: the reference path
            for pert in self.perturbations:
                caps = pert.observe_caps(caps, self.np_random)
            velocities = self.robot.cap_velocities()
            return observation_from_caps(self.obs_mode, caps, velocities, task, self.edge_index, self._edge_onehot)
        if centroid is None:
            centroid, _ = self.robot.centroid_and_lateral(caps)
        if self.obs_mode == "flat":  # written in place into one buffer, returned as a copy
            out = self._flat_buf
            np.subtract(caps, centroid, out=self._rel_view)
            self._vel_view[...] = self.robot.cap_velocities()
            out[2 * self._n3 :] = task
            return out.copy()
        nodes = np.empty((self.robot.n_caps, NODE_DIM), dtype=np.float32)
        np.subtract(caps, centroid, out=nodes[:, :3])
        nodes[:, 3:6], nodes[:, 6:] = self.robot.cap_velocities(), task
        distance = self.robot.member_distances(caps)  # edges come in pairs: one distance per member, to both
        edges = self._edge_buf.copy()
        edges[0::2, 0] = edges[1::2, 0] = distance
        return {"nodes": nodes, "edges": edges}

    # --- gymnasium API -----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Start an episode (the robot's reset; the task's goal from the episode RNG, or ``options``)."""
        super().reset(seed=seed)
        self.robot.restore_model()
        for k, pert in enumerate(self.perturbations):
            pert.reset(self._hook_target(k, "reset"), self.np_random)
        hold = self.robot.nominal_length
        spread = self.env_version.reset_command_std
        if spread > 0:
            noise = spread * self.np_random.standard_normal(self.robot.n_act)
            hold = np.clip(hold + noise, self.robot.length_min, self.robot.length_max)
        self.robot.reset(self.np_random, self.env_version.reset_steps, self._actuate(hold))
        self._t = 0.0
        caps = self.robot.caps()
        self._yaw = self.robot.yaw(caps)
        self._com = self.robot.com_xy()
        self.task.reset(self.np_random, self._com, self._yaw, options or {})
        info = {"com_xy": self._com.copy(), "start_xy": self.task.start_xy.copy(), "yaw": self._yaw, **self.task.info()}
        return self._observe(caps, self._com), info

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Command lengths for one control step; reward = reward_task + reward_alive - reward_ctrl."""
        lengths = self.actions.lengths(action)
        com_before, yaw_before = self._com, self._yaw
        for k, pert in enumerate(self.perturbations):
            pert.before_step(self._hook_target(k, "before_step"), self._t)
        self.robot.step(self._actuate(lengths))
        self._t += self.robot.control_dt
        failure = self.robot.failure(BLOW_UP_SPEED)
        if failure is not None:
            info = self._info(lengths, com_before, yaw_before, 0.0, 0.0)
            info["reward_alive"], info["failure"] = 0.0, failure
            return zero_observation(self.observation_space), 0.0, True, False, info
        caps = self.robot.caps()
        centroid, lateral = self.robot.centroid_and_lateral(caps)
        com_after = self.robot.com_xy()
        yaw_raw = heading(lateral, self.robot.heading_sign)
        self._yaw = yaw_before + math.remainder(yaw_raw - yaw_before, math.tau)  # unwrap
        self._com = com_after
        task = self.task
        r_task = task.reward_task(com_before, com_after, yaw_before, self._yaw)
        active = self.robot.active_lengths()
        r_ctrl = task.control_cost(lengths, active, self.robot.nominal_length)
        r_alive = task.reward_alive()
        info = self._info(lengths, com_after, self._yaw, r_task, r_ctrl)
        info["reward_alive"], info["active_length"] = r_alive, active
        stop = task.termination(com_after, self.robot.speeds())
        if stop is not None:
            info["termination"] = stop
        return self._observe(caps, com_after, centroid), r_task + r_alive - r_ctrl, stop is not None, False, info

    def _info(
        self, lengths: np.ndarray, com_xy: np.ndarray, yaw: float, r_task: float, r_ctrl: float
    ) -> dict[str, Any]:
        """The step's ``info`` (fresh arrays: a caller may keep or edit them)."""
        info = {"cmd_length": lengths, "start_xy": self.task.start_xy.copy(), **self.task.info()}
        info.update(com_xy=com_xy.copy(), yaw=yaw, reward_task=r_task, reward_ctrl=r_ctrl)
        return info

    def _actuate(self, lengths: np.ndarray) -> np.ndarray:
        for pert in self.perturbations:
            lengths = pert.actuate(lengths, self.np_random)
        return lengths
