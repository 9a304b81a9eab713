"""What each env version fixes beside its task's reward (physics, heading, reset), without MuJoCo.

See the version history in :mod:`tensegrity_bench.envs.tensegrity_env` and docs/versions.md.
"""

from __future__ import annotations

from dataclasses import dataclass

EPISODE_STEPS = 500  # v0: 10 s at 50 Hz (our choice; the paper does not state its episode length)
RESET_SETTLE_STEPS = 5  # v0: control steps at nominal commands after placing the robot


@dataclass(frozen=True)
class EnvVersion:
    """What an env version fixes beside its task's reward: physics, heading and reset."""

    physics: str  # the generator's physics variant (``generators/prism.toml``)
    heading_sign: float  # +1: v0's forward; -1: the authors' (v0's + pi)
    reset_steps: int  # control steps the reset holds its commands before the first observation
    reset_command_std: float  # m, std of the held commands around nominal (0: nominal)


ENV_VERSIONS = {
    0: EnvVersion("v0", 1.0, RESET_SETTLE_STEPS, 0.0),
    1: EnvVersion("v1", -1.0, 50, 0.2),  # 1 s of clip(N(nominal, 0.2 m)) (authors' code, docs/versions.md row 9)
}
LATEST_VERSION = max(ENV_VERSIONS)
