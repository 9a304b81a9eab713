"""Motor CAN codecs behind one small interface, with a table a vendor's codec can be added to.

The default is the MIT-mode frame the GIM4310 drivers (and many other QDD drivers) speak:

* command, 8 bytes, big-endian bit fields: position 16 bit, velocity 12, kp 12, kd 12, feed-forward
  torque 12, each a linear map of [min, max] onto the unsigned integer range;
* enter motor mode ``FF x7 FC``, exit ``FF x7 FD``, set zero ``FF x7 FE``;
* reply, 6 bytes: driver id 8 bit, position 16, velocity 12, torque (current) 12.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import can

from tensegrity_bench.registry import Registry


@dataclass(frozen=True)
class MITRanges:
    """Physical ranges of the MIT fields (config ``[codec]``)."""

    p_max: float = 12.5  # rad
    v_max: float = 65.0  # rad/s
    kp_max: float = 500.0  # N*m/rad
    kd_max: float = 5.0  # N*m*s/rad
    t_max: float = 18.0  # N*m


@dataclass(frozen=True)
class MotorState:
    """A decoded reply."""

    motor_id: int
    position: float  # rad, as the driver reports it
    velocity: float  # rad/s
    torque: float  # N*m


def float_to_uint(x: float, low: float, high: float, bits: int) -> int:
    """Clamp x to [low, high] and map it linearly onto 0 .. 2^bits - 1."""
    x = min(max(x, low), high)
    return round((x - low) * ((1 << bits) - 1) / (high - low))


def uint_to_float(u: int, low: float, high: float, bits: int) -> float:
    """Inverse of :func:`float_to_uint`."""
    return low + u * (high - low) / ((1 << bits) - 1)


class Codec:
    """What the motor bus needs from a motor protocol."""

    def enter(self, motor_id: int) -> can.Message:
        raise NotImplementedError

    def exit(self, motor_id: int) -> can.Message:
        raise NotImplementedError

    def zero(self, motor_id: int) -> can.Message:
        raise NotImplementedError

    def command(
        self, motor_id: int, position: float, velocity: float, kp: float, kd: float, torque: float
    ) -> can.Message:
        raise NotImplementedError

    def decode(self, msg: can.Message) -> MotorState | None:
        """The state in a reply frame, or None for a frame that is not a reply."""
        raise NotImplementedError


class MITCodec(Codec):
    """The MIT mini-cheetah frame layout (see module docstring)."""

    def __init__(self, ranges: MITRanges | None = None) -> None:
        self.r = ranges or MITRanges()

    @staticmethod
    def _special(motor_id: int, last: int) -> can.Message:
        return can.Message(arbitration_id=motor_id, data=bytes([0xFF] * 7 + [last]), is_extended_id=False)

    def enter(self, motor_id: int) -> can.Message:
        return self._special(motor_id, 0xFC)

    def exit(self, motor_id: int) -> can.Message:
        return self._special(motor_id, 0xFD)

    def zero(self, motor_id: int) -> can.Message:
        return self._special(motor_id, 0xFE)

    def command(
        self, motor_id: int, position: float, velocity: float, kp: float, kd: float, torque: float
    ) -> can.Message:
        r = self.r
        p = float_to_uint(position, -r.p_max, r.p_max, 16)
        v = float_to_uint(velocity, -r.v_max, r.v_max, 12)
        k = float_to_uint(kp, 0.0, r.kp_max, 12)
        d = float_to_uint(kd, 0.0, r.kd_max, 12)
        t = float_to_uint(torque, -r.t_max, r.t_max, 12)
        data = bytes([
            p >> 8, p & 0xFF,
            v >> 4, ((v & 0xF) << 4) | (k >> 8), k & 0xFF,
            d >> 4, ((d & 0xF) << 4) | (t >> 8), t & 0xFF,
        ])  # fmt: skip
        return can.Message(arbitration_id=motor_id, data=data, is_extended_id=False)

    def decode_command(self, msg: can.Message) -> tuple[float, float, float, float, float]:
        """(position, velocity, kp, kd, torque) of a command frame (the twin reads these)."""
        b, r = msg.data, self.r
        p = (b[0] << 8) | b[1]
        v = (b[2] << 4) | (b[3] >> 4)
        k = ((b[3] & 0xF) << 8) | b[4]
        d = (b[5] << 4) | (b[6] >> 4)
        t = ((b[6] & 0xF) << 8) | b[7]
        return (
            uint_to_float(p, -r.p_max, r.p_max, 16),
            uint_to_float(v, -r.v_max, r.v_max, 12),
            uint_to_float(k, 0.0, r.kp_max, 12),
            uint_to_float(d, 0.0, r.kd_max, 12),
            uint_to_float(t, -r.t_max, r.t_max, 12),
        )

    def reply(self, motor_id: int, position: float, velocity: float, torque: float) -> can.Message:
        """The frame a driver answers with (the twin sends these)."""
        r = self.r
        p = float_to_uint(position, -r.p_max, r.p_max, 16)
        v = float_to_uint(velocity, -r.v_max, r.v_max, 12)
        t = float_to_uint(torque, -r.t_max, r.t_max, 12)
        data = bytes([motor_id & 0xFF, p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (t >> 8), t & 0xFF])
        return can.Message(arbitration_id=0, data=data, is_extended_id=False)

    def decode(self, msg: can.Message) -> MotorState | None:
        b, r = msg.data, self.r
        if len(b) != 6:
            return None
        p = (b[1] << 8) | b[2]
        v = (b[3] << 4) | (b[4] >> 4)
        t = ((b[4] & 0xF) << 8) | b[5]
        return MotorState(
            b[0],
            uint_to_float(p, -r.p_max, r.p_max, 16),
            uint_to_float(v, -r.v_max, r.v_max, 12),
            uint_to_float(t, -r.t_max, r.t_max, 12),
        )


CODECS: Registry[Callable[..., Codec]] = Registry("codec")
CODECS.add("mit", MITCodec)


def register_codec(name: str, factory: Callable[..., Codec]) -> None:
    """Add a vendor codec under ``name`` (config ``[codec] name = ...``)."""
    CODECS.add(name, factory)
