"""Perturbation registry: every family x level runs on any N, draws from the episode RNG, combines, resets."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

from tensegrity_bench.envs.perturbations import (
    PERTURBATIONS,
    Perturbation,
    make_perturbation,
    register_perturbation,
)

CELLS = [(name, level) for name, fam in PERTURBATIONS.items() for level in fam.levels]


@pytest.mark.parametrize(("name", "level"), CELLS, ids=[f"{n}-{lv}" for n, lv in CELLS])
def test_every_level_runs_finite_and_deterministic(name: str, level) -> None:
    def roll(seed: int) -> list[float]:
        env = gym.make("tbench/Tracking-v0", bars=3, perturbations=[(name, level)])
        env.reset(seed=seed)
        env.action_space.seed(seed)
        rewards = []
        for _ in range(40):
            obs, reward, terminated, _, info = env.step(env.action_space.sample())
            assert np.all(np.isfinite(obs)) and math.isfinite(reward) and not terminated, info.get("failure")
            rewards.append(reward)
        env.close()
        return rewards

    assert roll(5) == roll(5)


@pytest.mark.parametrize("bars", [4, 5])
def test_all_families_combined_on_other_bar_counts(bars: int) -> None:
    combo = [
        ("stiffness", 300.0),
        ("obs_noise", 0.05),
        ("slope", 10.0),
        ("dynamic_stiffness", (0.4, 1.0)),
        ("actuation_bias", 0.06),
    ]
    env = gym.make("tbench/TurnCW-v0", bars=bars, obs_mode="graph", perturbations=combo)
    env.reset(seed=1)
    for _ in range(30):
        obs, _, terminated, _, _ = env.step(env.action_space.sample())
        assert not terminated and all(np.all(np.isfinite(v)) for v in obs.values())
    env.close()


def test_model_edits_take_effect_and_are_undone_at_reset() -> None:
    env = gym.make("tbench/Tracking-v0", bars=3, perturbations=[("stiffness", 30.0), ("slope", 20.0)])
    robot = env.unwrapped.robot
    env.reset(seed=0)
    passive = robot.nominal_tendon_stiffness > 0
    assert np.all(robot.model.tendon_stiffness[passive] == 30.0)
    g = robot.model.opt.gravity
    assert math.degrees(math.acos(-g[2] / np.linalg.norm(g))) == pytest.approx(20.0)
    env.unwrapped.perturbations.clear()
    env.reset(seed=0)
    assert np.array_equal(robot.model.tendon_stiffness, robot.nominal_tendon_stiffness)
    assert np.array_equal(robot.model.opt.gravity, robot.nominal_gravity)
    env.close()


def test_dynamic_stiffness_follows_its_sinusoid() -> None:
    env = gym.make("tbench/Tracking-v0", bars=3, perturbations=[("dynamic_stiffness", (0.4, 1.0))])
    env.reset(seed=0)
    robot = env.unwrapped.robot
    passive = robot.nominal_tendon_stiffness > 0
    seen = []
    for _ in range(50):  # one full period at 1 Hz
        env.step(np.zeros(6, dtype=np.float32))
        seen.append(robot.model.tendon_stiffness[passive][0] / robot.nominal_tendon_stiffness[passive][0])
    assert min(seen) == pytest.approx(0.6, abs=0.01) and max(seen) == pytest.approx(1.4, abs=0.01)
    env.close()


def test_actuation_bias_reaches_the_motors_not_the_cost() -> None:
    env = gym.make("tbench/Tracking-v0", bars=3, perturbations=[("actuation_bias", 0.06)])
    env.reset(seed=2)
    *_, info = env.step(np.zeros(6, dtype=np.float32))
    sent = env.unwrapped.robot.data.ctrl
    bias = env.unwrapped.perturbations[0].bias
    assert info["cmd_length"] == pytest.approx(np.full(6, 0.45))
    assert sent == pytest.approx(np.clip(0.45 + bias, 0.1, 0.8))
    assert np.any(np.abs(bias) > 1e-3)
    env.close()


def test_obs_noise_changes_what_is_seen_not_the_physics() -> None:
    clean = gym.make("tbench/Tracking-v0", bars=3)
    noisy = gym.make("tbench/Tracking-v0", bars=3, perturbations=[("obs_noise", 0.1)])
    o1, _ = clean.reset(seed=4)
    o2, _ = noisy.reset(seed=4)
    assert np.array_equal(clean.unwrapped.robot.data.qpos, noisy.unwrapped.robot.data.qpos)
    assert 0.02 < np.std(o1[:18] - o2[:18]) < 0.3


def test_user_registered_family_and_bad_levels() -> None:
    @register_perturbation("test_push", levels=(1.0,), unit="N")
    class Push(Perturbation):
        """Constant push."""

        def __init__(self, level: float) -> None:
            self.force = level

    try:
        env = gym.make("tbench/Tracking-v0", bars=3, perturbations=[("test_push", 1.0)])
        env.reset(seed=0)
        assert env.unwrapped.perturbations[0].force == 1.0
    finally:
        PERTURBATIONS.pop("test_push")
    with pytest.raises(ValueError, match="unknown perturbation"):
        make_perturbation("wind", 1.0)
    with pytest.raises(ValueError, match="stiffness level must be > 0"):
        make_perturbation("stiffness", -1.0)
    with pytest.raises(ValueError, match="already registered"):
        register_perturbation("slope", levels=(0,), unit="deg")(Perturbation)


def test_a_users_model_edits_are_undone_at_the_next_reset() -> None:
    """Friction, masses and a cable's stiffness edited by a plugin perturbation leave no trace."""
    import mujoco

    from tensegrity_bench.envs.perturbations import PERTURBATIONS, Perturbation, register_perturbation
    from tensegrity_bench.envs.robot import Robot
    from tensegrity_bench.envs.tensegrity_env import TensegrityEnv

    name = "test-heavy-and-slippery"
    if name not in PERTURBATIONS:

        @register_perturbation(name, levels=(1,), unit="-")
        class HeavySlippery(Perturbation):
            """Edits the model on the first episode only."""

            def __init__(self, level: object) -> None:
                self.episodes = 0

            def reset(self, robot: Robot, rng: np.random.Generator) -> None:
                self.episodes += 1
                if self.episodes == 1:
                    model = robot.model
                    model.geom_friction[:, 0] = 0.2
                    model.body_mass[1:] *= 3.0
                    model.tendon_stiffness[0] = 50.0
                    model.opt.timestep = 0.0011
                    mujoco.mj_setConst(model, robot.data)

    edited, clean = TensegrityEnv(task="turn-ccw", perturbations=[(name, 1)]), TensegrityEnv(task="turn-ccw")
    actions = np.random.default_rng(0).uniform(-1, 1, (40, 6)).astype(np.float32)
    edited.reset(seed=5)
    for a in actions:
        edited.step(a)
    assert edited.robot.model.opt.timestep == 0.0011
    for env in (edited, clean):
        env.reset(seed=6)
        for a in actions:
            env.step(a)
    assert np.array_equal(edited.robot.data.qpos, clean.robot.data.qpos)
    assert np.array_equal(edited.robot.data.qvel, clean.robot.data.qvel)


def test_a_hook_written_against_the_env_still_gets_the_env_with_a_warning() -> None:
    """Perturbations of the old ``reset(env, rng)`` signature keep working for one release."""
    from tensegrity_bench.envs.tensegrity_env import TensegrityEnv

    seen: list[object] = []

    class Legacy(Perturbation):
        def reset(self, env: object, rng: np.random.Generator) -> None:
            seen.append(env)

        def before_step(self, robot: object, t: float) -> None:
            seen.append(robot)

    with pytest.warns(DeprecationWarning, match=r"reset\(env, \.\.\.\) is deprecated"):
        env = TensegrityEnv(task="turn-ccw", perturbations=[Legacy()])
    env.reset(seed=0)
    env.step(np.zeros(6, dtype=np.float32))
    assert seen == [env, env.robot]


def test_the_old_import_path_is_the_same_registry() -> None:
    import tensegrity_bench.envs.perturbations as new
    import tensegrity_bench.perturbations as old

    assert old.PERTURBATIONS is new.PERTURBATIONS and old.Perturbation is new.Perturbation
    assert set(old.__all__) <= set(dir(new))
