"""TensegrityEnv: a Gymnasium env for one task on one generated morphology.

Version history:
    v1 (default): the robot and the rewards of the authors' released code (``docs/versions.md``):
        physics v1 (cables on cap-surface sites, command low-pass tau = 1 s, the motors'
        torque-speed limit, 135 N prestress, 100 N*s/m passive damping); the authors' heading
        (v0's + pi, so "forward" is their rolling side); reset holds commands drawn from
        clip(N(nominal, 0.2 m)) for 1 s before the first observation; rewards and terminations of
        :mod:`tensegrity_bench.envs.tasks_v1` (servo-error control cost, tracking 3 m with a potential
        peaked at the target and a success stop, turning at a yaw *rate* with a dead-zone drift
        potential, an alive bonus and a stop-termination). Time limits: tracking 1000 steps,
        turning 5000 steps (training; the suites score turning over a fixed 10 s window).
    v0: initial release. 50 Hz control (20 x 1 ms physics steps), actions in [-1, 1] mapped onto
        commanded active lengths [0.1, 0.8] m and low-pass filtered by the actuator (first order,
        tau from the spec); reset to a random settled resting face at a random heading; the
        paper's rewards (see :mod:`tensegrity_bench.envs.tasks`).

Observations:
    ``flat``: float32 [caps - centroid (2N x 3, m), cap velocities (2N x 3, m/s), task vector (2)].
    ``graph``: Dict(``nodes`` [2N, 8] = cap position rel. centroid, velocity, task vector broadcast;
    ``edges`` [8N, 4] = cap-to-cap distance, one-hot edge type (rod, passive, active)). The static
    graph is on the env: ``edge_index`` [2, 8N], ``edge_type`` [8N], ``active_edges`` [2N] (edge
    id of each actuator, in action order).

Perturbations (``perturbations=[("slope", 10.0), ...]``, see :mod:`tensegrity_bench.perturbations`)
draw from the episode RNG and are undone at every reset.

Episodes end by the time limit that ``gymnasium.make`` adds (v0: 500 steps = 10 s). v0 episodes
terminate early only on a real failure (non-finite state, blow-up), named in ``info["failure"]``;
v1 episodes also on the task's own stop, named in ``info["termination"]`` (``success``, ``stopped``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tensegrity_bench.envs import tasks_v1 as _tasks_v1  # noqa: F401  (registers the v1 tasks)
from tensegrity_bench.envs.robot import Robot, heading
from tensegrity_bench.envs.tasks import TASK_DIM, Task, make_task, task_versions
from tensegrity_bench.envs.versions import (  # noqa: F401  (their old import path)
    ENV_VERSIONS,
    EPISODE_STEPS,
    LATEST_VERSION,
    RESET_SETTLE_STEPS,
    EnvVersion,
)
from tensegrity_bench.generator.graph import EDGE_TYPES, edge_arrays
from tensegrity_bench.morphology import load_morphology, load_morphology_file
from tensegrity_bench.perturbations import Perturbation, parse_perturbations

BLOW_UP_SPEED = 500.0  # m/s or rad/s: beyond any real motion (a rod spinning on its axis downhill stays under it)
NODE_DIM = 6 + TASK_DIM
EDGE_DIM = 1 + len(EDGE_TYPES)


def observation_space(obs_mode: str, n_caps: int, n_edges: int) -> spaces.Space:
    """The observation space of ``obs_mode`` (see module docstring); the hardware adapter shares it."""
    if obs_mode == "flat":
        return spaces.Box(-np.inf, np.inf, shape=(6 * n_caps + TASK_DIM,), dtype=np.float32)
    return spaces.Dict(
        {
            "nodes": spaces.Box(-np.inf, np.inf, shape=(n_caps, NODE_DIM), dtype=np.float32),
            "edges": spaces.Box(-np.inf, np.inf, shape=(n_edges, EDGE_DIM), dtype=np.float32),
        }
    )


def observation_from_caps(
    obs_mode: str,
    caps: np.ndarray,
    velocities: np.ndarray,
    task: np.ndarray,
    edge_index: np.ndarray,
    edge_onehot: np.ndarray,
) -> Any:
    """The observation contract written once, from end caps (2N, 3), their velocities and the task vector.

    The hardware adapter and perturbed sim envs (noisy caps) use it as is; the env's unperturbed
    fast path builds the same arrays in place, and a test holds it to this.
    """
    rel = caps - caps.mean(axis=0)
    if obs_mode == "flat":
        return np.concatenate([rel.ravel(), velocities.ravel(), task]).astype(np.float32)
    nodes = np.concatenate([rel, velocities, np.broadcast_to(task, (len(caps), TASK_DIM))], axis=1)
    distance = np.linalg.norm(caps[edge_index[1]] - caps[edge_index[0]], axis=1, keepdims=True)
    return {
        "nodes": nodes.astype(np.float32),
        "edges": np.concatenate([distance, edge_onehot], axis=1).astype(np.float32),
    }


class TensegrityEnv(gym.Env[Any, np.ndarray]):
    """A locomotion task on an N-bar prism tensegrity (see module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}  # noqa: RUF012 (gymnasium's API)

    def __init__(
        self,
        task: str = "tracking",
        bars: int | None = None,
        obs_mode: str = "flat",
        render_mode: str | None = None,
        spec_overrides: dict[str, Any] | None = None,
        perturbations: Sequence[Any] | None = None,
        width: int = 640,
        height: int = 480,
        version: int | None = None,
        morphology: str | os.PathLike[str] | None = None,
        **task_kwargs: Any,
    ) -> None:
        """Build the env.

        Args:
            task: a registered task name (``tbench info``).
            bars: rods of the prism (default 3), the family's committed or generated model.
            obs_mode: ``flat`` or ``graph`` (see module docstring).
            render_mode: None or ``rgb_array``.
            spec_overrides: generator spec values to change (``{"prestress": 150}``).
            perturbations: ``[(name, level), ...]`` from the perturbation registry.
            width, height: render size, pixels.
            version: the task version (default: the latest registered, 1 for the built-in tasks).
            morphology: an MJCF file with its ``.graph.json`` beside it (``tbench generate --out``),
                instead of ``bars``; its own physics (v0 or v1) comes with it.
            **task_kwargs: the task's own keywords (v1: reward weights, ``alive=False``, ...).
        """
        if obs_mode not in ("flat", "graph"):
            raise ValueError(f"obs_mode must be 'flat' or 'graph', got {obs_mode!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.task: Task = make_task(task, version, **task_kwargs)
        self.version = task_versions(task)[-1] if version is None else int(version)
        self.env_version = ENV_VERSIONS[min(self.version, LATEST_VERSION)]
        self.perturbations = parse_perturbations(perturbations)
        overrides = tuple(sorted((spec_overrides or {}).items()))
        if morphology is not None:
            if overrides:
                raise ValueError(
                    "spec_overrides cannot change a morphology file; regenerate it with `tbench generate --set`"
                )
            self.morphology = load_morphology_file(morphology)
            if bars is not None and bars != self.morphology.spec.bars:
                raise ValueError(f"bars={bars} but morphology {morphology} has {self.morphology.spec.bars} bars")
        else:
            self.morphology = load_morphology(3 if bars is None else bars, overrides, self.env_version.physics)
        bars = self.morphology.spec.bars
        self.robot = Robot(self.morphology, self.env_version.heading_sign)
        self.task.dt = self.robot.control_dt
        self.bars = bars
        self.obs_mode = obs_mode
        self.render_mode = render_mode
        self._size = (width, height)
        self._renderer: Any = None
        self.edge_index, self.edge_type, self.active_edges = edge_arrays(self.morphology.graph)
        self._edge_onehot = np.eye(len(EDGE_TYPES), dtype=np.float32)[self.edge_type]

        n_caps, n_act = self.robot.n_caps, self.robot.n_act
        self.action_space = spaces.Box(-1.0, 1.0, shape=(n_act,), dtype=np.float32)
        self.observation_space = observation_space(obs_mode, n_caps, self.edge_index.shape[1])
        self._yaw = 0.0
        self._t = 0.0
        self._com = np.zeros(2)
        self._n3 = 3 * n_caps
        self._flat_buf = np.zeros(6 * n_caps + TASK_DIM, dtype=np.float32)
        self._rel_view = self._flat_buf[: self._n3].reshape(n_caps, 3)
        if not np.array_equal(self.edge_index[:, 1::2], self.edge_index[::-1, 0::2]):
            raise ValueError("graph edges must come in (a -> b, b -> a) pairs")
        self._edge_buf = np.concatenate([np.zeros((len(self.edge_type), 1), np.float32), self._edge_onehot], axis=1)
        # The fast path's edge distances without touching the caps: a cable's is its MuJoCo tendon
        # length where the tendon runs cap to cap (v0), a rod's is constant. Perturbations that move the observed caps
        # take observation_from_caps instead.
        members = self.morphology.graph["edges"][0::2]
        model = self.robot.model
        self._member_distance = np.zeros(len(members))
        for k, edge in enumerate(members):
            if "tendon" not in edge:
                a, b = (model.site(f"cap_{n}") for n in (edge["src"], edge["dst"]))
                if a.bodyid != b.bodyid:
                    raise ValueError(f"rod edge {edge['id']} joins caps on different bodies")
                self._member_distance[k] = np.linalg.norm(model.site_pos[a.id] - model.site_pos[b.id])
        self._cable_members = np.array([k for k, e in enumerate(members) if "tendon" in e])
        self._cable_tendons = np.array([model.tendon(members[k]["tendon"]).id for k in self._cable_members])
        self._cables_on_caps = self.morphology.spec.sites_on_axis  # tendon length = cap-to-cap distance
        self._cable_ends = np.array([(members[k]["src"], members[k]["dst"]) for k in self._cable_members])
        self._observed_caps_move = any(
            type(p).observe_caps is not Perturbation.observe_caps for p in self.perturbations
        )

    # --- observation -------------------------------------------------------------------------
    def _observe(self, caps: np.ndarray, com_xy: np.ndarray, centroid: np.ndarray | None = None) -> Any:
        """Observation from the true end caps (``centroid``: theirs, if the caller has it already)."""
        task = self.task.task_vector(com_xy)
        if self._observed_caps_move:  # the policy sees other caps than MuJoCo's: the reference path
            for pert in self.perturbations:
                caps = pert.observe_caps(caps, self.np_random)
            velocities = self.robot.cap_velocities()
            return observation_from_caps(self.obs_mode, caps, velocities, task, self.edge_index, self._edge_onehot)
        if centroid is None:
            centroid, _ = self.robot.centroid_and_lateral(caps)
        if self.obs_mode == "flat":  # written in place into one buffer, returned as a copy
            out = self._flat_buf
            np.subtract(caps, centroid, out=self._rel_view)
            out[self._n3 : 2 * self._n3] = self.robot.data.sensordata[self.robot.vel_slice]
            out[2 * self._n3 :] = task
            return out.copy()
        nodes = np.empty((self.robot.n_caps, NODE_DIM), dtype=np.float32)
        np.subtract(caps, centroid, out=nodes[:, :3])
        nodes[:, 3:6], nodes[:, 6:] = self.robot.cap_velocities(), task
        # Edges come in (a -> b, b -> a) pairs: one distance per member, written to both.
        distance = self._member_distance
        if self._cables_on_caps:
            distance[self._cable_members] = self.robot.data.ten_length[self._cable_tendons]
        else:  # cables end on off-axis sites (v1): the contract's distance is still cap to cap
            ends = caps[self._cable_ends]
            distance[self._cable_members] = np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1)
        edges = self._edge_buf.copy()
        edges[0::2, 0] = edges[1::2, 0] = distance
        return {"nodes": nodes, "edges": edges}

    def _zero_obs(self) -> Any:
        if self.obs_mode == "flat":
            return np.zeros(self.observation_space.shape, dtype=np.float32)
        assert isinstance(self.observation_space, spaces.Dict)
        return {k: np.zeros(s.shape, dtype=np.float32) for k, s in self.observation_space.spaces.items()}

    # --- gymnasium API -----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        """Random resting face and heading from the episode RNG; ``options`` may pin the task goal."""
        super().reset(seed=seed)
        self.robot.restore_model()
        for pert in self.perturbations:
            pert.reset(self, self.np_random)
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
        """Command lengths for one 20 ms control step; reward = reward_task - reward_ctrl."""
        lengths = self.robot.command_lengths(action)
        com_before, yaw_before = self._com, self._yaw
        for pert in self.perturbations:
            pert.before_step(self, self._t)
        self.robot.step(self._actuate(lengths))
        self._t += self.robot.control_dt
        failure = self.robot.failure(BLOW_UP_SPEED)
        if failure is not None:
            info = self._info(lengths, com_before, yaw_before, 0.0, 0.0)
            info["reward_alive"], info["failure"] = 0.0, failure
            return self._zero_obs(), 0.0, True, False, info
        caps = self.robot.caps()
        centroid, lateral = self.robot.centroid_and_lateral(caps)
        com_after = self.robot.com_xy()
        yaw_raw = heading(lateral, self.robot.heading_sign)
        self._yaw = yaw_before + math.remainder(yaw_raw - yaw_before, math.tau)  # unwrap
        self._com = com_after
        task = self.task
        r_task = task.reward_task(com_before, com_after, yaw_before, self._yaw)
        active = self.robot.data.actuator_length
        r_ctrl = task.control_cost(lengths, active, self.robot.nominal_length)
        r_alive = task.reward_alive()
        info = self._info(lengths, com_after, self._yaw, r_task, r_ctrl)
        info["reward_alive"], info["active_length"] = r_alive, active.copy()
        stop = task.termination(com_after, self.robot.data.qvel)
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

    def render(self) -> np.ndarray | None:
        """An RGB frame from the ``track`` camera (needs an offscreen GL: MUJOCO_GL=egl or osmesa)."""
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            from tensegrity_bench._mujoco import mujoco

            self._renderer = mujoco.Renderer(self.robot.model, height=self._size[1], width=self._size[0])
        self._renderer.update_scene(self.robot.data, camera="track")
        return self._renderer.render()

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
