"""Tasks v1: the three primitives as the authors' released code rewards them (``docs/versions.md``).

Common to every v1 task: the control cost is the servo error,
c = w_c * sum_i (u_i - L_i)^2 with u_i the commanded and L_i the actual active cable length after
the step (docs/versions.md row 7); the reset holds random commands for 1 s (the env's part, row 9).

* Tracking-v1 (row 8): the waypoint lies ``target_distance`` = 3 m away at an offset drawn from
  U(-30 deg, +30 deg) off the initial heading. With d_a the progress along the start-target line,
  d_b the lateral offset from it and D the start-target distance,
  P = s * [w_d * (1 - |D - d_a| / D) * exp(-d_b^2 / (2 sigma^2)) - w_p * |p - p_target|],
  s = 2/3, w_d = 150, w_p = 50, sigma = 0.15 m: the paper's form below the target but peaked at
  it. r = P(p_t+1) - P(p_t) - c; reaching ``success_radius`` = 0.05 m ends the episode.
* TurnCCW-v1 / TurnCW-v1 (rows 1, 5, 6): r = d * (psi_t+1 - psi_t) / dt + P(p_t+1) - P(p_t)
  + b - c with P = -w_drift * max(|p - p0| - r_0, 0)^2, w_drift = 50, r_0 = 0.5 m, bonus b = 0.1
  per step; the episode ends when every joint velocity component is at most 0.1 (standing still).
  ``alive=False`` drops the bonus and the stop.

Every weight and choice is a constructor keyword with these defaults, so a probe is
``gym.make("tbench/TurnCCW-v1", alive=False)``, not a plugin.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from tensegrity_bench.envs.tasks import Tracking, Turning, register_task

CTRL_WEIGHT = 0.01  # 1/m^2, servo-error control cost weight (authors' code, docs/versions.md row 7)
TRACK_SCALE = 2.0 / 3.0  # overall factor of the tracking potential, (200 / 150) / 2 (authors' code)
TRACK_DITCH = 150.0  # weight of the along-line ("ditch") term (authors' code)
TRACK_DISTANCE_WEIGHT = 50.0  # 1/m, weight of the distance-to-target term (authors' code: 1.0 / dt)
TRACK_SIGMA = 0.15  # m, lateral width of the ditch (authors' code)
TRACK_TARGET_DISTANCE = 3.0  # m, waypoint distance (authors' code, docs/versions.md row 8)
TRACK_MAX_OFFSET_DEG = 30.0  # deg, waypoint offset bound (authors' code)
TRACK_SUCCESS_RADIUS = 0.05  # m, reaching the waypoint this close ends the episode (authors' code)
TURN_DRIFT_WEIGHT = 50.0  # 1/m^2, drift potential weight (authors' code: 1.0 / dt)
TURN_DEAD_ZONE = 0.5  # m, drift within this radius is free (authors' code, docs/versions.md row 5)
TURN_ALIVE_BONUS = 0.1  # per step (authors' code, docs/versions.md row 6)
TURN_STOP_SPEED = 0.1  # m/s and rad/s: every joint velocity component at most this = standing still


class _ServoErrorCost:
    """Every v1 task's control cost: ctrl_weight * sum_i (u_i - L_i)^2, commanded minus actual length (m)."""

    ctrl_weight: float = CTRL_WEIGHT

    def control_cost(self, command: np.ndarray, active_length: np.ndarray, nominal: np.ndarray) -> float:
        diff = command - active_length
        return self.ctrl_weight * float(np.dot(diff, diff))


@register_task("tracking", version=1, score=("approach", 1.0))
class TrackingV1(_ServoErrorCost, Tracking):
    """Roll to a waypoint 3 m away at an offset within +-30 deg of the initial heading (see module docstring)."""

    name = "tracking"

    def __init__(
        self,
        ctrl_weight: float = CTRL_WEIGHT,
        scale: float = TRACK_SCALE,
        ditch_weight: float = TRACK_DITCH,
        distance_weight: float = TRACK_DISTANCE_WEIGHT,
        sigma: float = TRACK_SIGMA,
        target_distance: float = TRACK_TARGET_DISTANCE,
        max_offset_deg: float = TRACK_MAX_OFFSET_DEG,
        success_radius: float = TRACK_SUCCESS_RADIUS,
    ) -> None:
        self.ctrl_weight, self.scale, self.ditch_weight = ctrl_weight, scale, ditch_weight
        self.distance_weight, self.sigma, self.target_distance = distance_weight, sigma, target_distance
        self.max_offset = math.radians(max_offset_deg)
        self.success_radius = success_radius

    def reset(self, rng: np.random.Generator, start_xy: np.ndarray, yaw: float, options: dict[str, Any]) -> None:
        super().reset(rng, start_xy, yaw, options)
        self.offset = float(options.get("offset", rng.uniform(-self.max_offset, self.max_offset)))
        distance = float(options.get("distance", self.target_distance))
        heading = np.array([math.cos(yaw + self.offset), math.sin(yaw + self.offset)])
        self.set_goal(start_xy, start_xy + distance * heading)

    def set_goal(self, start_xy: np.ndarray, target_xy: np.ndarray) -> None:
        """Track from ``start_xy`` to ``target_xy`` (the trajectory planner moves it)."""
        super().set_goal(start_xy, target_xy)
        self._gap = max(float(np.linalg.norm(self.target_xy - self.start_xy)), 1e-9)

    def potential(self, p: np.ndarray) -> float:
        """P_tr(p) of the authors' code (see module docstring; scalar arithmetic: it runs twice per step)."""
        px, py = float(p[0]), float(p[1])
        rx, ry = px - self._start[0], py - self._start[1]
        ux, uy = self._dir
        along = ux * rx + uy * ry
        lateral = ux * ry - uy * rx
        ditch = (1.0 - abs(self._gap - along) / self._gap) * math.exp(-(lateral**2) / (2 * self.sigma**2))
        to_target = math.hypot(px - self._target[0], py - self._target[1])
        return self.scale * (self.ditch_weight * ditch - self.distance_weight * to_target)

    def termination(self, com_xy: np.ndarray, qvel: np.ndarray) -> str | None:
        dist = math.hypot(float(com_xy[0]) - self._target[0], float(com_xy[1]) - self._target[1])
        return "success" if dist < self.success_radius else None


class TurningV1(_ServoErrorCost, Turning):
    """Turn in place at a yaw rate in the asked direction, free to drift within 0.5 m (see module docstring)."""

    direction: float = 1.0

    def __init__(
        self,
        alive: bool = True,
        ctrl_weight: float = CTRL_WEIGHT,
        drift_weight: float = TURN_DRIFT_WEIGHT,
        dead_zone: float = TURN_DEAD_ZONE,
        alive_bonus: float = TURN_ALIVE_BONUS,
        stop_speed: float = TURN_STOP_SPEED,
    ) -> None:
        self.alive, self.ctrl_weight = bool(alive), ctrl_weight
        self.drift_weight, self.dead_zone = drift_weight, dead_zone
        self.alive_bonus, self.stop_speed = alive_bonus, stop_speed

    def potential(self, p: np.ndarray) -> float:
        """-w_drift * max(|p - p0| - r_0, 0)^2."""
        drift = math.hypot(float(p[0] - self.start_xy[0]), float(p[1] - self.start_xy[1]))
        return -self.drift_weight * max(drift - self.dead_zone, 0.0) ** 2

    def reward_task(self, com_before: np.ndarray, com_after: np.ndarray, yaw_before: float, yaw_after: float) -> float:
        rate = self.direction * (yaw_after - yaw_before) / self.dt
        return rate + self.potential(com_after) - self.potential(com_before)

    def reward_alive(self) -> float:
        return self.alive_bonus if self.alive else 0.0

    def termination(self, com_xy: np.ndarray, qvel: np.ndarray) -> str | None:
        if self.alive and float(np.max(np.abs(qvel))) <= self.stop_speed:
            return "stopped"
        return None


@register_task("turn-ccw", version=1, score=("yaw_rate_deg_s", 1.0), turn_sign=1.0)
class TurnCCWV1(TurningV1):
    """Counter-clockwise in-place turning (d = +1)."""

    name = "turn-ccw"
    direction = 1.0


@register_task("turn-cw", version=1, score=("yaw_rate_deg_s", 1.0), turn_sign=-1.0)
class TurnCWV1(TurningV1):
    """Clockwise in-place turning (d = -1)."""

    name = "turn-cw"
    direction = -1.0
