"""HardwareRobot: the physical robot behind the env's robot interface (CAN motors, MoCap, safety, log).

It is what :class:`~tensegrity_bench.envs.robot.Robot` is to MuJoCo: state and actuation, no
rewards. The model it runs (nominal lengths from the ``home`` keyframe, length range, control
period, graph) is the same MJCF the simulation compiles. One ``step``:

1. the watchdog is asked first (stale MoCap, a CAN error, a silent motor; a non-finite command is a
   fault too): on a fault the motors go to the safe state (hold or disable, by config), nothing is
   sent and the step returns at once, its reason in :meth:`failure`;
2. otherwise the clamped and slew-limited lengths are sent as motor frames at once;
3. it waits for the next control tick (``control_dt`` after the last), reads the motors' replies and
   the newest MoCap frame: end caps, velocities as exponentially filtered MoCap differences;
4. it logs one JSON line: commanded and sent lengths (m), the CAN frames sent and received, the
   MoCap frame, the tick's lateness and the fault.

A tick with no new complete MoCap frame keeps the last caps and velocities (the watchdog trips
once they are older than ``stale_s``); velocities are differences over the frames' own timestamps.
The CoM is the end-cap centroid (every rod is symmetric). Joint speeds for a task's
stop-termination (v1 turning: standing still) are estimated per rod from its two caps (centre
velocity and the angular velocity across the rod; the spin about its own axis is invisible to
MoCap), so near the threshold the stop can fall a step earlier or later than MuJoCo's exact joint
velocities would put it. The actual cable lengths are those the motors report, or the sent ones
until every motor has answered.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from typing import Any, TextIO

import numpy as np

from tensegrity_bench.envs.geometry import CapFrame, member_ends, rod_ends
from tensegrity_bench.envs.robot import Robot
from tensegrity_bench.envs.versions import EnvVersion
from tensegrity_bench.generator.cache import load_morphology
from tensegrity_bench.hardware.bus import MotorBus
from tensegrity_bench.hardware.config import RobotConfig
from tensegrity_bench.hardware.mocap import MocapSource
from tensegrity_bench.hardware.safety import CommandFilter, Watchdog

VELOCITY_SMOOTHING = 0.5  # weight of the previous velocity estimate in the MoCap difference filter
FIRST_FRAME_TIMEOUT = 2.0  # s to wait for MoCap at reset


class HardwareRobot(CapFrame):
    """A physical N-bar prism behind a MotorBus and a MocapSource (see module docstring)."""

    def __init__(
        self,
        config: RobotConfig,
        motors: MotorBus,
        mocap: MocapSource,
        env_version: EnvVersion,
        log: TextIO | None = None,
        clock: Callable[[], float] = time.monotonic,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        super().__init__(config.bars)
        self.morphology = load_morphology(config.bars, physics=env_version.physics)
        model = Robot(self.morphology, env_version.heading_sign)
        self.graph = model.graph
        self.bars, self.n_caps, self.n_act = model.bars, model.n_caps, model.n_act
        self.control_dt = model.control_dt
        self.heading_sign = model.heading_sign
        self.nominal_length = model.nominal_length
        self.length_min, self.length_max = model.length_min, model.length_max
        self.config, self.motors, self.mocap, self.log = config, motors, mocap, log
        self.clock, self.sleep = clock, sleep
        self.filter = CommandFilter(config.length_min, config.length_max, config.slew_m_per_s, self.control_dt)
        self.watchdog = Watchdog(config.stale_s)
        self._members, self._rods = member_ends(self.graph), rod_ends(self.graph)
        self.timing: list[float] = []  # s each tick came late
        self.missed = 0  # ticks later than a whole control period
        self._caps = np.zeros((self.n_caps, 3))
        self._vel = np.zeros((self.n_caps, 3))
        self._fault: str | None = None
        self._moved = False  # whether this episode has a velocity estimate yet
        self._sent: np.ndarray | None = None
        self._next_tick = self._start = 0.0
        self._stamp = 0.0  # MoCap timestamp of the caps held, s

    # --- MoCap --------------------------------------------------------------------------------
    def _read_caps(self) -> tuple[float, np.ndarray, dict[int, list[float]]] | None:
        """The newest frame's timestamp, end caps and markers (as logged), or None without a complete frame."""
        frame = self.mocap.latest()
        if frame is None:
            return None
        stamp, markers = frame
        caps = np.full((self.n_caps, 3), np.nan)
        for marker, cap in self.config.markers.items():
            if marker in markers:
                caps[cap] = markers[marker]
        if np.isnan(caps).any():
            return None
        return float(stamp), caps, {int(k): [round(float(x), 5) for x in v] for k, v in markers.items()}

    # --- state -------------------------------------------------------------------------------
    def caps(self) -> np.ndarray:
        """(2N, 3) end caps from the newest complete MoCap frame, m."""
        return self._caps

    def cap_velocities(self) -> np.ndarray:
        """(2N, 3) filtered MoCap velocities, m/s."""
        return self._vel

    def com_xy(self) -> np.ndarray:
        """The end-cap centroid on the ground plane, m."""
        return self._caps.mean(axis=0)[:2]

    def speeds(self) -> np.ndarray:
        """Per rod: centre velocity (3, m/s) and angular velocity across the rod (3, rad/s)."""
        a, b = self._rods[:, 0], self._rods[:, 1]
        centre = 0.5 * (self._vel[a] + self._vel[b])
        axis = self._caps[b] - self._caps[a]
        omega = np.cross(axis, self._vel[b] - self._vel[a]) / np.sum(axis * axis, axis=1, keepdims=True)
        return np.concatenate([centre, omega], axis=1).ravel()

    def active_lengths(self) -> np.ndarray:
        """(A,) cable lengths the motors report, m, or the sent ones until every motor has answered."""
        measured = self.motors.measured_lengths()
        if measured is not None:
            return measured
        return (self.nominal_length if self._sent is None else self._sent).copy()

    def member_distances(self, caps: np.ndarray) -> np.ndarray:
        """(M,) cap-to-cap distance of each graph member, m."""
        return np.linalg.norm(caps[self._members[:, 1]] - caps[self._members[:, 0]], axis=1)

    def failure(self, max_speed: float) -> str | None:
        """The fault that ended the trial (the watchdog's, or a non-finite command), or None."""
        return self._fault

    def restore_model(self) -> None:
        """Nothing to undo: a physical robot's model is not edited."""

    # --- actuation ---------------------------------------------------------------------------
    def safe_state(self) -> None:
        """Hold or disable the motors, as the config says."""
        if self.config.on_fault == "disable":
            self.motors.disable()
        else:
            self.motors.hold()

    def reset(self, rng: np.random.Generator, settle_steps: int, settle_lengths: np.ndarray | None = None) -> None:
        """Enable the motors at the nominal lengths and wait for the first complete MoCap frame.

        The robot starts where it stands: the simulation's settling hold (``settle_steps``,
        ``settle_lengths``) is not replayed on hardware. A tripped watchdog stays tripped: after a
        fault the robot needs looking at and a new env, not a reset.
        """
        if self.watchdog.reason is not None:
            raise RuntimeError(f"the watchdog tripped ({self.watchdog.reason}); check the robot and start a new trial")
        self.motors.enable()
        self.filter.last = None
        self._fault, self._sent = None, None
        self.motors.command(self.filter(self.nominal_length))
        deadline = self.clock() + FIRST_FRAME_TIMEOUT
        got = self._read_caps()
        while got is None and self.clock() < deadline:
            self.sleep(0.005)
            got = self._read_caps()
        if got is None:
            raise RuntimeError(
                f"no complete MoCap frame within {FIRST_FRAME_TIMEOUT} s; check mocap.markers and the stream"
            )
        self._stamp, self._caps = got[0], got[1]
        self._vel, self._moved = np.zeros((self.n_caps, 3)), False
        self._start = self.clock()
        self._next_tick = self._start + self.control_dt

    def step(self, lengths: np.ndarray) -> None:
        """Send ``lengths`` now, wait for the next tick and read the state it brought (module docstring)."""
        self.motors.poll()  # replies that came in while the policy ran count for the silence check
        now = self.clock()
        fault = self.watchdog.check(
            now, self.mocap.received, self.motors.error, self.motors.silent(now, self.config.reply_timeout_s)
        )
        if fault is None and not np.all(np.isfinite(lengths)):
            fault = "non-finite command"
        if fault is not None:
            self._fault = fault
            self.safe_state()
            self._log(now, lengths, None, {}, 0.0, fault)
            return
        self._sent = sent = self.filter(lengths)
        self.motors.command(sent)
        if now < self._next_tick:
            self.sleep(self._next_tick - now)
        tick = self.clock()
        late = tick - self._next_tick
        self.timing.append(late)
        if late > self.control_dt:
            self.missed += 1
            self._next_tick += self.control_dt * math.ceil(late / self.control_dt)
        else:
            self._next_tick += self.control_dt
        self.motors.poll()
        got = self._read_caps()
        markers: dict[int, list[float]] = {}
        if got is not None:
            stamp, caps, markers = got
            if stamp > self._stamp:  # a new frame: velocity over the frames' own time apart
                fresh = (caps - self._caps) / (stamp - self._stamp)
                if self._moved:
                    self._vel = VELOCITY_SMOOTHING * self._vel + (1 - VELOCITY_SMOOTHING) * fresh
                else:  # the first difference of an episode: nothing to smooth with (zero would halve it)
                    self._vel, self._moved = fresh, True
                self._stamp, self._caps = stamp, caps
        self._log(tick, lengths, sent, markers, late, None)

    def _log(
        self,
        tick: float,
        commanded: np.ndarray,
        sent: np.ndarray | None,
        markers: dict[int, list[float]],
        late: float,
        fault: str | None,
    ) -> None:
        frames_out, frames_in = self.motors.take_log()
        if self.log is None:
            return
        record: dict[str, Any] = {
            "t": round(tick - self._start, 5),
            "late_ms": round(late * 1000, 3),
            "cmd_length": [round(float(x), 5) if math.isfinite(x) else None for x in commanded],
            "sent_length": None if sent is None else [round(float(x), 5) for x in sent],
            "can_tx": frames_out,
            "can_rx": frames_in,
            "mocap": markers,
            "fault": fault,
        }
        self.log.write(json.dumps(record) + "\n")

    def close(self) -> None:
        """Leave the motors in the safe state and flush the log."""
        self.safe_state()
        if self.log is not None:
            self.log.flush()
