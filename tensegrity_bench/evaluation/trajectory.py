"""Trajectory composition (paper Sec. V-B, Fig. 6): waypoint sequences and the primitive planner.

Waypoints are given in the robot's start frame (x forward, y left, metres) and placed in the world
at reset. The planner turns in place (CCW or CW policy) while the next waypoint lies more than
TURN_ABOVE off the heading and tracks it (tracking policy) once it is within TRACK_BELOW, a
hysteresis band that keeps it from chattering. A waypoint counts as reached within REACH_RADIUS.
"""

from __future__ import annotations

import math

import numpy as np

TRAJECTORY_STEPS = 6000  # 120 s at 50 Hz per trajectory (our choice)
REACH_RADIUS = 0.3  # m
TURN_ABOVE = math.radians(30.0)  # the tracking policy's training range of waypoint offsets
TRACK_BELOW = math.radians(15.0)


def _infinity(scale: float = 2.0, n: int = 8) -> np.ndarray:
    t = np.linspace(0, 2 * math.pi, n + 1)[1:]
    den = 1 + np.sin(t) ** 2
    return np.stack([scale * np.sin(t) / den, scale * np.sin(t) * np.cos(t) / den], axis=1)  # lemniscate


def _spiral(n: int = 9, turns: float = 1.25, r0: float = 0.6, r1: float = 2.0) -> np.ndarray:
    """Archimedean spiral about (0, r0), leaving the start straight ahead and widening CCW."""
    t = np.linspace(0, 1, n + 1)[1:]
    angle, radius = 2 * math.pi * turns * t - math.pi / 2, r0 + (r1 - r0) * t
    return np.stack([radius * np.cos(angle), r0 + radius * np.sin(angle)], axis=1)


def _flower(radius: float = 1.2, petals: int = 6) -> np.ndarray:
    points = []
    for k in range(petals):
        angle = 2 * math.pi * k / petals
        points.append((radius * math.cos(angle), radius * math.sin(angle)))  # petal tip
        points.append((0.0, 0.0))  # back through the centre
    return np.array(points)


TRAJECTORIES: dict[str, np.ndarray] = {"infinity": _infinity(), "spiral": _spiral(), "flower": _flower()}


def to_world(points: np.ndarray, start_xy: np.ndarray, yaw: float) -> np.ndarray:
    """Start-frame waypoints into the world frame of an episode."""
    c, s = math.cos(yaw), math.sin(yaw)
    return start_xy + points @ np.array([[c, s], [-s, c]])


def plan(com_xy: np.ndarray, yaw: float, waypoint: np.ndarray, turning: str | None) -> str:
    """The primitive to run now: "tracking", "turn-ccw" or "turn-cw" (``turning`` = current turn, if any)."""
    error = math.remainder(math.atan2(waypoint[1] - com_xy[1], waypoint[0] - com_xy[0]) - yaw, math.tau)
    if turning is not None and abs(error) > TRACK_BELOW:
        return turning
    if abs(error) > TURN_ABOVE:
        return "turn-ccw" if error > 0 else "turn-cw"
    return "tracking"


def path_deviation(path: np.ndarray, reference: np.ndarray) -> float:
    """Mean distance (m) of the CoM samples ``path`` [T, 2] to the polyline ``reference`` [K, 2]."""
    a, b = reference[:-1], reference[1:]
    ab = b - a
    length2 = np.maximum((ab * ab).sum(axis=1), 1e-12)
    rel = path[:, None, :] - a[None]
    t = np.clip((rel * ab[None]).sum(axis=2) / length2[None], 0.0, 1.0)
    closest = a[None] + t[..., None] * ab[None]
    return float(np.linalg.norm(path[:, None, :] - closest, axis=2).min(axis=1).mean())
