"""The declarative prism-family spec: defaults from ``generators/prism.toml``, typed and validated.

Every physical parameter of a generated robot lives in one TOML file (the paper's family). A
:class:`PrismSpec` is that file's ``[prism]`` table, checked field by field, with per-call overrides
(``tbench generate --set prestress=150``) applied on top.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

MIN_BARS = 3  # a 2-bar "prism" has no polygon faces
MAX_BARS = 12  # the range; larger N gives rings shorter than the command range
PHYSICS = ("v1", "v0")  # physics variants of a family TOML, default first (v1: the authors' released code)


class SpecError(ValueError):
    """A spec value is missing, of the wrong type or outside its allowed range (one-line message)."""


def family_dir() -> Path:
    """The folder holding the family TOML files: packaged copy first, else the source checkout."""
    packaged = Path(__file__).resolve().parent.parent / "_families"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parents[2] / "generators"


@dataclass(frozen=True)
class PrismSpec:
    """All parameters of one N-bar prism robot; see ``generators/prism.toml`` for units and sources."""

    bars: int
    rod_length: float
    rod_radius: float
    rod_mass: float
    cap_radius: float
    cap_mass: float
    motor_mass: float
    motor_inset: float
    lateral_width: float
    prestress: float
    passive_stiffness: float
    passive_damping: float
    active_length_min: float
    active_length_max: float
    servo_gain: float
    servo_damping: float
    servo_force_max: float
    servo_filter_tau: float
    motor_noload_speed: float
    motor_force_floor: float
    cable_site_offset: float
    cable_site_inset: float
    friction: tuple[float, float, float]
    timestep: float
    substeps: int
    settle_time: float

    def __post_init__(self) -> None:
        _validate(self)

    @property
    def control_dt(self) -> float:
        """Seconds per control step (timestep x substeps; 20 ms = 50 Hz by default)."""
        return self.timestep * self.substeps

    @property
    def sites_on_axis(self) -> bool:
        """Cables end at the cap centres (v0) rather than on sites off the rod axis (v1)."""
        return self.cable_site_offset == 0 and self.cable_site_inset == 0

    @property
    def rod_total_mass(self) -> float:
        """kg per rod including both end caps and both motor housings."""
        return self.rod_mass + 2 * self.cap_mass + 2 * self.motor_mass

    def replace(self, **changes: Any) -> PrismSpec:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


_FIELDS = {f.name: f for f in dataclasses.fields(PrismSpec)}

# (lower, upper, lower inclusive) for every float field that must be positive or non-negative.
_POSITIVE = {
    "rod_length",
    "rod_radius",
    "cap_radius",
    "lateral_width",
    "prestress",
    "passive_stiffness",
    "active_length_min",
    "active_length_max",
    "servo_gain",
    "servo_force_max",
    "servo_filter_tau",
    "timestep",
}
_NON_NEGATIVE = {
    "rod_mass",
    "cap_mass",
    "motor_mass",
    "motor_inset",
    "passive_damping",
    "servo_damping",
    "settle_time",
    "motor_noload_speed",
    "motor_force_floor",
    "cable_site_offset",
    "cable_site_inset",
}


def _validate(spec: PrismSpec) -> None:
    if isinstance(spec.bars, bool) or not isinstance(spec.bars, int):
        raise SpecError(f"bars must be a whole number from {MIN_BARS} to {MAX_BARS}, got {spec.bars!r}")
    if not MIN_BARS <= spec.bars <= MAX_BARS:
        raise SpecError(f"bars must be a whole number from {MIN_BARS} to {MAX_BARS}, got {spec.bars}")
    if isinstance(spec.substeps, bool) or not isinstance(spec.substeps, int) or spec.substeps < 1:
        raise SpecError(f"substeps must be a whole number >= 1, got {spec.substeps!r}")
    for name in sorted(_POSITIVE | _NON_NEGATIVE):
        value = getattr(spec, name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise SpecError(f"{name} must be a finite number, got {value!r}")
        if name in _POSITIVE and value <= 0:
            raise SpecError(f"{name} must be > 0, got {value}")
        if name in _NON_NEGATIVE and value < 0:
            raise SpecError(f"{name} must be >= 0, got {value}")
    if len(spec.friction) != 3 or any(not (isinstance(f, (int, float)) and f >= 0) for f in spec.friction):
        raise SpecError(f"friction must be three numbers >= 0 (sliding, torsional, rolling), got {spec.friction!r}")
    if spec.active_length_min >= spec.active_length_max:
        raise SpecError(
            f"active_length_min must be < active_length_max, got {spec.active_length_min} >= {spec.active_length_max}"
        )
    if spec.motor_inset >= spec.rod_length / 2:
        raise SpecError(f"motor_inset must be < rod_length / 2 = {spec.rod_length / 2}, got {spec.motor_inset}")
    if not 4 * spec.cap_radius < spec.lateral_width < spec.rod_length:
        raise SpecError(
            f"lateral_width must be between 4 x cap_radius = {4 * spec.cap_radius} and rod_length = "
            f"{spec.rod_length} m, got {spec.lateral_width}"
        )
    if spec.cable_site_offset > spec.cap_radius:
        raise SpecError(f"cable_site_offset must be <= cap_radius = {spec.cap_radius}, got {spec.cable_site_offset}")
    if spec.cable_site_inset >= spec.rod_length / 2:
        half = spec.rod_length / 2
        raise SpecError(f"cable_site_inset must be < rod_length / 2 = {half}, got {spec.cable_site_inset}")
    if spec.motor_force_floor >= spec.servo_force_max:
        raise SpecError(
            f"motor_force_floor must be < servo_force_max = {spec.servo_force_max}, got {spec.motor_force_floor}"
        )
    if spec.rod_radius >= spec.cap_radius:
        raise SpecError(f"rod_radius must be < cap_radius = {spec.cap_radius}, got {spec.rod_radius}")


def _coerce(name: str, raw: Any) -> Any:
    """Turn a TOML value or a ``--set`` string into the field's type, or raise SpecError."""
    kind = _FIELDS[name].type
    try:
        if kind == "int":
            if isinstance(raw, str):
                return int(raw.strip())
            if isinstance(raw, float) and raw.is_integer():
                return int(raw)
            return raw
        if kind == "float":
            return float(raw) if isinstance(raw, (str, int)) and not isinstance(raw, bool) else raw
        if kind == "tuple[float, float, float]":
            items = raw.split(",") if isinstance(raw, str) else list(raw)
            return tuple(float(x) for x in items)
    except (TypeError, ValueError):
        pass
    else:
        return raw
    expected = {"int": "a whole number", "float": "a number"}.get(str(kind), "three comma-separated numbers")
    raise SpecError(f"{name} must be {expected}, got {raw!r}")


def load_spec(family: str = "prism", overrides: dict[str, Any] | None = None, physics: str = PHYSICS[0]) -> PrismSpec:
    """Read a family's TOML defaults and apply overrides (TOML-typed values or strings).

    Precedence, lowest first: the family table, its ``by_bars.N`` table for the chosen N, the
    ``physics`` variant's table (``[prism.v0]``; v1 is the family table itself) and its own
    ``by_bars.N``, then ``overrides``.

    Raises:
        SpecError: unknown family, physics variant or key, or a value of the wrong type or range.
    """
    if physics not in PHYSICS:
        raise SpecError(f"unknown physics variant {physics!r}; known: {', '.join(PHYSICS)}")
    path = family_dir() / f"{family}.toml"
    if not path.is_file():
        known = sorted(p.stem for p in family_dir().glob("*.toml"))
        raise SpecError(f"unknown morphology family {family!r}; known: {', '.join(known)}")
    with path.open("rb") as fh:
        table = dict(tomllib.load(fh).get(family, {}))
    variants = {name: dict(table.pop(name, {})) for name in PHYSICS[1:]}
    variant = variants.get(physics, {})
    by_bars, variant_by_bars = table.pop("by_bars", {}), variant.pop("by_bars", {})
    for key in overrides or {}:
        if key not in _FIELDS:
            raise SpecError(f"unknown spec key {key!r}; known keys: {', '.join(_FIELDS)}")
    merged: dict[str, Any] = dict(table)
    if overrides and "bars" in overrides:
        merged["bars"] = _coerce("bars", overrides["bars"])
    bars_key = str(merged.get("bars"))
    merged.update(by_bars.get(bars_key, {}))
    merged.update(variant)
    merged.update(variant_by_bars.get(bars_key, {}))
    merged.update(overrides or {})
    missing = [name for name in _FIELDS if name not in merged]
    if missing:
        raise SpecError(f"{path.name} lacks spec keys: {', '.join(missing)}")
    unknown = [key for key in merged if key not in _FIELDS]
    if unknown:
        raise SpecError(f"{path.name} has unknown spec keys: {', '.join(unknown)}")
    return PrismSpec(**{name: _coerce(name, merged[name]) for name in _FIELDS})


def spec_from_dict(raw: dict[str, Any], source: str) -> PrismSpec:
    """A spec from its JSON form (the ``spec`` of a graph file), every key checked.

    Raises:
        SpecError: a missing or unknown key, or a value of the wrong type or range.
    """
    missing = [name for name in _FIELDS if name not in raw]
    unknown = [key for key in raw if key not in _FIELDS]
    if missing or unknown:
        what = f"lacks {', '.join(missing)}" if missing else f"has unknown keys {', '.join(unknown)}"
        raise SpecError(f"{source}: its spec {what}")
    return PrismSpec(**{name: _coerce(name, raw[name]) for name in _FIELDS})


def parse_overrides(pairs: list[str]) -> dict[str, str]:
    """Parse ``KEY=VALUE`` strings from the command line."""
    out: dict[str, str] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise SpecError(f"--set takes KEY=VALUE, got {pair!r}")
        out[key.strip()] = value.strip()
    return out
