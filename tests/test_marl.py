"""PettingZoo per-cable view: the official parallel API test and agreement with the single-agent env."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from tensegrity_bench.marl import LOCAL_OBS_DIM, parallel_env


@pytest.mark.parametrize(("task", "bars"), [("tracking", 3), ("turn-cw", 5)])
def test_parallel_api(task: str, bars: int) -> None:
    env = parallel_env(task=task, bars=bars)
    parallel_api_test(env, num_cycles=60)
    env.close()


def test_one_agent_per_active_cable_with_team_reward() -> None:
    env = parallel_env(task="tracking", bars=4)
    obs, _ = env.reset(seed=0)
    assert env.agents == env.possible_agents and len(env.agents) == 8
    assert all(o.shape == (LOCAL_OBS_DIM,) for o in obs.values())
    obs, rewards, _, _, infos = env.step({a: np.array([0.5], dtype=np.float32) for a in env.agents})
    assert len(set(rewards.values())) == 1
    first = infos[env.possible_agents[0]]
    assert first["cmd_length"] == pytest.approx(np.full(8, 0.625))
    assert all(o[12] == pytest.approx(0.625) for o in obs.values())  # each agent sees its command
    env.close()
