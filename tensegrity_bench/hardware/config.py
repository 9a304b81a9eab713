"""robot.toml: the hardware adapter's configuration, validated in full before anything is sent.

See ``examples/robot.toml`` and the README for every field. A bad file raises
:class:`HardwareConfigError` with one line naming the field and what is allowed.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import can

from tensegrity_bench.hardware.codec import CODECS, MITRanges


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
    length_min: float
    length_max: float
    slew_m_per_s: float
    on_fault: str  # "hold" or "disable"
    log: str
    extra: dict[str, Any] = field(default_factory=dict)


def _get(table: dict[str, Any], key: str, where: str, kind: type | tuple[type, ...], default: Any = ...) -> Any:
    if key not in table:
        if default is ...:
            raise HardwareConfigError(f"{where}.{key} is missing")
        return default
    value = table[key]
    if isinstance(value, bool) and bool not in (kind if isinstance(kind, tuple) else (kind,)):
        raise HardwareConfigError(f"{where}.{key} must be {kind}, got {value!r}")
    if not isinstance(value, kind):
        raise HardwareConfigError(f"{where}.{key} has the wrong type: {value!r}")
    return value


def load_config(path: Path, actuators: list[str] | None = None) -> RobotConfig:
    """Read and validate robot.toml; ``actuators`` (the morphology's) must each have one motor."""
    if not path.is_file():
        raise HardwareConfigError(f"robot config {path} does not exist")
    try:
        raw = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise HardwareConfigError(f"{path} is not valid TOML ({err})") from None
    robot = raw.get("robot", {})
    bars = _get(robot, "bars", "robot", int, 3)
    can_t = raw.get("can", {})
    interface = _get(can_t, "interface", "can", str)
    if interface not in can.VALID_INTERFACES:
        raise HardwareConfigError(
            f"can.interface {interface!r} is unknown; python-can knows {', '.join(sorted(can.VALID_INTERFACES))}"
        )
    codec_t = raw.get("codec", {})
    codec = _get(codec_t, "name", "codec", str, "mit")
    if codec not in CODECS:
        raise HardwareConfigError(f"codec.name {codec!r} is unknown; registered: {', '.join(sorted(CODECS))}")
    ranges = MITRanges(
        **{
            k: float(_get(codec_t, k, "codec", (int, float), getattr(MITRanges(), k)))
            for k in ("p_max", "v_max", "kp_max", "kd_max", "t_max")
        }
    )
    motors = []
    for k, m in enumerate(raw.get("motor", [])):
        where = f"motor[{k}]"
        can_id = _get(m, "id", where, int)
        if not 0 <= can_id <= 0x7FF:
            raise HardwareConfigError(f"{where}.id must be an 11-bit CAN id (0-2047), got {can_id}")
        direction = _get(m, "direction", where, (int, float), 1)
        if direction not in (1, -1):
            raise HardwareConfigError(f"{where}.direction must be 1 or -1, got {direction}")
        radius = float(_get(m, "spool_radius", where, (int, float)))
        if not radius > 0:
            raise HardwareConfigError(f"{where}.spool_radius must be > 0 m, got {radius}")
        motors.append(
            MotorConfig(
                cable=_get(m, "cable", where, str),
                can_id=can_id,
                direction=float(direction),
                spool_radius=radius,
                gear=float(_get(m, "gear", where, (int, float), 10.0)),
                l_zero=float(_get(m, "l_zero", where, (int, float))),
                rotor_angle=_get(m, "rotor_angle", where, bool, False),
                kp=float(_get(m, "kp", where, (int, float), 20.0)),
                kd=float(_get(m, "kd", where, (int, float), 1.0)),
            )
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
    mocap = raw.get("mocap", {})
    source = _get(mocap, "source", "mocap", str, "udp")
    if source not in ("udp", "csv"):
        raise HardwareConfigError(f"mocap.source must be 'udp' or 'csv', got {source!r}")
    markers_raw = _get(mocap, "markers", "mocap", dict)
    try:
        markers = {int(k): int(v) for k, v in markers_raw.items()}
    except (TypeError, ValueError):
        raise HardwareConfigError("mocap.markers maps marker ids to end-cap indices (integers)") from None
    caps = set(markers.values())
    missing_caps = sorted(set(range(2 * bars)) - caps)
    if missing_caps:
        raise HardwareConfigError(f"mocap.markers has no marker for end cap {missing_caps[0]} (needs 0-{2 * bars - 1})")
    safety = raw.get("safety", {})
    lmin = float(_get(safety, "length_min", "safety", (int, float), 0.1))
    lmax = float(_get(safety, "length_max", "safety", (int, float), 0.8))
    if not 0 < lmin < lmax:
        raise HardwareConfigError(f"safety.length_min must be in (0, length_max), got {lmin}, {lmax}")
    slew = float(_get(safety, "slew_m_per_s", "safety", (int, float), 0.3))
    stale = float(_get(safety, "stale_s", "safety", (int, float), 0.1))
    on_fault = _get(safety, "on_fault", "safety", str, "hold")
    if on_fault not in ("hold", "disable"):
        raise HardwareConfigError(f"safety.on_fault must be 'hold' or 'disable', got {on_fault!r}")
    if not (slew > 0 and stale > 0 and math.isfinite(slew) and math.isfinite(stale)):
        raise HardwareConfigError("safety.slew_m_per_s and safety.stale_s must be > 0")
    return RobotConfig(
        bars=bars,
        interface=interface,
        channel=str(_get(can_t, "channel", "can", (str, int), "can0")),
        bitrate=_get(can_t, "bitrate", "can", int, 1_000_000),
        codec=codec,
        ranges=ranges,
        motors=tuple(motors),
        mocap_source=source,
        mocap_port=_get(mocap, "port", "mocap", int, 9870),
        mocap_path=_get(mocap, "path", "mocap", str, ""),
        markers=markers,
        stale_s=stale,
        length_min=lmin,
        length_max=lmax,
        slew_m_per_s=slew,
        on_fault=on_fault,
        log=_get(raw.get("log", {}), "path", "log", str, "hw-log.jsonl"),
    )
