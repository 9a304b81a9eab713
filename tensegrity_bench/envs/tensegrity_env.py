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

Observations (:mod:`tensegrity_bench.envs.observation`):
    ``flat``: float32 [caps - centroid (2N x 3, m), cap velocities (2N x 3, m/s), task vector (2)].
    ``graph``: Dict(``nodes`` [2N, 8] = cap position rel. centroid, velocity, task vector broadcast;
    ``edges`` [8N, 4] = cap-to-cap distance, one-hot edge type (rod, passive, active)). The static
    graph is on the env: ``edge_index`` [2, 8N], ``edge_type`` [8N], ``active_edges`` [2N] (edge
    id of each actuator, in action order).

The step itself (action mapping, perturbations, reward, ``info``, observation) is
:class:`~tensegrity_bench.envs.task_env.TaskEnv`'s, shared with the hardware env; this class adds
the MuJoCo robot, its morphology and rendering.

Perturbations (``perturbations=[("slope", 10.0), ...]``, see :mod:`tensegrity_bench.envs.perturbations`)
draw from the episode RNG and are undone at every reset.

Episodes end by the time limit that ``gymnasium.make`` adds (v0: 500 steps = 10 s). v0 episodes
terminate early only on a real failure (non-finite state, blow-up), named in ``info["failure"]``;
v1 episodes also on the task's own stop, named in ``info["termination"]`` (``success``, ``stopped``).
"""

from __future__ import annotations

import copy
import os
from collections.abc import Sequence
from typing import Any

import numpy as np

from tensegrity_bench.envs import tasks_v1 as _tasks_v1  # noqa: F401  (registers the v1 tasks)
from tensegrity_bench.envs.observation import (  # noqa: F401  (their old import path)
    EDGE_DIM,
    NODE_DIM,
    observation_from_caps,
    observation_space,
)
from tensegrity_bench.envs.robot import Robot
from tensegrity_bench.envs.task_env import BLOW_UP_SPEED, TaskEnv, resolve_version  # noqa: F401  (BLOW_UP_SPEED: its old path)
from tensegrity_bench.envs.versions import (  # noqa: F401  (their old import path)
    ENV_VERSIONS,
    EPISODE_STEPS,
    LATEST_VERSION,
    RESET_SETTLE_STEPS,
    EnvVersion,
)
from tensegrity_bench.generator.cache import load_morphology, load_morphology_file


class TensegrityEnv(TaskEnv):
    """A locomotion task on a simulated N-bar prism tensegrity (see module docstring)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}  # noqa: RUF012 (gymnasium's API)
    robot: Robot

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
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        _, env_version = resolve_version(task, version)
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
            self.morphology = load_morphology(3 if bars is None else bars, overrides, env_version.physics)
        self.bars = self.morphology.spec.bars
        super().__init__(
            Robot(self.morphology, env_version.heading_sign), task, version, obs_mode, perturbations, **task_kwargs
        )
        self.render_mode = render_mode
        self._size = (width, height)
        self._renderer: Any = None

    # --- state -------------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        """Everything the next step depends on: the robot (physics and model edits), the episode clock,
        heading and CoM, the task's and the perturbations' attributes, and the episode RNG.

        :meth:`set_state` on an env made with the same arguments, in any process, continues the
        episode bit for bit (a training checkpoint taken mid-episode resumes exactly).
        """
        return copy.deepcopy(
            {
                "robot": self.robot.get_state(),
                "t": self._t,
                "yaw": self._yaw,
                "com": self._com,
                "task": vars(self.task),
                "perturbations": [vars(p) for p in self.perturbations],
                "np_random": self.np_random.bit_generator.state,
            }
        )

    def set_state(self, state: dict[str, Any]) -> None:
        """Continue from a :meth:`get_state`."""
        if len(state["perturbations"]) != len(self.perturbations):
            raise ValueError("the state was taken on an env with other perturbations")
        state = copy.deepcopy(state)
        self.robot.set_state(state["robot"])
        self._t, self._yaw, self._com = state["t"], state["yaw"], state["com"]
        vars(self.task).update(state["task"])
        for pert, saved in zip(self.perturbations, state["perturbations"], strict=True):
            vars(pert).update(saved)
        self.np_random.bit_generator.state = state["np_random"]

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
