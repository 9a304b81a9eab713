"""HardwareEnv: a tbench task on the physical robot (or its twin), with the simulation's own step.

The env is :class:`~tensegrity_bench.envs.task_env.TaskEnv` over a
:class:`~tensegrity_bench.hardware.robot.HardwareRobot`: the action mapping, reward, ``info``,
termination and observation are the simulated env's code, so a policy file runs unchanged and the
rewards and metrics equal the simulation's on the same state stream (a test holds them to it). The
robot adds the 50 Hz tick (the model's control period), the safety filter, the watchdog and the
JSON-lines step log (see its module docstring).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TextIO

from tensegrity_bench.envs import tasks_v1 as _tasks_v1  # noqa: F401  (registers the v1 tasks)
from tensegrity_bench.envs.task_env import TaskEnv, resolve_version
from tensegrity_bench.hardware.bus import MotorBus
from tensegrity_bench.hardware.config import RobotConfig
from tensegrity_bench.hardware.mocap import MocapSource
from tensegrity_bench.hardware.robot import HardwareRobot


class HardwareEnv(TaskEnv):
    """A tbench task on the physical robot (or its twin) behind a MotorBus and a MocapSource."""

    metadata = {"render_modes": []}  # noqa: RUF012 (gymnasium's API)
    robot: HardwareRobot

    def __init__(
        self,
        config: RobotConfig,
        motors: MotorBus,
        mocap: MocapSource,
        task: str = "tracking",
        obs_mode: str = "flat",
        log: TextIO | None = None,
        version: int | None = None,
        **task_kwargs: Any,
    ) -> None:
        _, env_version = resolve_version(task, version)
        robot = HardwareRobot(config, motors, mocap, env_version, log)
        super().__init__(robot, task, version, obs_mode, **task_kwargs)
        self.config = config
        self.bars = config.bars

    def safe_state(self) -> None:
        """Hold or disable the motors, as the config says."""
        self.robot.safe_state()

    def close(self) -> None:
        """Leave the motors in the safe state and flush the log."""
        self.robot.close()


def open_log(path: Path) -> TextIO:
    """The JSON-lines step log (appended to)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    return path.open("a")
