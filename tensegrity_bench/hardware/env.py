"""HardwareEnv: the simulated tasks' observation/action contract on the physical robot.

Observation and action are those of ``TensegrityEnv`` (flat or graph), so a policy file runs
unchanged: end caps come from MoCap (relative to their centroid), velocities from exponentially
filtered MoCap differences, the task vector and rewards from the same Task classes (the CoM is the
end-cap centroid: every rod is symmetric). Each ``step`` waits for the next 50 Hz tick, sends the
clamped and slew-limited lengths as motor frames, and logs one JSON line: commanded and sent lengths
(m), the CAN frames sent and received, the MoCap frame, and timing. The watchdog puts the motors in
the safe state (hold or disable, by config) on stale MoCap or a CAN error and ends the episode.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Any, TextIO

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tensegrity_bench.envs.robot import heading
from tensegrity_bench.envs.tasks import make_task, task_versions
from tensegrity_bench.envs.tensegrity_env import ENV_VERSIONS, LATEST_VERSION, observation_from_caps, observation_space
from tensegrity_bench.generator.graph import EDGE_TYPES, edge_arrays
from tensegrity_bench.generator.pose import lateral_axis
from tensegrity_bench.hardware.bus import MotorBus
from tensegrity_bench.hardware.config import RobotConfig
from tensegrity_bench.hardware.mocap import MocapSource
from tensegrity_bench.hardware.safety import CommandFilter, Watchdog
from tensegrity_bench.morphology import load_morphology

CONTROL_HZ = 50.0  # paper Sec. V
VELOCITY_SMOOTHING = 0.5  # weight of the previous velocity estimate in the MoCap difference filter
FIRST_FRAME_TIMEOUT = 2.0  # s to wait for MoCap at reset


class HardwareEnv(gym.Env):
    """A tbench task on the physical robot (or its twin) behind a MotorBus and a MocapSource."""

    metadata = {"render_modes": []}  # noqa: RUF012 (gymnasium's API)

    def __init__(
        self,
        config: RobotConfig,
        motors: MotorBus,
        mocap: MocapSource,
        task: str = "tracking",
        obs_mode: str = "flat",
        log: TextIO | None = None,
        version: int | None = None,
    ) -> None:
        self.config = config
        self.version = task_versions(task)[-1] if version is None else version
        env_version = ENV_VERSIONS[min(self.version, LATEST_VERSION)]
        self.heading_sign = env_version.heading_sign
        morph = load_morphology(config.bars, physics=env_version.physics)
        self.graph = morph.graph
        self.task = make_task(task, self.version)
        self.obs_mode = obs_mode
        self.motors, self.mocap, self.log = motors, mocap, log
        self.n_caps, self.n_act = 2 * config.bars, len(morph.graph["actuators"])
        self.edge_index, self.edge_type, self.active_edges = edge_arrays(morph.graph)
        self._onehot = np.eye(len(EDGE_TYPES), dtype=np.float32)[self.edge_type]
        self.nominal = np.array([e["rest_length"] for e in (morph.graph["edges"][i] for i in self.active_edges)])
        self.length_min, self.length_max = morph.spec.active_length_min, morph.spec.active_length_max
        self.dt = 1.0 / CONTROL_HZ
        self.task.dt = self.dt
        self.filter = CommandFilter(config.length_min, config.length_max, config.slew_m_per_s, self.dt)
        self.watchdog = Watchdog(config.stale_s)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self.n_act,), dtype=np.float32)
        self.observation_space = observation_space(obs_mode, self.n_caps, len(self.edge_type))
        self.bars = config.bars
        self.timing: list[float] = []
        self.missed = 0

    # --- MoCap --------------------------------------------------------------------------------
    def _caps(self) -> tuple[np.ndarray, dict[int, list[float]]] | None:
        frame = self.mocap.latest()
        if frame is None:
            return None
        _, markers = frame
        caps = np.full((self.n_caps, 3), np.nan)
        for marker, cap in self.config.markers.items():
            if marker in markers:
                caps[cap] = markers[marker]
        if np.isnan(caps).any():
            return None
        return caps, {int(k): [round(float(x), 5) for x in v] for k, v in markers.items()}

    def _heading(self, caps: np.ndarray) -> float:
        """The task version's heading (v1: the authors', v0's + pi)."""
        return heading(lateral_axis(caps), self.heading_sign)

    def _observe(self, caps: np.ndarray) -> Any:
        task = self.task.task_vector(caps.mean(axis=0)[:2])
        return observation_from_caps(self.obs_mode, caps, self.vel, task, self.edge_index, self._onehot)

    # --- gymnasium API -----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        self.motors.enable()
        self.filter.last = None
        self.motors.command(self.filter(self.nominal))
        deadline = time.monotonic() + FIRST_FRAME_TIMEOUT
        got = self._caps()
        while got is None and time.monotonic() < deadline:
            time.sleep(0.005)
            got = self._caps()
        if got is None:
            raise RuntimeError(
                f"no complete MoCap frame within {FIRST_FRAME_TIMEOUT} s; check mocap.markers and the stream"
            )
        caps, _ = got
        self.prev_caps, self.vel = caps, np.zeros_like(caps)
        self.yaw = self._heading(caps)
        self.com = caps.mean(axis=0)[:2]
        self.task.reset(self.np_random, self.com, self.yaw, options or {})
        self.next_tick = time.monotonic() + self.dt
        self.start = time.monotonic()
        info = {"com_xy": self.com.copy(), "start_xy": self.task.start_xy.copy(), "yaw": self.yaw, **self.task.info()}
        return self._observe(caps), info

    def safe_state(self) -> None:
        """Hold or disable the motors, as the config says."""
        if self.config.on_fault == "disable":
            self.motors.disable()
        else:
            self.motors.hold()

    def step(self, action: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        now = time.monotonic()
        if now < self.next_tick:
            time.sleep(self.next_tick - now)
        tick = time.monotonic()
        late = tick - self.next_tick
        self.timing.append(late)
        if late > self.dt:
            self.missed += 1
        self.next_tick += self.dt * max(1, math.ceil(late / self.dt)) if late > self.dt else self.dt
        a = np.clip(np.nan_to_num(np.asarray(action, dtype=float), nan=0.0), -1.0, 1.0)
        commanded = self.length_min + (a + 1.0) * 0.5 * (self.length_max - self.length_min)
        self.motors.poll()
        got = self._caps()
        silent = self.motors.silent(tick, self.config.reply_timeout_s)
        fault = self.watchdog.check(tick, self.mocap.received, self.motors.error, silent)
        sent_lengths = None
        if fault is None and got is not None:
            sent_lengths = self.filter(commanded)
            self.motors.command(sent_lengths)
        else:
            self.safe_state()
        info: dict[str, Any] = {"cmd_length": commanded, "start_xy": self.task.start_xy.copy(), **self.task.info()}
        reward, terminated = 0.0, fault is not None
        if got is not None:
            caps, markers = got
            step_dt = max(tick - getattr(self, "_last_tick", tick - self.dt), 1e-3)
            self.vel = VELOCITY_SMOOTHING * self.vel + (1 - VELOCITY_SMOOTHING) * (caps - self.prev_caps) / step_dt
            self.prev_caps = caps
            com, yaw_raw = caps.mean(axis=0)[:2], self._heading(caps)
            yaw = self.yaw + math.remainder(yaw_raw - self.yaw, math.tau)
            r_task = self.task.reward_task(self.com, com, self.yaw, yaw)
            # No length feedback from the motors: v1's servo error is taken against the sent lengths.
            sent = commanded if sent_lengths is None else sent_lengths
            r_ctrl = self.task.control_cost(commanded, sent, self.nominal)
            reward = r_task + self.task.reward_alive() - r_ctrl
            self.com, self.yaw = com, yaw
            obs = self._observe(caps)
        else:
            markers, obs = {}, self._observe(self.prev_caps)
            r_task = r_ctrl = 0.0
        self._last_tick = tick
        info.update(com_xy=self.com.copy(), yaw=self.yaw, reward_task=r_task, reward_ctrl=r_ctrl)
        if fault is not None:
            info["failure"] = fault
        self._log(tick, commanded, sent_lengths, markers, late, fault)
        return obs, float(reward), terminated, False, info

    def _log(
        self, tick: float, commanded: np.ndarray, sent: np.ndarray | None, markers: dict, late: float, fault: str | None
    ) -> None:
        frames_out, frames_in = self.motors.take_log()
        if self.log is None:
            return
        record = {
            "t": round(tick - self.start, 5),
            "late_ms": round(late * 1000, 3),
            "cmd_length": [round(float(x), 5) for x in commanded],
            "sent_length": None if sent is None else [round(float(x), 5) for x in sent],
            "can_tx": frames_out,
            "can_rx": frames_in,
            "mocap": markers,
            "fault": fault,
        }
        self.log.write(json.dumps(record) + "\n")

    def close(self) -> None:
        self.safe_state()
        if self.log is not None:
            self.log.flush()


def open_log(path: Path) -> TextIO:
    """The JSON-lines step log (appended to)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    return path.open("a")
