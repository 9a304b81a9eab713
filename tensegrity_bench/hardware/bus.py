"""The motor bus: lengths -> motor frames over python-can, replies -> states; enable, hold, disable.

Every frame sent and received is kept for the step log (arbitration id and data as hex).
"""

from __future__ import annotations

import time
from typing import Any

import can
import numpy as np

from tensegrity_bench.hardware.codec import CODECS, Codec, MotorState
from tensegrity_bench.hardware.config import RobotConfig


def open_bus(config: RobotConfig, channel: str | None = None) -> can.BusABC:
    """A python-can bus from the config (``channel`` overrides, e.g. for the twin's virtual bus)."""
    kwargs: dict[str, Any] = {"interface": config.interface, "channel": channel or config.channel}
    if config.interface != "virtual":
        kwargs["bitrate"] = config.bitrate
    return can.Bus(**kwargs)


def frame_record(msg: can.Message) -> dict[str, str]:
    """A frame as logged: arbitration id and data as hex."""
    return {"id": f"0x{msg.arbitration_id:03x}", "data": bytes(msg.data).hex()}


class MotorBus:
    """Commands the motors of one robot in actuator order."""

    def __init__(
        self, config: RobotConfig, bus: can.BusABC | None, actuators: list[str], dry_run: bool = False
    ) -> None:
        by_cable = {m.cable: m for m in config.motors}
        self.motors = [by_cable[a] for a in actuators]
        self.codec: Codec = CODECS[config.codec](config.ranges)
        self.bus = bus
        self.dry_run = dry_run
        self.sent: list[dict[str, str]] = []
        self.received: list[dict[str, str]] = []
        self.states: dict[int, MotorState] = {}
        self.error: str | None = None
        self.last_lengths: np.ndarray | None = None
        self.first_command: float | None = None  # monotonic time of the first position command
        self.replied: dict[int, float] = {}  # motor id -> monotonic time of its latest decoded reply

    def _send(self, msg: can.Message) -> None:
        self.sent.append(frame_record(msg))
        if self.dry_run or self.bus is None:
            return
        try:
            self.bus.send(msg, timeout=0.01)
        except can.CanError as err:
            self.error = str(err).splitlines()[0] if str(err) else type(err).__name__
        if getattr(self.bus, "state", can.BusState.ACTIVE) == can.BusState.ERROR:
            self.error = "bus-off / error passive"

    def enable(self) -> None:
        for m in self.motors:
            self._send(self.codec.enter(m.can_id))

    def disable(self) -> None:
        for m in self.motors:
            self._send(self.codec.exit(m.can_id))

    def zero(self) -> None:
        for m in self.motors:
            self._send(self.codec.zero(m.can_id))

    def command(self, lengths: np.ndarray) -> None:
        """One MIT command per motor: position from length, zero velocity and torque, config gains."""
        for m, length in zip(self.motors, lengths, strict=True):
            self._send(self.codec.command(m.can_id, m.angle_of(float(length)), 0.0, m.kp, m.kd, 0.0))
        self.last_lengths = np.asarray(lengths, dtype=float).copy()
        if self.first_command is None:
            self.first_command = time.monotonic()

    def silent(self, now: float, limit_s: float) -> list[str]:
        """Cables whose motor has not answered for more than ``limit_s`` since it was first commanded.

        A motor in MIT mode answers every command with its state; silence means an unpowered,
        unplugged or misaddressed motor, or no robot on the bus at all. Nothing is silent in a dry
        run or before the first command.
        """
        if self.bus is None or self.dry_run or self.first_command is None:
            return []
        return [m.cable for m in self.motors if now - self.replied.get(m.can_id, self.first_command) > limit_s]

    def measured_lengths(self) -> np.ndarray | None:
        """Cable lengths (m, actuator order) from every motor's latest reply, or None until each has answered."""
        if any(m.can_id not in self.states for m in self.motors):
            return None
        return np.array([m.length_of(self.states[m.can_id].position) for m in self.motors])

    def hold(self) -> None:
        """The safe state 'hold': command every motor to stay where it was last told to be."""
        if self.last_lengths is not None:
            self.command(self.last_lengths)

    def poll(self) -> None:
        """Read every pending reply without blocking."""
        if self.bus is None or self.dry_run:
            return
        while True:
            try:
                msg = self.bus.recv(timeout=0)
            except can.CanError as err:
                self.error = str(err).splitlines()[0] if str(err) else type(err).__name__
                return
            if msg is None:
                return
            self.received.append(frame_record(msg))
            state = self.codec.decode(msg)
            if state is not None:
                self.states[state.motor_id] = state
                self.replied[state.motor_id] = time.monotonic()

    def take_log(self) -> tuple[list[dict[str, str]], list[dict[str, str]]]:
        """Frames sent and received since the last call."""
        sent, received = self.sent, self.received
        self.sent, self.received = [], []
        return sent, received
