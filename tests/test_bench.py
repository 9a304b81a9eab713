from __future__ import annotations

import gymnasium as gym

from tensegrity_bench.bench import eval_throughput
from tensegrity_bench.envs.robot import Robot


def test_eval_bound_replays_recorded_episodes_bit_for_bit() -> None:
    env = gym.make("tbench/TurnCCW-v0", bars=3)
    step = Robot.step
    with eval_throughput._recording() as episodes:
        for seed in (0, 1):
            env.reset(seed=seed)
            for _ in range(5):
                env.step(env.action_space.sample())
    assert Robot.step is step  # the patch ends with the block
    assert len(episodes) == 2 and all(len(e.ctrl) > 5 for e in episodes)  # settling steps are recorded too
    seconds, same = eval_throughput._replay(episodes)
    assert seconds > 0 and same
    episodes[1].ctrl[-1] = episodes[1].ctrl[-1] + 0.05  # another command: the replay must notice
    assert not eval_throughput._replay(episodes)[1]


def test_eval_bound_replays_model_edits_of_perturbations() -> None:
    from tensegrity_bench.envs.tensegrity_env import TensegrityEnv

    perturbed = [("dynamic_stiffness", (0.4, 3.0)), ("slope", 15.0), ("actuation_bias", 0.06)]
    env = TensegrityEnv(task="tracking", bars=3, perturbations=perturbed)
    with eval_throughput._recording() as episodes:
        env.reset(seed=3)
        for _ in range(10):
            env.step(env.action_space.sample())
    (episode,) = episodes
    assert len({s.tobytes() for s in episode.stiffness}) > 1  # the stiffness moved during the episode
    assert eval_throughput._replay(episodes)[1]


def test_numpy_replay_runs_the_update_s_own_products() -> None:
    """Each recorded product of a G-SAC-2 update, run through numpy's BLAS, gives torch's result."""
    import numpy as np

    from tensegrity_bench.baselines.sac import SACAgent, SACConfig
    from tensegrity_bench.bench import training

    env = gym.make(training.ENV_ID, bars=3)
    agent = SACAgent(SACConfig(algo="g-sac", hidden=16), env)
    buffer = training._random_transitions(env)
    with training._RecordMatmuls() as record:
        agent.update(buffer.sample(32, np.random.default_rng(0)))
    names = {func.overloadpacket.__name__ for func, _, _ in record.calls}
    assert names == training.MATMULS  # mm, addmm, bmm, baddbmm all occur, so each branch is checked
    for func, args, kwargs in record.calls:
        expected = func(*args, **kwargs).detach().numpy()
        np.testing.assert_allclose(training._numpy_product(func, args)(), expected, rtol=1e-4, atol=1e-5)
    assert all(training._blas_names().values())
