"""Perturbations: small objects that edit the model or the env's signals, drawn from the episode RNG.

The paper's five families (Sec. V-D) are registered here; a user package adds its own with
``@register_perturbation("name", levels=(...))`` on a factory ``level -> Perturbation``. Every
perturbation works for any N and several can act on one env (``perturbations=[("slope", 10),
("obs_noise", 0.05)]``). Hooks, each optional:

* ``reset(robot, rng)``: at the start of an episode, before the robot is placed and settled (model
  edits on ``robot.model``, per-episode draws);
* ``before_step(robot, t)``: before each control step, ``t`` the episode time in s;
* ``observe_caps(caps, rng)``: the end-cap positions the policy sees (noise);
* ``actuate(lengths, rng)``: the lengths sent to the motors (bias); the control cost still uses
  the policy's command.

Hooks receive the robot (:class:`~tensegrity_bench.envs.robot.Robot`), not the env; hooks written
against the old ``(env, ...)`` signature still get the env, with a DeprecationWarning, for one
release. Every model field is restored when the env resets (``Robot.restore_model``), so a
perturbation's edits, whatever fields they touch, never leak into the next episode.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from tensegrity_bench.registry import Registry

if TYPE_CHECKING:
    from tensegrity_bench.envs.robot import Robot


class Perturbation:
    """Base class: every hook does nothing."""

    name: str = ""
    level: Any = None

    def reset(self, robot: Robot, rng: np.random.Generator) -> None:
        """Edit the model or draw per-episode values."""

    def before_step(self, robot: Robot, t: float) -> None:
        """Time-varying edits, before each control step."""

    def observe_caps(self, caps: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The end-cap positions the policy sees, m."""
        return caps

    def actuate(self, lengths: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The lengths sent to the motors, m."""
        return lengths


@dataclass(frozen=True)
class Family:
    """A registered perturbation family: its factory, its benchmark levels and their unit."""

    name: str
    factory: Callable[[Any], Perturbation]
    levels: tuple[Any, ...]
    unit: str
    doc: str = field(default="")


PERTURBATIONS: Registry[Family] = Registry("perturbation")


def register_perturbation(
    name: str, levels: Sequence[Any], unit: str
) -> Callable[[Callable[[Any], Perturbation]], Callable[[Any], Perturbation]]:
    """Decorator: register a factory ``level -> Perturbation`` under ``name`` with its benchmark levels."""

    def wrap(factory: Callable[[Any], Perturbation]) -> Callable[[Any], Perturbation]:
        doc = (factory.__doc__ or "").strip().splitlines()[0].replace("``", "") if factory.__doc__ else ""
        PERTURBATIONS.add(name, Family(name, factory, tuple(levels), unit, doc))
        return factory

    return wrap


def make_perturbation(name: str, level: Any) -> Perturbation:
    """Build a registered perturbation at ``level``."""
    pert = PERTURBATIONS.get_or_raise(name).factory(level)
    pert.name, pert.level = name, level
    return pert


@register_perturbation("stiffness", levels=(30.0, 100.0, 300.0, 450.0, 800.0, 1200.0), unit="N/m")
class Stiffness(Perturbation):
    """Cross-cable stiffness set to ``level`` N/m (nominal 450); rest lengths unchanged."""

    def __init__(self, level: float) -> None:
        if not level > 0:
            raise ValueError(f"stiffness level must be > 0 N/m, got {level}")
        self.stiffness = float(level)

    def reset(self, robot: Robot, rng: np.random.Generator) -> None:
        robot.model.tendon_stiffness[robot.passive_tendons] = self.stiffness


@register_perturbation("obs_noise", levels=(0.0, 0.01, 0.05, 0.1, 0.15, 0.25), unit="m")
class ObservationNoise(Perturbation):
    """Gaussian noise of std ``level`` m on every observed end-cap position, every step."""

    def __init__(self, level: float) -> None:
        if not level >= 0:
            raise ValueError(f"obs_noise level must be >= 0 m, got {level}")
        self.sigma = float(level)

    def observe_caps(self, caps: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return caps + rng.normal(0.0, self.sigma, size=caps.shape) if self.sigma > 0 else caps


@register_perturbation("slope", levels=(0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0), unit="deg")
class Slope(Perturbation):
    """Ground inclined by ``level`` degrees, downhill in a direction drawn uniformly per episode.

    Gravity is tilted instead of the plane, which is the same physics for a plane of infinite
    extent; positions stay in the plane's frame, so CoM, yaw and targets keep their meaning.
    """

    def __init__(self, level: float) -> None:
        if not 0 <= level < 90:
            raise ValueError(f"slope level must be in [0, 90) degrees, got {level}")
        self.angle = math.radians(float(level))

    def reset(self, robot: Robot, rng: np.random.Generator) -> None:
        downhill = rng.uniform(-math.pi, math.pi)
        g = float(np.linalg.norm(robot.nominal_gravity))
        tilt = g * math.sin(self.angle)
        gravity = (tilt * math.cos(downhill), tilt * math.sin(downhill), -g * math.cos(self.angle))
        robot.model.opt.gravity[:] = gravity


@register_perturbation(
    "dynamic_stiffness",
    levels=tuple((a, f) for a in (0.2, 0.4) for f in (0.2, 1.0, 3.0)),
    unit="(amplitude, Hz)",
)
class DynamicStiffness(Perturbation):
    """Cross-cable stiffness k0 (1 + A sin(2 pi f t + phase)), level = (A, f); phase per episode."""

    def __init__(self, level: Sequence[float]) -> None:
        amplitude, freq = (float(x) for x in level)
        if not (0 <= amplitude < 1 and freq >= 0):
            raise ValueError(f"dynamic_stiffness level must be (amplitude in [0, 1), frequency >= 0 Hz), got {level}")
        self.amplitude, self.freq = amplitude, freq
        self.phase = 0.0

    def reset(self, robot: Robot, rng: np.random.Generator) -> None:
        self.phase = float(rng.uniform(0, 2 * math.pi))
        self.before_step(robot, 0.0)

    def before_step(self, robot: Robot, t: float) -> None:
        idx = robot.passive_tendons
        scale = 1.0 + self.amplitude * math.sin(2 * math.pi * self.freq * t + self.phase)
        robot.model.tendon_stiffness[idx] = robot.nominal_tendon_stiffness[idx] * scale


@register_perturbation("actuation_bias", levels=(0.02, 0.06, 0.15), unit="m")
class ActuationBias(Perturbation):
    """A per-episode, per-cable length bias drawn from N(0, level^2) m, added to every command."""

    def __init__(self, level: float) -> None:
        if not level >= 0:
            raise ValueError(f"actuation_bias level must be >= 0 m, got {level}")
        self.sigma = float(level)
        self.bias = np.zeros(0)

    def reset(self, robot: Robot, rng: np.random.Generator) -> None:
        self.bias = rng.normal(0.0, self.sigma, size=robot.n_act)
        self._low, self._high = robot.length_min, robot.length_max

    def actuate(self, lengths: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return np.clip(lengths + self.bias, self._low, self._high)


def parse_perturbations(items: Sequence[Any] | None) -> list[Perturbation]:
    """Accept Perturbation objects, (name, level) pairs or {"name":..., "level":...} dicts."""
    out: list[Perturbation] = []
    for item in items or ():
        if isinstance(item, Perturbation):
            out.append(item)
        elif isinstance(item, dict):
            out.append(make_perturbation(item["name"], item["level"]))
        else:
            name, level = item
            out.append(make_perturbation(name, level))
    return out
