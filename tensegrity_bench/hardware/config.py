"""robot.toml: the hardware adapter's configuration, validated in full before anything is sent.

See ``examples/robot.toml`` and the README for every field. The tables are pydantic models with
no unknown keys (``[saftey]`` or ``slew_m_per_sec`` is an error, not a silent default), strict
types and finite numbers; gains above the codec's range are refused rather than clamped. A bad
file raises :class:`HardwareConfigError` with one line naming the field and what is allowed.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

import can
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from tensegrity_bench.hardware.codec import CODECS, MITRanges
from tensegrity_bench.validation import problem


class HardwareConfigError(ValueError):
    """A robot.toml that cannot be used (one-line message)."""


@dataclass(frozen=True)
class MotorConfig:
    """One active cable's motor."""

    cable: str  # actuator name of the morphology, e.g. motor_0_2
    can_id: int  # 11-bit arbitration id
    direction: float  # +1 or -1: the sign of angle per shortening of the cable
    spool_radius: float  # m
    gear: float  # output turns per rotor turn inverse (10 for 10:1)
    l_zero: float  # m, cable length at angle 0 (set by `tbench hw zero`)
    rotor_angle: bool  # the driver takes rotor angle (gear x output angle)
    kp: float  # N*m/rad, position gain sent with every command
    kd: float  # N*m*s/rad

    def angle_of(self, length: float) -> float:
        """Driver angle (rad) for a cable length (m): theta_out = direction (L_zero - L) / r."""
        out = self.direction * (self.l_zero - length) / self.spool_radius
        return self.gear * out if self.rotor_angle else out

    def length_of(self, angle: float) -> float:
        """Cable length (m) for a driver angle (rad): the inverse of angle_of."""
        out = angle / self.gear if self.rotor_angle else angle
        return self.l_zero - self.direction * out * self.spool_radius


@dataclass(frozen=True)
class RobotConfig:
    """The whole file."""

    bars: int
    interface: str
    channel: str
    bitrate: int
    codec: str
    ranges: MITRanges
    motors: tuple[MotorConfig, ...]
    mocap_source: str  # "udp" or "csv"
    mocap_port: int
    mocap_path: str
    markers: dict[int, int]  # marker id -> end-cap index
    stale_s: float
    reply_timeout_s: float  # s without a CAN reply from a commanded motor that trips the watchdog
    length_min: float
    length_max: float
    slew_m_per_s: float
    on_fault: str  # "hold" or "disable"
    log: str
    extra: dict[str, Any] = field(default_factory=dict)


class _Table(BaseModel):
    """A robot.toml table: no unknown keys (a typo is an error), strict types, finite numbers."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)


Positive = Annotated[float, Field(gt=0)]


class _RobotT(_Table):
    bars: int = Field(3, ge=3, le=12)


class _CanT(_Table):
    interface: str
    channel: str | int = "can0"
    bitrate: int = Field(1_000_000, gt=0)


class _CodecT(_Table):
    name: str = "mit"
    p_max: Positive = MITRanges().p_max
    v_max: Positive = MITRanges().v_max
    kp_max: Positive = MITRanges().kp_max
    kd_max: Positive = MITRanges().kd_max
    t_max: Positive = MITRanges().t_max


class _MotorT(_Table):
    cable: str
    id: int = Field(ge=0, le=0x7FF, description="an 11-bit CAN id (0-2047)")
    direction: Literal[1, -1] = 1
    spool_radius: Positive
    gear: Positive = 10.0
    l_zero: Positive
    rotor_angle: bool = False
    kp: float = Field(20.0, ge=0)
    kd: float = Field(1.0, ge=0)


class _MocapT(_Table):
    source: Literal["udp", "csv"] = "udp"
    port: int = Field(9870, ge=1, le=65535)
    path: str = ""
    markers: dict[str, int]


class _SafetyT(_Table):
    length_min: Positive = 0.1
    length_max: Positive = 0.8
    slew_m_per_s: Positive = 0.3
    stale_s: Positive = 0.1
    reply_timeout_s: Positive = 0.1
    on_fault: Literal["hold", "disable"] = "hold"


class _LogT(_Table):
    path: str = ""  # "": beside the trial's results file (<results>.log.jsonl)


class _FileT(_Table):
    robot: _RobotT = Field(default_factory=_RobotT)
    can: _CanT
    codec: _CodecT = Field(default_factory=_CodecT)
    motor: list[_MotorT] = Field(default_factory=list)
    mocap: _MocapT
    safety: _SafetyT = Field(default_factory=_SafetyT)
    log: _LogT = Field(default_factory=_LogT)


def load_config(path: Path, actuators: list[str] | None = None) -> RobotConfig:
    """Read and validate robot.toml; ``actuators`` (the morphology's) must each have one motor."""
    if not path.is_file():
        raise HardwareConfigError(f"robot config {path} does not exist")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise HardwareConfigError(f"{path} is not valid TOML ({err})") from None
    try:
        table = _FileT.model_validate(raw)
    except ValidationError as err:
        said = problem(err, "is not a robot.toml key", _FileT, " (examples/robot.toml has them all)")
        raise HardwareConfigError(f"{path}: {said}") from None
    bars, interface, codec = table.robot.bars, table.can.interface, table.codec.name
    if interface not in can.VALID_INTERFACES:
        raise HardwareConfigError(
            f"can.interface {interface!r} is unknown; python-can knows {', '.join(sorted(can.VALID_INTERFACES))}"
        )
    if codec not in CODECS:
        raise HardwareConfigError(f"codec.name {codec!r} is unknown; registered: {', '.join(sorted(CODECS))}")
    limits = table.codec
    ranges = MITRanges(limits.p_max, limits.v_max, limits.kp_max, limits.kd_max, limits.t_max)
    motors = []
    for k, m in enumerate(table.motor):
        for gain, value, top in (("kp", m.kp, limits.kp_max), ("kd", m.kd, limits.kd_max)):
            if value > top:  # the codec would clamp it without a word
                raise HardwareConfigError(f"motor[{k}].{gain} = {value} exceeds codec.{gain}_max = {top}")
        motors.append(
            MotorConfig(m.cable, m.id, float(m.direction), m.spool_radius, m.gear, m.l_zero, m.rotor_angle, m.kp, m.kd)
        )
    ids = [m.can_id for m in motors]
    dupes = sorted({i for i in ids if ids.count(i) > 1})
    if dupes:
        raise HardwareConfigError(f"motor id {dupes[0]} is used by more than one motor")
    cables = [m.cable for m in motors]
    if len(set(cables)) != len(cables):
        raise HardwareConfigError("two motors drive the same cable")
    if actuators is not None:
        missing = [a for a in actuators if a not in cables]
        if missing:
            raise HardwareConfigError(f"no motor for cable {missing[0]} (every active cable needs one [[motor]])")
        unknown = [c for c in cables if c not in actuators]
        if unknown:
            raise HardwareConfigError(f"motor cable {unknown[0]!r} is not an active cable of prism{bars}")
    try:
        markers = {int(k): v for k, v in table.mocap.markers.items()}
    except ValueError:
        raise HardwareConfigError("mocap.markers maps marker ids to end-cap indices (integers)") from None
    caps = set(markers.values())
    missing_caps = sorted(set(range(2 * bars)) - caps)
    if missing_caps:
        raise HardwareConfigError(f"mocap.markers has no marker for end cap {missing_caps[0]} (needs 0-{2 * bars - 1})")
    safety = table.safety
    if not safety.length_min < safety.length_max:
        raise HardwareConfigError(
            f"safety.length_min must be below length_max, got {safety.length_min}, {safety.length_max}"
        )
    return RobotConfig(
        bars=bars,
        interface=interface,
        channel=str(table.can.channel),
        bitrate=table.can.bitrate,
        codec=codec,
        ranges=ranges,
        motors=tuple(motors),
        mocap_source=table.mocap.source,
        mocap_port=table.mocap.port,
        mocap_path=table.mocap.path,
        markers=markers,
        stale_s=safety.stale_s,
        reply_timeout_s=safety.reply_timeout_s,
        length_min=safety.length_min,
        length_max=safety.length_max,
        slew_m_per_s=safety.slew_m_per_s,
        on_fault=safety.on_fault,
        log=table.log.path,
    )
