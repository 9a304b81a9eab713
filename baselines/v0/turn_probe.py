"""A probe for the budget question, loaded as a tbench plugin: turning with the yaw term in degrees.

A v0 probe (its tasks are registered at version 0, so they run on the v0 physics); it is what
showed v0's misprinted turning reward (see docs/versions.md row 1). v1 needs no probe.

Not a benchmark task. The paper's turning reward r = d (psi_t+1 - psi_t) + P(p_t+1) - P(p_t) - c
is what the ``turn-ccw`` task and every suite use, with psi in radians as the formula reads. At
that scale the yaw term is small beside the drift potential and the control cost, and no policy
learns to turn in 100k env steps (results/v0/README.md, "Turning at 100k"). The tasks ``turn-ccw-deg``
and ``turn-cw-deg`` multiply the yaw term by 180/pi (psi in degrees) and change nothing else, to
ask whether the term's scale is what stands in the way. Their policies observe and act as
``turn-ccw`` / ``turn-cw`` policies do, so the nominal suite scores them on the real tasks:

    TBENCH_PLUGINS=baselines/v0/turn_probe.py tbench train --task turn-ccw-deg --out runs/g-sac-2-turn-ccw-deg-3bar-s0
    tbench eval --policy turn-ccw=runs/g-sac-2-turn-ccw-deg-3bar-s0/policy.pt --suite nominal-v0 --task turn-ccw
"""

from __future__ import annotations

import math

import numpy as np

from tensegrity_bench.envs import register_task
from tensegrity_bench.envs.tasks import TurnCCW, TurnCW


class _YawInDegrees:
    """The paper's turning reward with d (psi_t+1 - psi_t) in degrees; the rest unchanged."""

    direction: float

    def reward_task(self, com_before: np.ndarray, com_after: np.ndarray, yaw_before: float, yaw_after: float) -> float:
        turned = math.degrees(yaw_after - yaw_before)
        return self.direction * turned + self.potential(com_after) - self.potential(com_before)  # type: ignore[attr-defined]


@register_task("turn-ccw-deg")
class TurnCCWDegrees(_YawInDegrees, TurnCCW):
    """turn-ccw with the yaw term in degrees (a probe of the reward's scale, not a benchmark task)."""

    name = "turn-ccw-deg"


@register_task("turn-cw-deg")
class TurnCWDegrees(_YawInDegrees, TurnCW):
    """turn-cw with the yaw term in degrees (a probe of the reward's scale, not a benchmark task)."""

    name = "turn-cw-deg"
