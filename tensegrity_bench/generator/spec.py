"""The declarative prism-family spec: defaults from ``generators/prism.toml``, typed and validated.

Every physical parameter of a generated robot lives in one TOML file (the paper's family). A
:class:`PrismSpec` is that file's ``[prism]`` table, checked field by field, with per-call overrides
(``tbench generate --set prestress=150``) applied on top. The field types and ranges are pydantic's
(strict: a TOML ``true`` is not 1, a string is not a number); the relations between fields are
checked after them. ``load_spec``, ``spec_from_dict`` and ``PrismSpec.replace`` raise a
:class:`SpecError` with one line naming the field (``PrismSpec(...)`` itself raises pydantic's
``ValidationError``, also a ValueError).
"""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path
from typing import Annotated, Any

from pydantic import BeforeValidator, ConfigDict, Field, ValidationError
from pydantic.dataclasses import dataclass

from tensegrity_bench.validation import nearest, problem

MIN_BARS = 3  # a 2-bar "prism" has no polygon faces
MAX_BARS = 12  # the range; larger N gives rings shorter than the command range
PHYSICS = ("v1", "v0")  # physics variants of a family TOML, default first (v1: the authors' released code)


class SpecError(ValueError):
    """A spec value is missing, of the wrong type or outside its allowed range (one-line message)."""


def _as_tuple(value: Any) -> Any:
    return tuple(value) if isinstance(value, list) else value  # TOML and JSON give arrays as lists


Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]
Friction = Annotated[tuple[NonNegative, NonNegative, NonNegative], BeforeValidator(_as_tuple)]


def family_dir() -> Path:
    """The folder holding the family TOML files: packaged copy first, else the source checkout."""
    packaged = Path(__file__).resolve().parent.parent / "_families"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parents[2] / "generators"


@dataclass(frozen=True, config=ConfigDict(strict=True, allow_inf_nan=False))
class PrismSpec:
    """All parameters of one N-bar prism robot; see ``generators/prism.toml`` for units and sources."""

    bars: Annotated[int, Field(ge=MIN_BARS, le=MAX_BARS)]
    rod_length: Positive
    rod_radius: Positive
    rod_mass: NonNegative
    cap_radius: Positive
    cap_mass: NonNegative
    motor_mass: NonNegative
    motor_inset: NonNegative
    lateral_width: Positive
    prestress: Positive
    passive_stiffness: Positive
    passive_damping: NonNegative
    active_length_min: Positive
    active_length_max: Positive
    servo_gain: Positive
    servo_damping: NonNegative
    servo_force_max: Positive
    servo_filter_tau: Positive
    motor_noload_speed: NonNegative
    motor_force_floor: NonNegative
    cable_site_offset: NonNegative
    cable_site_inset: NonNegative
    friction: Friction
    timestep: Positive
    substeps: Annotated[int, Field(ge=1)]
    settle_time: NonNegative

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
        """A copy with some fields changed (validated again; SpecError on a bad value)."""
        return _build({**dataclasses.asdict(self), **changes})


_FIELDS = {f.name: f for f in dataclasses.fields(PrismSpec)}


def _validate(spec: PrismSpec) -> None:
    """The relations between fields (each field's own type and range pydantic has checked)."""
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


def _build(values: dict[str, Any], source: str = "") -> PrismSpec:
    """``PrismSpec(**values)`` with pydantic's and the relations' first problem as a SpecError."""
    try:
        return PrismSpec(**values)
    except ValidationError as err:
        raise SpecError(f"{source}{problem(err)}") from None


def _from_text(raw: Any) -> Any:
    """A ``--set`` string as the TOML value it spells (``"350"`` -> 350, ``"0.8,0.01,0"`` -> a list).

    Anything else, and text that is no TOML value, comes back as it is (pydantic then names it).
    """
    if not isinstance(raw, str):
        return raw
    for text in (raw, f"[{raw}]"):
        try:
            return tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            pass
    return raw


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
            raise SpecError(f"unknown spec key {key!r}{nearest(key, _FIELDS)}; known keys: {', '.join(_FIELDS)}")
    merged: dict[str, Any] = dict(table)
    overrides = {key: _from_text(value) for key, value in (overrides or {}).items()}
    if "bars" in overrides:
        merged["bars"] = overrides["bars"]
    bars_key = str(merged.get("bars"))
    merged.update(by_bars.get(bars_key, {}))
    merged.update(variant)
    merged.update(variant_by_bars.get(bars_key, {}))
    merged.update(overrides)
    missing = [name for name in _FIELDS if name not in merged]
    if missing:
        raise SpecError(f"{path.name} lacks spec keys: {', '.join(missing)}")
    unknown = [key for key in merged if key not in _FIELDS]
    if unknown:
        raise SpecError(f"{path.name} has unknown spec keys: {', '.join(k + nearest(k, _FIELDS) for k in unknown)}")
    return _build(merged)


def spec_from_dict(raw: dict[str, Any], source: str) -> PrismSpec:
    """A spec from its JSON form (the ``spec`` of a graph file), every key checked.

    Raises:
        SpecError: a missing or unknown key, or a value of the wrong type or range.
    """
    missing = [name for name in _FIELDS if name not in raw]
    unknown = [key for key in raw if key not in _FIELDS]
    if missing or unknown:
        what = (
            f"lacks {', '.join(missing)}"
            if missing
            else f"has unknown keys {', '.join(k + nearest(k, _FIELDS) for k in unknown)}"
        )
        raise SpecError(f"{source}: its spec {what}")
    return _build(raw, f"{source}: its spec ")


def parse_overrides(pairs: list[str]) -> dict[str, str]:
    """Parse ``KEY=VALUE`` strings from the command line."""
    out: dict[str, str] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise SpecError(f"--set takes KEY=VALUE, got {pair!r}")
        out[key.strip()] = value.strip()
    return out
