"""What every robot shares, simulated or physical (no MuJoCo): end-cap geometry, heading, the action map."""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def heading(lateral: np.ndarray, sign: float = 1.0) -> float:
    """Yaw of the forward direction from the lateral axis (right minus left ring centroid), rad.

    ``sign`` +1: lateral x up (v0); -1: the authors' heading (v1), v0's + pi.
    """
    return math.atan2(-sign * lateral[0], sign * lateral[1])


class CapFrame:
    """The centroid and lateral axis of an N-bar prism's 2N end caps (even caps: left ring, odd: right)."""

    def __init__(self, bars: int) -> None:
        # Row 0 averages all caps (centroid), row 1 is right-polygon minus left-polygon centroid.
        self._frame = np.zeros((2, 2 * bars))
        self._frame[0] = 1.0 / (2 * bars)
        self._frame[1, 1::2], self._frame[1, 0::2] = 1.0 / bars, -1.0 / bars

    heading_sign: float  # +1: v0's heading; -1: the authors' (v1), v0's + pi; set by the robot

    def centroid_and_lateral(self, caps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Centroid of the end caps and the (unnormalised) lateral axis, left to right polygon."""
        frame = self._frame @ caps
        return frame[0], frame[1]

    def yaw(self, caps: np.ndarray) -> float:
        """Heading of the forward direction, rad in (-pi, pi]: lateral axis x up (v0), or its opposite (v1)."""
        _, lateral = self.centroid_and_lateral(caps)
        return heading(lateral, self.heading_sign)


def member_ends(graph: dict[str, Any]) -> np.ndarray:
    """(M, 2) end caps of each member: the graph's edges come in (a -> b, b -> a) pairs, one per member."""
    return np.array([(e["src"], e["dst"]) for e in graph["edges"][0::2]], dtype=int)


def rod_ends(graph: dict[str, Any]) -> np.ndarray:
    """(N, 2) end caps of each rod."""
    return np.array([(e["src"], e["dst"]) for e in graph["edges"][0::2] if e["type"] == "rod"], dtype=int)


class ActionMap:
    """Actions in [-1, 1] onto commanded lengths [length_min, length_max] (m), linearly, clipped."""

    def __init__(self, length_min: np.ndarray, length_max: np.ndarray) -> None:
        self.half_span = 0.5 * (np.asarray(length_max) - np.asarray(length_min))
        self.mid = np.asarray(length_min) + self.half_span

    def lengths(self, action: np.ndarray) -> np.ndarray:
        """The lengths an action commands; NaN stays NaN (the robot then reports a failure)."""
        return self.mid + self.half_span * np.minimum(np.maximum(action, -1.0), 1.0)

    def action(self, lengths: np.ndarray) -> np.ndarray:
        """The action that commands ``lengths``: the inverse of :meth:`lengths`."""
        return ((np.asarray(lengths) - self.mid) / self.half_span).astype(np.float32)
