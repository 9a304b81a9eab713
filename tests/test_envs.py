"""Task envs: API checkers, determinism, finite random rollouts and the paper's rewards from info."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env

import tensegrity_bench  # noqa: F401  (registers the ids)
from tensegrity_bench.envs import ENV_IDS

from .conftest import XEON_NUMERICS

# The paper's reward constants (Sec. IV-C), written here rather than imported from the code under test.
LAMBDA_1 = LAMBDA_2 = LAMBDA_TURN = 50.0
LAMBDA_C = 0.01  # 1/m^2
SIGMA_TR = 0.15  # m, the tracking potential's lateral tolerance (the authors' code)

CASES = [(env_id, bars, mode) for env_id in ENV_IDS for bars in (3, 5) for mode in ("flat", "graph")]


@pytest.mark.parametrize(("env_id", "bars", "obs_mode"), CASES)
def test_gymnasium_and_sb3_checkers(env_id: str, bars: int, obs_mode: str) -> None:
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env = gym.make(env_id, bars=bars, obs_mode=obs_mode)
    gym_check_env(env.unwrapped, skip_render_check=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an SB3 warning about the spaces is a failure here ...
        # ... except SB3's advice to flatten 2-D arrays, which is what the graph mode is for.
        warnings.filterwarnings("ignore", message=".*unconventional shape.*")
        sb3_check_env(env.unwrapped, warn=True, skip_render_check=True)
    env.close()


def test_module_prefix_makes_without_an_import() -> None:
    env = gym.make("tensegrity_bench:tbench/TurnCW-v0", bars=4)
    assert env.spec is not None and env.spec.max_episode_steps == 500
    env.close()


def _rollout(env_id: str, seed: int, steps: int, **kwargs) -> tuple[list[np.ndarray], list[float]]:
    env = gym.make(env_id, **kwargs)
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    observations, rewards = [obs], []
    for _ in range(steps):
        obs, reward, *_ = env.step(env.action_space.sample())
        observations.append(obs)
        rewards.append(reward)
    env.close()
    return observations, rewards


def test_same_seed_same_rollout() -> None:
    a = _rollout("tbench/Tracking-v0", 7, 60, bars=3)
    b = _rollout("tbench/Tracking-v0", 7, 60, bars=3)
    c = _rollout("tbench/Tracking-v0", 8, 60, bars=3)
    assert all(np.array_equal(x, y) for x, y in zip(a[0], b[0], strict=True)) and a[1] == b[1]
    assert not np.array_equal(a[0][0], c[0][0])


@pytest.mark.parametrize("bars", [3, 4, 5])
def test_random_actions_stay_finite_without_warnings(bars: int) -> None:
    env = gym.make("tbench/Tracking-v0", bars=bars, max_episode_steps=1000)
    env.reset(seed=bars)
    env.action_space.seed(bars)
    for _ in range(1000):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert np.all(np.isfinite(obs)) and math.isfinite(reward)
        assert not terminated, info.get("failure")
    assert int(env.unwrapped.robot.data.warning.number.sum()) == 0
    assert truncated
    env.close()


def _tracking_potential(p: np.ndarray, p0: np.ndarray, target: np.ndarray) -> float:
    d_tr = (target - p0) / np.linalg.norm(target - p0)
    rel = p - p0
    d_a = d_tr @ rel
    d_b = abs(d_tr[0] * rel[1] - d_tr[1] * rel[0])  # |d_tr x (p - p0)| in the plane
    return LAMBDA_1 * d_a * math.exp(-(d_b**2) / (2 * SIGMA_TR**2)) - LAMBDA_2 * np.linalg.norm(p - target)


@pytest.mark.parametrize("env_id", [e for e in ENV_IDS if e.endswith("-v0")])
def test_rewards_match_the_paper_formulas(env_id: str) -> None:
    env = gym.make(env_id, bars=3)
    _, info = env.reset(seed=3)
    nominal = env.unwrapped.robot.nominal_length
    env.action_space.seed(3)
    com, yaw = info["com_xy"], info["yaw"]
    for _ in range(150):
        _, reward, _, _, info = env.step(env.action_space.sample())
        p0, p = info["start_xy"], info["com_xy"]
        cost = LAMBDA_C * float(np.sum((info["cmd_length"] - nominal) ** 2))
        if env_id == "tbench/Tracking-v0":
            task = _tracking_potential(p, p0, info["target_xy"]) - _tracking_potential(com, p0, info["target_xy"])
        else:
            d = 1.0 if env_id == "tbench/TurnCCW-v0" else -1.0
            drift = -LAMBDA_TURN * np.sum((p - p0) ** 2) + LAMBDA_TURN * np.sum((com - p0) ** 2)
            task = d * (info["yaw"] - yaw) + drift
        assert info["reward_ctrl"] == pytest.approx(cost, rel=1e-9, abs=1e-12)
        assert info["reward_task"] == pytest.approx(task, rel=1e-9, abs=1e-9)
        assert reward == pytest.approx(info["reward_task"] - info["reward_ctrl"], rel=1e-12, abs=1e-12)
        assert np.all((info["cmd_length"] >= 0.1) & (info["cmd_length"] <= 0.8))
        com, yaw = p, info["yaw"]
    env.close()


def test_action_maps_linearly_onto_the_length_range() -> None:
    env = gym.make("tbench/Tracking-v0", bars=3)
    env.reset(seed=0)
    robot = env.unwrapped.robot
    assert robot.command_lengths(-np.ones(6)) == pytest.approx(np.full(6, 0.1))
    assert robot.command_lengths(np.ones(6)) == pytest.approx(np.full(6, 0.8))
    assert robot.command_lengths(np.zeros(6)) == pytest.approx(np.full(6, 0.45))
    env.close()


def test_graph_contract_is_the_same_for_every_bar_count() -> None:
    for bars in (3, 4, 5):
        env = gym.make("tbench/Tracking-v0", bars=bars, obs_mode="graph")
        obs, _ = env.reset(seed=0)
        u = env.unwrapped
        assert obs["nodes"].shape == (2 * bars, 8) and obs["edges"].shape == (8 * bars, 4)
        assert u.edge_index.shape == (2, 8 * bars) and u.active_edges.shape == (2 * bars,)
        assert np.all(u.edge_type[u.active_edges] == 2)
        env.close()


@pytest.mark.parametrize("bars", [3, 5])
def test_graph_edges_are_the_cap_to_cap_distances_and_nodes_the_caps(bars: int) -> None:
    """The env reads cable distances from MuJoCo's tendon lengths; they must equal the geometry."""
    env = gym.make("tbench/Tracking-v0", bars=bars, obs_mode="graph")
    env.reset(seed=1)
    u = env.unwrapped
    rng = np.random.default_rng(0)
    for _ in range(30):
        obs, *_ = env.step(rng.uniform(-1, 1, 2 * bars).astype(np.float32))
    caps = u.robot.caps()
    src, dst = u.edge_index
    distance = np.linalg.norm(caps[dst] - caps[src], axis=1)
    np.testing.assert_allclose(obs["edges"][:, 0], distance, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(obs["nodes"][:, :3], caps - caps.mean(axis=0), atol=1e-6)
    np.testing.assert_allclose(obs["nodes"][:, 3:6], u.robot.cap_velocities(), rtol=1e-6, atol=1e-6)
    env.close()


@pytest.mark.parametrize(("bars", "obs_mode"), [(3, "flat"), (3, "graph"), (5, "flat"), (5, "graph")])
def test_fast_observation_equals_the_reference_contract(bars: int, obs_mode: str) -> None:
    from tensegrity_bench.envs.tensegrity_env import observation_from_caps

    env = gym.make("tbench/Tracking-v0", bars=bars, obs_mode=obs_mode)
    env.reset(seed=2)
    u = env.unwrapped
    rng = np.random.default_rng(1)
    for _ in range(20):
        obs, *_ = env.step(rng.uniform(-1, 1, 2 * bars).astype(np.float32))
    task = u.task.task_vector(u.robot.com_xy())
    ref = observation_from_caps(obs_mode, u.robot.caps(), u.robot.cap_velocities(), task, u.edge_index, u._edge_onehot)
    pairs = [(obs[k], ref[k]) for k in ("nodes", "edges")] if obs_mode == "graph" else [(obs, ref)]
    for got, want in pairs:
        assert got.dtype == want.dtype == np.float32 and got.shape == want.shape
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-6)
    assert env.observation_space.contains(obs)
    env.close()


def test_noisy_caps_give_noisy_edge_distances() -> None:
    env = gym.make("tbench/Tracking-v0", bars=3, obs_mode="graph", perturbations=[("obs_noise", 0.05)])
    obs, _ = env.reset(seed=0)
    u = env.unwrapped
    rods = u.edge_type == 0
    true = np.linalg.norm(np.diff(u.robot.caps()[u.edge_index.T], axis=1)[:, 0], axis=1)
    assert np.abs(obs["edges"][rods, 0] - true[rods]).max() > 1e-3  # a rod's observed length moves with the noise
    env.close()


def test_unmodified_sb3_sac_trains_on_tracking() -> None:
    from stable_baselines3 import SAC

    env = gym.make("tbench/Tracking-v0", bars=3)
    model = SAC("MlpPolicy", env, learning_starts=64, batch_size=32, seed=0, verbose=0)
    model.learn(total_timesteps=200)
    action, _ = model.predict(env.reset(seed=0)[0], deterministic=True)
    assert action.shape == (6,) and np.all(np.abs(action) <= 1)
    env.close()


def test_a_diverged_simulation_terminates_and_is_named() -> None:
    env = gym.make("tbench/Tracking-v0", bars=3, obs_mode="graph")
    env.reset(seed=0)
    env.unwrapped.robot.data.qvel[:] = np.nan  # what a diverging integrator leaves behind
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert terminated and not truncated and info["failure"] == "non-finite state"
    assert reward == 0.0 and all(np.all(np.isfinite(v)) for v in obs.values())
    env.reset(seed=0)
    env.unwrapped.robot.data.qvel[:] = 500.0  # fast but finite: a blow-up MuJoCo did not catch
    *_, info = env.step(env.action_space.sample())
    assert info.get("failure") in ("blow-up", "non-finite state")
    env.close()


# v1 constants, written literally from docs/versions.md (not imported from the code under test).
V1_DT = 0.02  # s per control step
V1_CTRL = 0.01  # servo-error cost weight
V1_TRACK_D, V1_TRACK_SIGMA = 3.0, 0.15  # m
V1_TURN_DEAD_ZONE, V1_TURN_DRIFT, V1_ALIVE, V1_STOP = 0.5, 50.0, 0.1, 0.1


def _v1_tracking_potential(p: np.ndarray, p0: np.ndarray, target: np.ndarray) -> float:
    u = (target - p0) / np.linalg.norm(target - p0)
    rel = p - p0
    d_a, d_b = float(u @ rel), float(abs(u[0] * rel[1] - u[1] * rel[0]))
    ditch = 150.0 * (1.0 - abs(V1_TRACK_D - d_a) / V1_TRACK_D) * math.exp(-(d_b**2) / (2 * V1_TRACK_SIGMA**2))
    return (2.0 / 3.0) * (ditch - 50.0 * float(np.linalg.norm(p - target)))


@pytest.mark.parametrize("env_id", ["tbench/Tracking-v1", "tbench/TurnCCW-v1", "tbench/TurnCW-v1"])
def test_v1_rewards_recompute_from_info(env_id: str) -> None:
    env = gym.make(env_id, bars=3)
    _, info = env.reset(seed=3)
    assert env.unwrapped.version == 1 and env.unwrapped.robot.has_torque_speed_limit
    if env_id == "tbench/Tracking-v1":
        assert np.linalg.norm(info["target_xy"] - info["start_xy"]) == pytest.approx(V1_TRACK_D)
        assert abs(info["target_offset"]) <= math.radians(30.0)
    env.action_space.seed(3)
    com, yaw = info["com_xy"], info["yaw"]
    for _ in range(150):
        _, reward, terminated, _, info = env.step(env.action_space.sample())
        p0, p = info["start_xy"], info["com_xy"]
        cost = V1_CTRL * float(np.sum((info["cmd_length"] - info["active_length"]) ** 2))
        if env_id == "tbench/Tracking-v1":
            target = info["target_xy"]
            task = _v1_tracking_potential(p, p0, target) - _v1_tracking_potential(com, p0, target)
            alive = 0.0
            assert terminated == (np.linalg.norm(p - target) < 0.05)
        else:
            d = 1.0 if env_id == "tbench/TurnCCW-v1" else -1.0

            def potential(q: np.ndarray, start: np.ndarray = p0) -> float:
                return -V1_TURN_DRIFT * max(float(np.linalg.norm(q - start)) - V1_TURN_DEAD_ZONE, 0.0) ** 2

            task = d * (info["yaw"] - yaw) / V1_DT + potential(p) - potential(com)
            alive = V1_ALIVE
            still = np.all(np.abs(env.unwrapped.robot.data.qvel) <= V1_STOP)
            assert terminated == still and (info.get("termination") == "stopped") == still
        assert info["reward_ctrl"] == pytest.approx(cost, rel=1e-9, abs=1e-12)
        assert info["reward_task"] == pytest.approx(task, rel=1e-9, abs=1e-9)
        assert info["reward_alive"] == alive
        assert reward == pytest.approx(info["reward_task"] + alive - info["reward_ctrl"], rel=1e-12, abs=1e-12)
        com, yaw = p, info["yaw"]
        if terminated:
            break
    env.close()


def test_v1_turning_without_alive_has_no_bonus_and_no_stop() -> None:
    env = gym.make("tbench/TurnCCW-v1", alive=False)
    env.reset(seed=0)
    for _ in range(60):  # standing still at the held commands: v1 with the bonus would stop
        _, reward, terminated, _, info = env.step(np.zeros(6, dtype=np.float32))
        assert not terminated and info["reward_alive"] == 0.0
        assert reward == pytest.approx(info["reward_task"] - info["reward_ctrl"], rel=1e-12, abs=1e-12)
    env.close()
    with pytest.raises(ValueError, match="does not take keywords"):
        gym.make("tbench/Tracking-v1", alive=False)


def test_v1_heading_is_v0_heading_plus_pi() -> None:
    env = gym.make("tbench/Tracking-v1")
    env.reset(seed=0)
    robot = env.unwrapped.robot
    caps = robot.caps().copy()
    lateral = caps[1::2].mean(axis=0) - caps[0::2].mean(axis=0)  # odd (right) minus even (left) ring
    o = -lateral  # the authors' o = mean(even caps) - mean(odd caps)
    assert robot.yaw(caps) == pytest.approx(math.atan2(-o[0], o[1]))
    v0 = math.atan2(-lateral[0], lateral[1])
    assert math.remainder(robot.yaw(caps) - v0 - math.pi, math.tau) == pytest.approx(0.0, abs=1e-12)
    env.close()


# Final CoM, yaw and return of fixed action sequences, recorded with the code before v1 landed
# (commit aa48be3): v1 must leave the v0 ids' physics, rewards and resets bit for bit as they were.
# One recording per numerics class (conftest.XEON_NUMERICS): the `avx512` one on the Xeons of that
# commit, the `avx2` one on a 2-core AMD EPYC with AVX2 only (2026-12-20), by aa48be3's code on the
# committed v0 model (the model this code loads; that commit generated it on the fly); a 2-core AMD
# EPYC with AVX-512 but no AVX512_SPR gives the `avx2` one bit for bit (2026-12-21).
V0_REFERENCE = [
    (
        "tbench/Tracking-v0",
        3,
        {},
        (-0.24052054918116986, 1.0516850885895423, -1.0680688595060674, -106.14000835344768),
        (-0.13826028611976626, 1.1411342178083497, -1.0706644476551113, -87.2500666845878),
    ),
    (
        "tbench/TurnCCW-v0",
        5,
        {},
        (0.6714291205260694, -0.8444374436565962, 2.520448544006984, -59.308280945865334),
        (0.6178722235147901, -0.9692972326278124, 2.517852955857962, -67.18145553794405),
    ),
    (
        "tbench/TurnCW-v0",
        7,
        {"obs_mode": "graph"},
        (0.35663262691133835, -0.23684705551508067, 2.7911213428556856, -11.075598009930246),
        (0.3021055712269899, -0.27440502710290976, 3.268156970875556, -10.716760389258082),
    ),
    (
        "tbench/Tracking-v0",
        11,
        {"perturbations": [("slope", 10.0), ("dynamic_stiffness", (0.4, 1.0))]},
        (0.5268500834149984, -0.1054153469338911, -3.079029464321397, -55.31818297092214),
        (-0.5085030243724633, -0.2063116416775534, -2.5627767238379837, 24.817995267608858),
    ),
]


@pytest.mark.parametrize(("env_id", "seed", "kwargs", "avx512", "avx2"), V0_REFERENCE)
def test_v0_ids_reproduce_the_episodes_recorded_before_v1(
    env_id: str, seed: int, kwargs: dict, avx512: tuple, avx2: tuple
) -> None:
    env = gym.make(env_id, bars=3, **kwargs)
    _, info = env.reset(seed=seed)
    ret = 0.0
    for k in range(200):
        _, reward, _, _, info = env.step(np.sin(0.05 * k + np.arange(6)).astype(np.float32))
        ret += reward
    got = (*info["com_xy"], info["yaw"], ret)
    assert got == pytest.approx(avx512 if XEON_NUMERICS else avx2, rel=1e-9, abs=1e-9)
    env.close()


def test_torque_speed_limit_follows_the_authors_formula_and_bounds_reel_in() -> None:
    from tensegrity_bench.envs.robot import Robot, TorqueSpeedLimit
    from tensegrity_bench.generator.cache import load_morphology

    robot = Robot(load_morphology(3))
    limit = TorqueSpeedLimit.of(robot.model)
    assert limit is not None and TorqueSpeedLimit.of(Robot(load_morphology(3, physics="v0")).model) is None
    speeds = np.array([0.3, 0.0, -0.05, -0.1, -0.17, -0.5])  # m/s, < 0 reeling in
    robot.data.actuator_velocity[:] = speeds
    limit.apply(robot.model, robot.data)
    expected = [max(-267.0, min(-4.0, 267.0 * (-v / 0.17 - 1.0))) for v in speeds]  # authors' code
    assert robot.model.actuator_forcerange[:, 0] == pytest.approx(expected)
    # Step response from the settled home pose: one cable to its minimum reels in at most 0.17 m/s.
    mujoco.mj_resetDataKeyframe(robot.model, robot.data, robot.model.key("home").id)
    mujoco.mj_step1(robot.model, robot.data)
    command = robot.nominal_length.copy()
    command[0] = 0.1
    fastest = 0.0
    for _ in range(100):
        robot.step(command)
        fastest = max(fastest, -float(robot.data.actuator_velocity[0]))
    assert 0.05 < fastest < 0.17


def test_info_lists_the_v1_ids_first_and_no_suite_mixes_versions(monkeypatch, capsys) -> None:
    from tensegrity_bench.evaluation.suites import SUITES

    from .test_cli import run_cli

    assert run_cli(["info"], monkeypatch) == 0
    out = capsys.readouterr().out
    assert "tbench/Tracking-v1, tbench/Tracking-v0" in out and "tbench/TurnCW-v1, tbench/TurnCW-v0" in out
    for name, build in SUITES.items():
        versions = {c.version for c in build().cells}
        assert versions == ({0} if name.endswith("-v0") else {1}), name
