"""Write baselines/v0/policies/nominal-commands.pt: a flat 3-bar policy that always commands l0.

The floor every learned policy is compared with (issue 5's learning check): it holds every active
cable at its nominal balanced length, so the robot stays where it was placed.
Run: .venv/bin/python baselines/v0/nominal_policy.py
"""

from pathlib import Path

import gymnasium as gym
import torch

import tensegrity_bench  # noqa: F401  (registers the envs)
from tensegrity_bench.policy import PolicyMeta, save_policy


class NominalCommands(torch.nn.Module):
    """The action that maps to the nominal lengths, for every observation."""

    def __init__(self, action: torch.Tensor) -> None:
        super().__init__()
        self.register_buffer("action", action)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.action.expand(obs.shape[0], -1).clone()


if __name__ == "__main__":
    robot = gym.make("tbench/Tracking-v0", bars=3).unwrapped.robot
    action = torch.as_tensor(robot.action_for_lengths(robot.nominal_length))
    out = Path(__file__).parent / "policies" / "nominal-commands.pt"
    out.parent.mkdir(exist_ok=True)
    save_policy(NominalCommands(action), out, PolicyMeta("flat", "tracking", 3, "nominal-commands", "nominal-commands"))
    print(f"wrote {out}")
