"""SAC core: networks, log-probabilities, losses and temperature, replay, resume, export -> eval, CLI errors."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from tensegrity_bench.baselines import edge_kernel, packed, rundir
from tensegrity_bench.baselines.graph_batch import GraphFeaturizer
from tensegrity_bench.baselines.networks import GraphActor, GraphPlan, TwinCritic
from tensegrity_bench.baselines.replay import ReplayBuffer
from tensegrity_bench.baselines.sac import GraphPolicyNet, SACAgent, SACConfig, export, train
from tensegrity_bench.policy import Policy

from .test_cli import run_cli


def _graph(bars: int):
    env = gym.make("tbench/Tracking-v0", bars=bars).unwrapped
    return env, torch.as_tensor(env.edge_index), torch.as_tensor(env.edge_type), torch.as_tensor(env.active_edges)


@pytest.mark.parametrize("layers", [1, 2, 3])
@pytest.mark.parametrize("batch", [1, 128])
def test_fast_graph_actor_equals_the_straightforward_one(layers: int, batch: int) -> None:
    _, index, types, active = _graph(3)
    torch.manual_seed(layers)
    actor = GraphActor(layers)
    nodes, edges = GraphFeaturizer(index, types)(torch.randn(batch, 38))
    mu_fast, ls_fast = actor.planned(nodes, edges, GraphPlan(index, active))
    actor.fast = False
    mu_naive, ls_naive = actor(nodes, edges, index, active)
    assert torch.allclose(mu_fast, mu_naive, atol=1e-5) and torch.allclose(ls_fast, ls_naive, atol=1e-5)


@pytest.mark.parametrize("bars", [3, 5])
def test_fused_edge_block_equals_the_torch_fast_path_and_the_naive_one(bars: int) -> None:
    """Outputs and every parameter's gradient: compiled edge block vs torch ops vs the formula as written."""
    assert edge_kernel.available(), "numba is a core dependency; the compiled edge block must run in CI"
    _, index, types, active = _graph(bars)
    nodes, edges = GraphFeaturizer(index, types)(torch.randn(64, 6 * 2 * bars + 2))
    plan = GraphPlan(index, active)
    results = []
    for fast, fused in ((True, True), (True, False), (False, False)):
        torch.manual_seed(7)
        actor = GraphActor(2, fast=fast, fused=fused)
        mu, log_std = actor.planned(nodes, edges, plan) if fast else actor(nodes, edges, index, active)
        (mu.square().sum() + log_std.sum()).backward()
        results.append((mu.detach(), [p.grad for p in actor.parameters()]))
    (mu_fused, g_fused), (mu_torch, g_torch), (mu_naive, g_naive) = results
    assert torch.allclose(mu_fused, mu_torch, atol=1e-6)
    assert all(torch.allclose(a, b, rtol=1e-5, atol=1e-6) for a, b in zip(g_fused, g_torch, strict=True))
    assert torch.allclose(mu_fused, mu_naive, atol=1e-5)
    assert all(torch.allclose(a, b, rtol=1e-4, atol=1e-5) for a, b in zip(g_fused, g_naive, strict=True))


@pytest.mark.parametrize("one_projection", [True, False])
def test_edge_sum_equals_its_torch_expression_in_both_layouts(one_projection: bool) -> None:
    """The kernel on one [B, V, 2 d_h] projection with the bias (batch >= FOLD_MIN_BATCH) and on separate
    halves (below it): output and gradients of the projections, bias and W_e against the torch expression;
    without a gradient (no ReLU mask kept) the same output bits."""
    from tensegrity_bench.baselines.networks import _edge_sum

    _, index, types, active = _graph(4)
    plan = GraphPlan(index, active)
    gen = torch.Generator().manual_seed(3)
    batch, nodes, h = 9, 8, 16
    edges = GraphFeaturizer(index, types)(torch.randn(batch, 6 * nodes + 2, generator=gen))[1]
    edges = edges.index_select(1, plan.order)
    both = torch.randn(batch, nodes, 2 * h, generator=gen, requires_grad=True)
    bias = torch.randn(h, generator=gen, requires_grad=True)
    w_e = torch.randn(h, 4, generator=gen, requires_grad=True)
    weight = torch.randn(batch, nodes, h, generator=gen)
    recv, send = both.split(h, dim=-1)
    reference = _edge_sum(recv + bias, send, edges, w_e, plan)
    wrt = (both, bias, w_e)
    expected = torch.autograd.grad((reference * weight).sum(), wrt)
    if one_projection:
        fused = edge_kernel.edge_sum(both, None, bias, edges, w_e, plan.sender, plan.k)
    else:
        fused = edge_kernel.edge_sum(recv + bias, send, None, edges, w_e, plan.sender, plan.k)
    grads = torch.autograd.grad((fused * weight).sum(), wrt)
    assert torch.allclose(fused, reference, atol=1e-6)
    assert all(torch.allclose(a, b, rtol=1e-5, atol=1e-6) for a, b in zip(grads, expected, strict=True))
    with torch.no_grad():
        inputs = (both, None, bias) if one_projection else (recv + bias, send, None)
        assert torch.equal(edge_kernel.edge_sum(*inputs, edges, w_e, plan.sender, plan.k), fused)


OPCHECKS = ("test_schema", "test_faketensor")


@pytest.mark.parametrize("one_projection", [True, False])
def test_edge_kernel_custom_ops_pass_torch_s_op_checks(one_projection: bool) -> None:
    """The loops as registered for torch.compile: their schema and fake (traced) outputs agree with the real op.
    (opcheck's AOT-dispatch tests compile and are left to the compiled-update test.)"""
    gen = torch.Generator().manual_seed(0)
    batch, nodes, k, hidden = 4, 6, 4, 16
    recv = torch.randn(batch, nodes, (2 if one_projection else 1) * hidden, generator=gen)
    send = None if one_projection else torch.randn(batch, nodes, hidden, generator=gen)
    edges, w_e = torch.randn(batch, nodes * k, 4, generator=gen), torch.randn(hidden, 4, generator=gen)
    sender = torch.randint(0, nodes, (nodes * k,), generator=gen)
    for keep_mask in (True, False):
        args = (recv, send, torch.randn(hidden, generator=gen), edges, w_e, sender, k, keep_mask)
        torch.library.opcheck(torch.ops.tbench.edge_forward.default, args, test_utils=OPCHECKS)
    _, mask = torch.ops.tbench.edge_forward(*args[:-1], True)
    send_shape = [] if send is None else list(send.shape)
    grad = torch.randn(batch, nodes, hidden, generator=gen)
    args = (grad, mask, sender, k, list(recv.shape), send_shape)
    torch.library.opcheck(torch.ops.tbench.edge_backward.default, args, test_utils=OPCHECKS)


def test_edge_kernel_takes_the_four_edge_features_it_is_written_for() -> None:
    x = torch.zeros(2, 3, 8)
    with pytest.raises(ValueError, match="takes 4 edge features, got 3"):
        edge_kernel.edge_sum(
            x, None, None, torch.zeros(2, 3, 3), torch.zeros(4, 3), torch.zeros(3, dtype=torch.long), 1
        )


def _random_buffer(terminal_share: float = 0.0) -> ReplayBuffer:
    """300 random 3-bar transitions (obs 38, action 6), a ``terminal_share`` of them terminal."""
    buffer = ReplayBuffer(300, 38, 6)
    gen = np.random.default_rng(0)
    for _ in range(300):
        obs, action, reward, next_obs = gen.normal(size=38), gen.uniform(-1, 1, 6), gen.normal(), gen.normal(size=38)
        buffer.add(obs, action, reward, next_obs, terminal_share > 0 and gen.random() < terminal_share)
    return buffer


def test_fused_sac_updates_equal_the_torch_path() -> None:
    """30 G-SAC-2 updates from the same batches and seeds: the same parameters with and without the compiled block."""
    env = gym.make("tbench/Tracking-v1", bars=3)
    buffer = _random_buffer()
    params = []
    for fused in (True, False):
        torch.manual_seed(0)
        agent = SACAgent(SACConfig(algo="g-sac"), env)
        agent.actor.actor.fused = fused
        rng = np.random.default_rng(1)
        for _ in range(30):
            agent.update(buffer.sample(128, rng))
        params.append([p.detach() for p in (*agent.actor.parameters(), *agent.critic.parameters())])
    assert all(torch.allclose(a, b, rtol=1e-5, atol=1e-6) for a, b in zip(*params, strict=True))


def _agent_state(agent: SACAgent) -> list[torch.Tensor]:
    nets = (agent.actor, agent.critic, agent.critic_target)
    tensors = [p.detach() for net in nets for p in net.parameters()] + [agent.log_alpha.detach()]
    for opt in (agent.opt_q, agent.opt_pi, agent.opt_alpha):
        tensors += [t for state in opt.state.values() for t in (state["exp_avg"], state["exp_avg_sq"], state["step"])]
    return tensors


@pytest.mark.parametrize(("algo", "layers"), [("m-sac", 2), ("g-sac", 1), ("g-sac", 2), ("g-sac", 3)])
def test_hand_written_gradients_give_the_bits_of_autograd(algo: str, layers: int) -> None:
    """25 updates from the same seeds and batches (some terminal): every parameter, Adam moment and
    step count, and every loss, equal bit for bit between ``update`` and the autograd ``update_reference``."""
    env = gym.make("tbench/Tracking-v1", bars=3)
    buffer = _random_buffer(terminal_share=0.1)
    runs = []
    for reference in (False, True):
        torch.manual_seed(0)
        agent = SACAgent(SACConfig(algo=algo, layers=layers), env)
        update = agent.update_reference if reference else agent.update
        initial = [t.clone() for t in _agent_state(agent)]
        rng = np.random.default_rng(1)
        losses = [update(buffer.sample(128, rng)) for _ in range(25)]
        runs.append((_agent_state(agent), [torch.cat([v.reshape(-1) for v in step.values()]) for step in losses]))
    (state, losses), (state_ref, losses_ref) = runs
    assert len(state) == len(state_ref) and int(state[-1]) == 25  # Adam took every step on both sides
    assert all(torch.equal(a, b) for a, b in zip(state, state_ref, strict=True))
    assert all(torch.equal(a, b) for a, b in zip(losses, losses_ref, strict=True))
    assert not any(torch.equal(a, b) for a, b in zip(initial, state, strict=False))  # every parameter has moved


@pytest.mark.parametrize(("bars", "layers"), [(3, 1), (3, 2), (5, 3)])
def test_hand_written_graph_actor_backward_gives_the_bits_of_autograd(bars: int, layers: int) -> None:
    """mu, log sigma and every parameter's gradient of the fast fused graph actor: the hand-written
    backward against autograd, bit for bit, with log sigma clamped for part of the batch."""
    env = gym.make("tbench/Tracking-v1", bars=bars)
    torch.manual_seed(bars + layers)
    net = GraphPolicyNet(GraphActor(layers), env)
    obs = torch.randn(64, env.observation_space.shape[0])
    with torch.no_grad():  # about half the log sigmas above LOG_STD_MAX = 2: the clamp's gradient
        net.actor.head2.bias[1] += 2.0 - net(obs)[1].median()
    grad_mu, grad_log_std = torch.randn(2, 64, env.action_space.shape[0])
    mu, log_std = net(obs)
    torch.autograd.backward((mu, log_std), (grad_mu, grad_log_std))
    with torch.no_grad():
        saving = net.forward_saving(obs)
        assert saving is not None
        mu_hand, log_std_hand, saved = saving
        hand = net.backward(grad_mu, grad_log_std, saved)
    assert 0.2 < float((log_std == 2.0).float().mean()) < 0.8
    assert torch.equal(mu, mu_hand) and torch.equal(log_std, log_std_hand)
    assert all(torch.equal(p.grad, g) for p, g in zip(net.parameters(), hand, strict=True))


def test_hand_written_graph_backward_leaves_what_it_does_not_cover_to_autograd() -> None:
    """A batch below the fold size, the torch-only edge block and the naive actor: no saved pass."""
    env = gym.make("tbench/Tracking-v1", bars=3)
    net = GraphPolicyNet(GraphActor(2), env)
    obs = torch.randn(128, env.observation_space.shape[0])
    assert net.forward_saving(obs) is not None and net.forward_saving(obs[:8]) is None
    net.actor.fused = False
    assert net.forward_saving(obs) is None
    net.actor.fused, net.actor.fast = True, False
    assert net.forward_saving(obs) is None


@pytest.mark.parametrize("algo", ["m-sac", "g-sac"])
def test_a_compiled_update_stays_close_to_the_eager_one(algo: str) -> None:
    """The compiled SAC update (other kernels, the same noise; G-SAC's edge block as custom ops) against the
    eager one, from the same state and batches: after one update every parameter within float rounding's
    reach; after 20 still close, not equal."""
    env = gym.make("tbench/Tracking-v1", bars=3)
    buffer = _random_buffer(terminal_share=0.1)
    agents = []
    for compile_ in (False, True):
        torch.manual_seed(0)
        agents.append(SACAgent(SACConfig(algo=algo, compile=compile_, threads=1), env))
    rng = np.random.default_rng(1)
    batches = [buffer.sample(128, rng) for _ in range(20)]
    for k, batch in enumerate(batches):
        for agent in agents:
            torch.manual_seed(k)
            agent.update(batch)
        eager, fast = (_agent_state(a) for a in agents)
        if k == 0:  # Adam's first step divides by |g|, so a near-zero gradient's last bits move a parameter by ~1e-6
            assert all(torch.allclose(a, b, rtol=1e-4, atol=1e-5) for a, b in zip(eager, fast, strict=True))
    # Adam moves a parameter by about lr (3e-4) an update whatever its gradient, so 20 updates part the two by
    # at most ~2 x 20 x lr; the moments scale with the gradients and are compared after the first update only
    params = [[p.detach() for p in (*a.actor.parameters(), *a.critic.parameters())] for a in agents]
    assert all(torch.allclose(a, b, rtol=0.0, atol=0.02) for a, b in zip(*params, strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(eager, fast, strict=True))  # it is another numerics


@pytest.mark.parametrize("algo", ["m-sac", "g-sac"])
def test_act_draws_the_action_sample_draws(algo: str) -> None:
    """``act`` (inference mode, no log-probability) gives ``sample``'s action bit for bit from the same
    generator state, and tanh(mu) when deterministic: training runs act as they did before it."""
    env = gym.make("tbench/Tracking-v1", bars=3)
    torch.manual_seed(0)
    agent = SACAgent(SACConfig(algo=algo), env)
    obs, _ = env.reset(seed=0)
    x = torch.from_numpy(obs.astype(np.float32)).unsqueeze(0)
    for seed in range(5):
        torch.manual_seed(seed)
        with torch.no_grad():
            expected = agent.sample(x)[0][0].numpy()
        torch.manual_seed(seed)
        assert np.array_equal(agent.act(obs, deterministic=False), expected)
    with torch.no_grad():
        mean = torch.tanh(agent.actor(x)[0])[0].numpy()
    assert np.array_equal(agent.act(obs, deterministic=True), mean)


def test_compile_is_refused_where_it_cannot_run(monkeypatch) -> None:
    from tensegrity_bench.baselines import sac

    env = gym.make("tbench/Tracking-v1", bars=3)
    for algo, device in (("td3", "cpu"), ("g-sac", "cuda")):
        with pytest.raises(ValueError, match=rf"SAC's update \(g-sac, m-sac\) on the CPU only, got {algo} on {device}"):
            sac.check_compile(algo, device)
    monkeypatch.setattr(sac.shutil, "which", lambda name: None)
    with pytest.raises(ValueError, match=r"compile: torch.compile's CPU kernels need a C\+\+ compiler"):
        SACAgent(SACConfig(algo="m-sac", compile=True), env)


def test_compile_is_the_run_s_own(monkeypatch, capsys, tmp_path: Path) -> None:
    """config.json records --compile; a run started without it is not resumed with it (another numerics)."""
    run = tmp_path / "run"
    start = ["train", "--algo", "m-sac", "--steps", "300", "--out", str(run), "--threads", "1"]
    assert run_cli(start, monkeypatch) == 0
    assert json.loads((run / "config.json").read_text())["compile"] is False
    config = (run / "config.json").read_text()
    assert run_cli(["train", "--resume", str(run), "--steps", "400", "--compile"], monkeypatch) == 2
    err = capsys.readouterr().err
    assert "--compile with --resume" in err and "keeps the update it started with" in err and err.count("\n") == 1
    assert (run / "config.json").read_text() == config


def test_adam_step_refuses_optimizers_it_cannot_fuse() -> None:
    from tensegrity_bench.baselines.grads import adam_step

    a, b = torch.nn.Linear(2, 2), torch.nn.Linear(2, 2)
    with pytest.raises(ValueError, match="the same lr"):
        adam_step((torch.optim.Adam(a.parameters(), lr=1e-3), torch.optim.Adam(b.parameters(), lr=3e-4)))
    with pytest.raises(ValueError, match="without amsgrad"):
        adam_step((torch.optim.Adam(a.parameters(), amsgrad=True, fused=True),))


def test_fused_edge_block_is_skipped_where_it_does_not_apply() -> None:
    x = torch.zeros(2, 3, 4)
    assert edge_kernel.applies(x, x) and not edge_kernel.applies(x.double(), x)
    assert not edge_kernel.applies(torch.zeros(2, 3, 3), x)  # the loops are written for 4 edge features


def test_graph_actor_is_size_agnostic_and_featurizer_matches_env() -> None:
    actor = GraphActor(2)
    for bars in (3, 4, 5):
        env, index, types, active = _graph(bars)
        flat, _ = env.reset(seed=0)
        graph_env = gym.make("tbench/Tracking-v0", bars=bars, obs_mode="graph").unwrapped
        graph_obs, _ = graph_env.reset(seed=0)
        nodes, edges = GraphFeaturizer(index, types)(torch.as_tensor(flat)[None])
        assert torch.allclose(nodes[0], torch.as_tensor(graph_obs["nodes"]), atol=1e-6)
        assert torch.allclose(edges[0], torch.as_tensor(graph_obs["edges"]), atol=1e-6)
        mu, _ = actor(nodes, edges, index, active)
        assert mu.shape == (1, 2 * bars)


def test_squashed_gaussian_log_prob_matches_torch_distributions() -> None:
    env = gym.make("tbench/Tracking-v0", bars=3)
    agent = SACAgent(SACConfig(algo="m-sac"), env)
    obs = torch.randn(64, 38)
    torch.manual_seed(0)
    action, logp = agent.sample(obs)
    torch.manual_seed(0)
    mu, log_std = agent.actor(obs)
    u = mu + log_std.exp() * torch.randn_like(mu)
    dist = torch.distributions.TransformedDistribution(
        torch.distributions.Normal(mu, log_std.exp()), [torch.distributions.TanhTransform(cache_size=1)]
    )
    reference = dist.log_prob(torch.tanh(u)).sum(-1)
    assert torch.allclose(action, torch.tanh(u), atol=1e-6)
    assert torch.allclose(logp, reference, atol=1e-3)


def test_sac_learns_a_one_step_bandit_and_tunes_alpha() -> None:
    """Reward -|a - 0.5|^2, one-step episodes: Q fits the reward, the mean moves to 0.5, alpha falls."""
    env = gym.make("tbench/Tracking-v0", bars=3)
    torch.manual_seed(0)
    agent = SACAgent(SACConfig(algo="m-sac", gamma=0.0, lr=3e-3), env)
    rng = np.random.default_rng(0)
    buffer = ReplayBuffer(4096, 38, 6)
    obs = np.zeros(38, dtype=np.float32)
    for _ in range(4096):
        a = rng.uniform(-1, 1, 6).astype(np.float32)
        buffer.add(obs, a, -float(np.sum((a - 0.5) ** 2)), obs, True)
    alpha0 = agent.log_alpha.exp().item()
    with torch.no_grad():
        entropy0 = -agent.sample(torch.zeros(256, 38))[1].mean().item()
    for _ in range(1500):
        agent.update(buffer.sample(128, rng))
    batch = buffer.sample(256, rng)
    with torch.no_grad():
        q = agent.critic(batch[0], batch[1])
    assert float((q - batch[2]).abs().mean()) < 0.1  # gamma 0: Q is the expected reward
    mean_action = agent.act(obs, deterministic=True)
    assert np.allclose(mean_action, 0.5, atol=0.15)
    # Entropy starts above the target -|A| = -6: alpha must fall and the entropy with it, toward the target.
    with torch.no_grad():
        entropy = -agent.sample(batch[0])[1].mean().item()
    assert entropy0 > agent.target_entropy
    assert agent.log_alpha.exp().item() < 0.5 * alpha0
    assert agent.target_entropy < entropy < entropy0 - 2


def test_twin_critic_heads_are_independent() -> None:
    critic = TwinCritic(5, 2)
    q = critic(torch.randn(7, 5), torch.randn(7, 2))
    assert q.shape == (2, 7) and not torch.allclose(q[0], q[1])


def test_replay_buffer_ring_sampling_and_round_trip(tmp_path: Path) -> None:
    buf = ReplayBuffer(5, 3, 2)
    for k in range(7):
        buf.add(np.full(3, k), np.full(2, k), float(k), np.full(3, k + 1), k == 6)
    assert buf.size == 5 and buf.pos == 2
    assert sorted(buf.rewards.tolist()) == [2, 3, 4, 5, 6]
    obs, _, rew, nxt, term = buf.sample(64, np.random.default_rng(0))
    assert obs.shape == (64, 3) and set(rew.tolist()) <= {2.0, 3.0, 4.0, 5.0, 6.0}
    assert torch.equal(nxt[:, 0], obs[:, 0] + 1) and torch.equal(term, (rew == 6).float())
    buf.save(tmp_path / "r.npz")
    again = ReplayBuffer(5, 3, 2)
    again.load(tmp_path / "r.npz")
    assert np.array_equal(again.obs, buf.obs) and again.pos == buf.pos and again.size == buf.size


def _straight_and_killed(train_fn, cfg, tmp_path: Path, kill_at: int) -> tuple[Path, Path]:
    """One run trained straight through, one killed at the first episode end at or after ``kill_at``."""
    straight, killed = tmp_path / "a", tmp_path / "b"
    rundir.write_config(straight, cfg)
    train_fn(cfg, straight)
    rundir.write_config(killed, cfg)

    class Kill(Exception):
        pass

    def die(step: int, sps: float, ret: float | None) -> None:
        if step >= kill_at:
            raise Kill

    with pytest.raises(Kill):
        train_fn(cfg, killed, on_progress=die)
    return straight, killed


def test_resume_after_a_kill_continues_the_same_run(tmp_path: Path) -> None:
    # v0's 500-step episodes: checkpoints at the ends of episodes 1 and 2 (steps 500, 1000).
    cfg = SACConfig(algo="m-sac", version=0, steps=1500, eval_every=10**6, checkpoint_minutes=0.0, threads=1)
    straight, killed = _straight_and_killed(train, cfg, tmp_path, 1000)  # after the checkpoint at 500
    train(cfg, killed, resume=True)
    a, b = np.load(straight / "checkpoint" / "replay.npz"), np.load(killed / "checkpoint" / "replay.npz")
    assert all(np.array_equal(a[k], b[k]) for k in a.files)

    def returns(run: Path) -> list[tuple[str, str]]:
        with (run / "curve.csv").open() as fh:
            return [(r["step"], r["episodic_return"]) for r in csv.DictReader(fh)]

    assert returns(straight) == returns(killed) and len(returns(killed)) == 4


def test_resume_with_a_larger_budget_continues_as_if_it_had_had_it(monkeypatch, capsys, tmp_path: Path) -> None:
    """500 steps, then --resume --steps 1000, against 1000 steps straight (v0: 500-step episodes)."""
    straight, extended = tmp_path / "a", tmp_path / "b"
    common = ["train", "--algo", "m-sac", "--version", "0", "--threads", "1"]
    assert run_cli([*common, "--steps", "1000", "--out", str(straight)], monkeypatch) == 0
    assert run_cli([*common, "--steps", "500", "--out", str(extended)], monkeypatch) == 0
    capsys.readouterr()
    assert run_cli(["train", "--resume", str(extended), "--steps", "400"], monkeypatch) == 2
    assert "its checkpoint is at step 500 already" in capsys.readouterr().err
    assert json.loads((extended / "config.json").read_text())["steps"] == 500  # a refused resume changes nothing
    with rundir.locked(extended):  # held, as by another process still training it
        assert run_cli(["train", "--resume", str(extended), "--steps", "1000"], monkeypatch) == 2
    err = capsys.readouterr().err
    assert f"is being trained by another process (pid {os.getpid()})" in err and err.count("\n") == 1
    assert json.loads((extended / "config.json").read_text())["steps"] == 500
    assert run_cli(["train", "--resume", str(extended), "--steps", "1000"], monkeypatch) == 0
    assert "extending" in capsys.readouterr().out
    assert json.loads((extended / "config.json").read_text())["steps"] == 1000
    a, b = np.load(straight / "checkpoint" / "replay.npz"), np.load(extended / "checkpoint" / "replay.npz")
    assert all(np.array_equal(a[k], b[k]) for k in a.files)


def test_a_packed_checkpoint_unpacks_and_resumes_as_if_never_moved(monkeypatch, capsys, tmp_path: Path) -> None:
    """pack (actions, not observations) -> unpack -> --resume equals the run trained straight through."""
    cfg = SACConfig(algo="m-sac", version=0, steps=1500, eval_every=10**6, checkpoint_minutes=0.0, threads=1)
    straight, killed = _straight_and_killed(train, cfg, tmp_path, 1000)  # its checkpoint: step 500
    pack, moved = tmp_path / "pack", tmp_path / "moved"
    assert run_cli(["checkpoint", "pack", str(killed), str(pack)], monkeypatch) == 0
    assert "at step 500" in capsys.readouterr().out
    assert not (pack / "checkpoint").exists() and (pack / "actions" / "00000000-00000500.npz").is_file()
    assert packed.pack(killed, pack)["step"] == 500  # an older pack of the same run is replaced
    assert run_cli(["checkpoint", "unpack", str(pack), str(moved)], monkeypatch) == 0
    assert "bit-identical to the packed one" in capsys.readouterr().out
    (record,) = json.loads((moved / "carried.json").read_text())
    assert record["bit_identical"] and record["episodes"] == record["packed_episodes"] == 1
    a, b = np.load(killed / "checkpoint" / "replay.npz"), np.load(moved / "checkpoint" / "replay.npz")
    assert all(np.array_equal(a[k], b[k]) for k in a.files)
    train(cfg, moved, resume=True)
    a, b = np.load(straight / "checkpoint" / "replay.npz"), np.load(moved / "checkpoint" / "replay.npz")
    assert all(np.array_equal(a[k], b[k]) for k in a.files)
    assert _learning_curve(straight) == _learning_curve(moved)
    # The carry history travels on: a second pack of the resumed run keeps the first carry's record.
    packed.pack(moved, tmp_path / "again")
    assert len(json.loads((tmp_path / "again" / "carried.json").read_text())) == 1

    # Actions that do not give the packed buffer back are reported, not hidden.
    with np.load(pack / "actions" / "00000000-00000500.npz") as data:
        actions = data["actions"].copy()
    actions[17] = -actions[17]
    np.savez_compressed(pack / "actions" / "00000000-00000500.npz", actions=actions)
    assert packed.unpack(pack, tmp_path / "tampered")["bit_identical"] is False


def test_a_run_longer_than_its_buffer_packs_in_chunks_that_never_change(tmp_path: Path) -> None:
    """A 600-step buffer, 1500 steps: packed at 500, carried, trained to 1000 (the ring has dropped steps
    0-399), packed again over the first pack (its chunk kept byte for byte, one added), carried again
    and finished: the same run as one trained straight through."""
    cfg = SACConfig(
        algo="m-sac", version=0, steps=1500, buffer_size=600, eval_every=10**6, checkpoint_minutes=0.0, threads=1
    )
    straight, killed = _straight_and_killed(train, cfg, tmp_path, 1000)  # its checkpoint: step 500
    pack, moved, again = tmp_path / "pack", tmp_path / "m1" / "b", tmp_path / "m2" / "b"
    packed.pack(killed, pack)
    first = (pack / "actions" / "00000000-00000500.npz").read_bytes()
    packed.unpack(pack, moved)

    class Kill(Exception):
        pass

    def die(step: int, sps: float, ret: float | None) -> None:
        if step >= 1500:
            raise Kill

    with pytest.raises(Kill):
        train(cfg, moved, resume=True, on_progress=die)  # its checkpoint: step 1000, ring row 400
    shutil.copytree(pack, tmp_path / "altered")
    meta = packed.pack(moved, pack)
    assert meta["chunks"] == [[0, 500], [500, 1000]] and meta["pos"] == 400
    assert (pack / "actions" / "00000000-00000500.npz").read_bytes() == first
    record = packed.unpack(pack, again)
    assert record["bit_identical"] and len(json.loads((again / "carried.json").read_text())) == 2
    train(cfg, again, resume=True)
    a, b = np.load(straight / "checkpoint" / "replay.npz"), np.load(again / "checkpoint" / "replay.npz")
    assert all(np.array_equal(a[k], b[k]) for k in a.files)
    assert _learning_curve(straight) == _learning_curve(again)

    # A pack whose actions differ from the buffer's, or that ends before the steps the ring still holds.
    chunk = tmp_path / "altered" / "actions" / "00000000-00000500.npz"
    with np.load(chunk) as data:
        actions = data["actions"].copy()
    actions[450] = -actions[450]
    np.savez_compressed(chunk, actions=actions)
    altered = chunk.read_bytes()
    with pytest.raises(rundir.RunDirError, match="but differs from them"):
        packed.pack(moved, tmp_path / "altered")
    late = tmp_path / "m3" / "b"
    shutil.copytree(straight, late)  # at step 1500 the ring holds steps 900-1499 only
    with pytest.raises(rundir.RunDirError, match="pack at least once every buffer's length"):
        packed.pack(late, tmp_path / "altered")
    assert chunk.read_bytes() == altered and not (tmp_path / "altered" / "actions" / "00000500-00001500.npz").exists()
    assert not (tmp_path / ".altered.tmp").exists()


def test_the_grid_script_continues_a_committed_pack_and_drops_it_once_the_run_lands(tmp_path: Path) -> None:
    """baselines/train.sh on a machine without the run's checkpoint: unpack, --resume, commit the copy."""
    import subprocess
    import sys

    cfg = SACConfig(algo="m-sac", version=0, steps=1000, eval_every=10**6, checkpoint_minutes=0.0, threads=1)
    _, killed = _straight_and_killed(train, cfg, tmp_path, 1000)  # its checkpoint: step 500
    name = "m-sac-tracking-s0"
    packed.pack(killed, tmp_path / "baselines" / "v1" / "packed" / name)
    tbench = tmp_path / "tbench"
    tbench.write_text(f'#!/bin/sh\nexec {sys.executable} -c "from tensegrity_bench.cli import main; main()" "$@"\n')
    tbench.chmod(0o755)
    script = Path(__file__).parents[1] / "baselines" / "train.sh"
    done = subprocess.run(
        ["bash", "-c", f"set -euo pipefail; source {script}; ONLY='*' STEPS=1000 train_run {name} --never-used"],
        cwd=tmp_path,
        env={"PATH": "/usr/bin:/bin", "TBENCH": str(tbench), "THREADS": "1", "HOME": str(tmp_path)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    assert "unpack:" in done.stdout and "resume:" in done.stdout and "start:" not in done.stdout
    keep = tmp_path / "baselines" / "v1" / "runs" / name
    assert (keep / "policy.pt").is_file() and len(json.loads((keep / "carried.json").read_text())) == 1
    assert not (tmp_path / "baselines" / "v1" / "packed" / name).exists()
    assert torch.load(tmp_path / "runs" / "v1" / name / "checkpoint" / "state.pt", weights_only=False)["step"] == 1000


def test_a_grid_lane_skips_a_run_another_lane_holds(tmp_path: Path) -> None:
    """baselines/train.sh on a run whose lane lock another lane holds: "busy:", its folder untouched."""
    import fcntl
    import subprocess

    name, script = "m-sac-tracking-s0", Path(__file__).parents[1] / "baselines" / "train.sh"
    run = tmp_path / "runs" / "v1" / name
    run.mkdir(parents=True)
    (run / "curve.csv").write_text("the other lane's\n")

    def train_run() -> subprocess.CompletedProcess[str]:
        command = f"set -euo pipefail; source {script}; ONLY='*' STEPS=10 train_run {name} --algo m-sac"
        env = {"PATH": "/usr/bin:/bin", "TBENCH": "false", "HOME": str(tmp_path)}
        return subprocess.run(["bash", "-c", command], cwd=tmp_path, env=env, capture_output=True, text=True)

    with (tmp_path / "runs" / "v1" / f".{name}.lock").open("w") as held:
        fcntl.flock(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        done = train_run()
    assert done.returncode == 0 and done.stdout.startswith("busy:"), done.stdout + done.stderr
    assert (run / "curve.csv").read_text() == "the other lane's\n"
    done = train_run()  # free again: the lane takes it (and here fails, TBENCH being `false`)
    assert done.returncode != 0 and done.stdout.startswith("start:"), done.stdout + done.stderr


def test_packing_refuses_what_it_cannot_carry(monkeypatch, capsys, tmp_path: Path) -> None:
    """Every refusal is one line naming what was expected, and writes nothing."""
    from tensegrity_bench.baselines.sb3_algos import SB3Config

    sac = tmp_path / "sac"
    rundir.write_config(sac, SACConfig(algo="m-sac", version=0, steps=500, checkpoint_minutes=0.0, threads=1))
    ppo = tmp_path / "ppo"
    rundir.write_config(ppo, SB3Config(algo="ppo", version=0, steps=500))
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "notes.txt").write_text("mine")
    cases = [
        (["pack", str(ppo), str(tmp_path / "p1")], "only SAC runs"),
        (["pack", str(sac), str(tmp_path / "p2")], "has no checkpoint to pack"),
        (["unpack", str(tmp_path / "foreign"), str(tmp_path / "r1")], "is not a packed checkpoint"),
    ]
    for args, message in cases:
        assert run_cli(["checkpoint", *args], monkeypatch) == 2
        err = capsys.readouterr().err
        assert message in err and len(err.strip().splitlines()) == 1
    assert not any((tmp_path / name).exists() for name in ("p1", "p2", "r1"))
    train(SACConfig(algo="m-sac", version=0, steps=500, eval_every=10**6, checkpoint_minutes=0.0, threads=1), sac)
    assert run_cli(["checkpoint", "pack", str(sac), str(tmp_path / "foreign")], monkeypatch) == 2
    assert "is not a pack of sac" in capsys.readouterr().err
    assert (tmp_path / "foreign" / "notes.txt").read_text() == "mine"
    packed.pack(sac, tmp_path / "pack")
    assert run_cli(["checkpoint", "unpack", str(tmp_path / "pack"), str(sac)], monkeypatch) == 2
    assert "exists and is not empty" in capsys.readouterr().err
    (tmp_path / "pack" / "actions" / "00000000-00000500.npz").write_bytes(b"not a zip")
    assert run_cli(["checkpoint", "unpack", str(tmp_path / "pack"), str(tmp_path / "r2")], monkeypatch) == 2
    err = capsys.readouterr().err
    assert "cannot read the pack" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r2").exists()


def _learning_curve(run: Path) -> list[tuple[str, ...]]:
    """curve.csv without its timing columns (wall time, steps per second)."""
    with (run / "curve.csv").open(newline="") as fh:
        return [(r["step"], r["episodic_return"], r["episode_length"], r["eval_return"]) for r in csv.DictReader(fh)]


@pytest.mark.parametrize(
    ("algo", "steps", "kill_at", "checkpoint_step"),
    [
        ("ppo", 4096, 3000, 2048),  # checkpoints between rollouts: this one mid-episode (v0: 500-step episodes)
        ("td3", 1500, 1000, 500),  # checkpoints before the first step after an episode
    ],
)
def test_sb3_resumed_after_a_kill_writes_the_same_curve(
    tmp_path: Path, algo: str, steps: int, kill_at: int, checkpoint_step: int
) -> None:
    """An interrupted and resumed PPO or TD3 run equals the unbroken one: same episodes, same evals, same end."""
    from tensegrity_bench.baselines.sb3_algos import SB3Config, train_sb3

    cfg = SB3Config(
        algo=algo, version=0, steps=steps, eval_every=750, checkpoint_minutes=0.0, threads=1, buffer_size=2000
    )
    straight, killed = _straight_and_killed(train_sb3, cfg, tmp_path, kill_at)
    assert torch.load(killed / "checkpoint" / "state.pt", weights_only=False)["step"] == checkpoint_step
    train_sb3(cfg, killed, resume=True)
    final = [torch.load(run / "checkpoint" / "state.pt", weights_only=False)["step"] for run in (straight, killed)]
    assert final[0] == final[1] >= steps
    assert _learning_curve(straight) == _learning_curve(killed)
    assert len(_learning_curve(straight)) >= steps // 500


def test_a_mid_episode_env_state_continues_bit_for_bit() -> None:
    """TensegrityEnv.get_state / set_state (what resume rests on), with model-editing and noisy perturbations."""
    import pickle

    from tensegrity_bench.envs.tensegrity_env import TensegrityEnv

    perturbations = [("stiffness", 100.0), ("slope", 10.0), ("actuation_bias", 0.06), ("obs_noise", 0.05)]
    a, b = (TensegrityEnv(task="turn-ccw", perturbations=perturbations) for _ in range(2))
    actions = np.random.default_rng(0).uniform(-1, 1, (40, 6)).astype(np.float32)
    a.reset(seed=1)
    for action in actions[:20]:
        a.step(action)
    b.reset(seed=2)  # another episode, other model edits: all replaced
    b.set_state(pickle.loads(pickle.dumps(a.get_state())))
    for action in actions[20:]:
        obs_a, reward_a, *_ = a.step(action)
        obs_b, reward_b, *_ = b.step(action)
        assert reward_a == reward_b and np.array_equal(obs_a, obs_b)
    assert np.array_equal(a.robot.data.qpos, b.robot.data.qpos)


def test_resume_refuses_corrupt_configs_and_checkpoints(monkeypatch, capsys, tmp_path: Path) -> None:
    run = tmp_path / "run"
    start = ["train", "--algo", "m-sac", "--steps", "300", "--threads", "1", "--out", str(run)]
    assert run_cli(start, monkeypatch) == 0
    config = json.loads((run / "config.json").read_text())
    (run / "config.json").write_text(json.dumps({**config, "steps": "lots"}))
    assert run_cli(["train", "--resume", str(run)], monkeypatch) == 2
    assert "config.json steps must be a valid integer, got 'lots'" in capsys.readouterr().err
    for key, value, message in [
        ("gamma", 1.5, "gamma must be less than or equal to 1, got 1.5"),
        ("seed", True, "seed must be a valid integer, got True"),
        ("task_kwargs", [], "task_kwargs must be a valid dictionary, got []"),
    ]:
        (run / "config.json").write_text(json.dumps({**config, key: value}))
        assert run_cli(["train", "--resume", str(run)], monkeypatch) == 2
        assert message in capsys.readouterr().err
    (run / "config.json").write_text(json.dumps(config))
    (run / "checkpoint" / "state.pt").write_bytes(b"truncated")
    assert run_cli(["train", "--resume", str(run), "--steps", "600"], monkeypatch) == 2
    err = capsys.readouterr().err
    assert "checkpoint/state.pt is unreadable" in err and err.count("\n") == 1
    assert json.loads((run / "config.json").read_text()) == config


def test_exported_graph_policy_runs_through_eval_on_other_bar_counts(tmp_path: Path, monkeypatch) -> None:
    env = gym.make("tbench/Tracking-v0", bars=3)
    agent = SACAgent(SACConfig(algo="g-sac"), env)
    path = export(agent, tmp_path / "g.pt", "test")
    policy = Policy(path)
    assert policy.meta.obs_mode == "graph" and policy.meta.algo == "g-sac-2"
    graph_env = gym.make("tbench/Tracking-v0", bars=3, obs_mode="graph")
    policy.bind(graph_env)
    obs, _ = graph_env.reset(seed=0)
    deterministic = agent.act(env.reset(seed=0)[0], deterministic=True)
    assert np.allclose(policy.act({k: v[None] for k, v in obs.items()})[0], deterministic, atol=1e-5)
    out = tmp_path / "cross.json"
    assert run_cli(["eval", str(path), "--suite", "cross-morphology", "--quick", "--out", str(out)], monkeypatch) == 0
    assert [c["bars"] for c in json.loads(out.read_text())["cells"]] == [3, 4, 5]


def test_onnx_policy_files_act_like_the_torchscript_ones(tmp_path: Path, monkeypatch, capsys) -> None:
    """`tbench export --onnx` of a G-SAC file: same actions on 3 and 5 bars, scored by `tbench eval`."""
    env = gym.make("tbench/Tracking-v1", bars=3)
    torch.manual_seed(0)
    pt = export(SACAgent(SACConfig(algo="g-sac"), env), tmp_path / "g.pt", "g-test")
    onnx_path = tmp_path / "g.onnx"
    assert run_cli(["export", str(pt), "--onnx", str(onnx_path)], monkeypatch) == 0
    native, onnx_policy = Policy(pt), Policy(onnx_path)
    assert onnx_policy.meta == native.meta and onnx_policy.sha256 != native.sha256
    for bars in (3, 5):
        graph_env = gym.make("tbench/Tracking-v1", bars=bars, obs_mode="graph")
        obs = [graph_env.reset(seed=k)[0] for k in range(4)]
        batch = {key: np.stack([o[key] for o in obs]) for key in obs[0]}
        native.bind(graph_env)
        onnx_policy.bind(graph_env)
        assert np.allclose(native.act(batch), onnx_policy.act(batch), atol=1e-5)
    out = tmp_path / "cross.json"
    assert (
        run_cli(["eval", str(onnx_path), "--suite", "cross-morphology", "--quick", "--out", str(out)], monkeypatch) == 0
    )
    assert json.loads(out.read_text())["policy"]["sha256"] == onnx_policy.sha256
    capsys.readouterr()
    assert run_cli(["export", str(pt), "--onnx", str(onnx_path)], monkeypatch) == 2  # kept without --overwrite
    assert "exists" in capsys.readouterr().err


def test_an_onnx_file_made_outside_the_project_is_scored(tmp_path: Path, monkeypatch, capsys) -> None:
    import onnx

    module = torch.nn.Sequential(torch.nn.Linear(38, 6), torch.nn.Tanh())
    path = tmp_path / "mine.onnx"
    torch.onnx.export(  # torch's current exporter, as an outside user would call it
        module, (torch.zeros(2, 38),), str(path), input_names=["obs"], output_names=["action"],
        dynamic_shapes=({0: torch.export.Dim("batch")},), dynamo=True, verbose=False,
    )  # fmt: skip
    bare = tmp_path / "bare.onnx"
    bare.write_bytes(path.read_bytes())
    model = onnx.load(str(path))
    entry = model.metadata_props.add()
    record = {"format": 1, "obs_mode": "flat", "task": "tracking", "bars": 3, "algo": "mine", "name": "mine"}
    entry.key, entry.value = "tbench", json.dumps(record)
    onnx.save(model, str(path))
    out = tmp_path / "r.json"
    args = ["eval", str(path), "--suite", "nominal", "--task", "tracking", "--quick", "--out", str(out)]
    assert run_cli(args, monkeypatch) == 0
    assert json.loads(out.read_text())["policy"]["metadata"]["algo"] == "mine"
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model")
    renamed = tmp_path / "renamed.onnx"  # inputs not named after the observation
    model.graph.input[0].name = "x"
    model.graph.node[0].input[0] = "x"
    onnx.save(model, str(renamed))
    for bad, needle in (
        (junk, "not a readable ONNX model"),
        (bare, "has no tbench metadata"),
        (renamed, "needs inputs obs"),
    ):
        capsys.readouterr()
        assert run_cli(["eval", str(bad), "--quick", "--task", "tracking", "--out", str(out)], monkeypatch) == 2
        err = capsys.readouterr().err
        assert needle in err and err.count("\n") == 1, err


def test_export_helpers_for_sb3_and_plain_modules(tmp_path: Path) -> None:
    from stable_baselines3 import TD3

    from tensegrity_bench.policy import PolicyMeta, export_sb3, save_policy

    env = gym.make("tbench/TurnCCW-v0", bars=3)
    model = TD3("MlpPolicy", env, learning_starts=10, seed=0, verbose=0)
    path = export_sb3(model, tmp_path / "td3.pt", "turn-ccw", 3, "td3-test")
    policy = Policy(path)
    policy.bind(env)
    obs, _ = env.reset(seed=0)
    expected, _ = model.predict(obs, deterministic=True)
    assert np.allclose(policy.act(obs[None])[0], expected, atol=1e-5)
    module = torch.nn.Sequential(torch.nn.Linear(38, 6), torch.nn.Tanh())
    meta = PolicyMeta("flat", "tracking", 3, "custom", "plain")
    plain = Policy(save_policy(module, tmp_path / "plain.pt", meta))
    assert plain.meta.algo == "custom"
    # the same policy gives the same bytes, whatever the file's (or its temporary file's) name
    assert save_policy(module, tmp_path / "again.pt", meta).read_bytes() == (tmp_path / "plain.pt").read_bytes()


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--algo", "dqn"], "--algo must be one of"),
        (["--task", "swim"], "--task must be a registered task"),
        (["--layers", "4"], "--layers must be 1, 2 or 3"),
        (["--steps", "0"], "--steps must be >= 1"),
        (["--threads", "0"], "--threads must be >= 1"),
        (["--snapshot-every", "-1"], "--snapshot-every must be >= 0"),
        (["--device", "tpu"], "--device must be cpu, cuda or cuda:N, got 'tpu'"),
        (["--device", "cuda:x"], "--device must be cpu, cuda or cuda:N, got 'cuda:x'"),
        (["--resume", "/nonexistent/run"], "no such directory"),
        (["--compile", "--algo", "td3"], "--compile: SAC's update (g-sac, m-sac) on the CPU only, got td3 on cpu"),
    ],
)
def test_train_bad_input(args: list[str], needle: str, monkeypatch, capsys, tmp_path: Path) -> None:
    assert run_cli(["train", "--out", str(tmp_path / "r"), *args], monkeypatch) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and needle in err and err.count("\n") == 1
    assert not (tmp_path / "r").exists()


def test_resume_on_a_foreign_directory(monkeypatch, capsys, tmp_path: Path) -> None:
    (tmp_path / "notes.txt").write_text("mine")
    assert run_cli(["train", "--resume", str(tmp_path)], monkeypatch) == 2
    assert "not a tbench run directory" in capsys.readouterr().err
    assert (tmp_path / "notes.txt").read_text() == "mine" and len(list(tmp_path.iterdir())) == 1


def test_train_cli_writes_the_run_layout(monkeypatch, tmp_path: Path) -> None:
    run = tmp_path / "run"
    args = ["train", "--algo", "g-sac", "--steps", "300", "--out", str(run), "--threads", "1"]
    args += ["--snapshot-every", "150", "--tensorboard", str(tmp_path / "tb")]
    assert run_cli(args, monkeypatch) == 0
    assert list((tmp_path / "tb" / "run").glob("events.out.tfevents.*"))  # TensorBoard's event file
    expected = {"config.json", "curve.csv", "policy.pt", "policy.onnx", "checkpoint", "snapshots"}
    assert {p.name for p in run.iterdir()} >= expected
    assert [p.name for p in (run / "snapshots").iterdir()] == ["policy-150.pt"]  # the final policy is policy.pt
    snapshot = Policy(run / "snapshots" / "policy-150.pt")
    assert snapshot.meta.name == "run@150" and snapshot.meta.algo == "g-sac-2"
    config = json.loads((run / "config.json").read_text())
    assert config["algo"] == "g-sac" and config["layers"] == 2 and config["lr"] == 3e-4 and config["batch_size"] == 128
    with (run / "curve.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert rows[-1]["eval_return"] != "" and math.isfinite(float(rows[-1]["eval_return"]))
    assert run_cli(["train", "--out", str(run), "--steps", "10"], monkeypatch) == 2  # an existing run is kept


@pytest.mark.parametrize("algo", ["td3", "ppo"])
def test_sb3_train_writes_the_run_layout_and_snapshots(algo: str, monkeypatch, tmp_path: Path) -> None:
    run = tmp_path / algo
    args = ["train", "--algo", algo, "--steps", "300", "--out", str(run), "--threads", "1", "--snapshot-every", "200"]
    assert run_cli([*args, "--tensorboard", str(tmp_path / "tb")], monkeypatch) == 0
    assert list((tmp_path / "tb").glob(f"{algo}_*/events.out.tfevents.*"))  # SB3's own logger
    expected = {"config.json", "curve.csv", "policy.pt", "policy.onnx", "checkpoint", "snapshots"}
    assert {p.name for p in run.iterdir()} >= expected
    assert [p.name for p in (run / "snapshots").iterdir()] == ["policy-200.pt"]
    assert Policy(run / "policy.onnx").meta == Policy(run / "policy.pt").meta
    policy = Policy(run / "policy.pt")
    assert policy.meta.algo == algo and policy.meta.version == 1
    assert Policy(run / "snapshots" / "policy-200.pt").meta.name == f"{algo}@200"


def test_resume_with_other_threads_keeps_the_config(monkeypatch, capsys, tmp_path: Path) -> None:
    run = tmp_path / "run"
    start = ["train", "--algo", "m-sac", "--steps", "300", "--out", str(run), "--threads", "2"]
    assert run_cli(start, monkeypatch) == 0
    config = (run / "config.json").read_text()
    used: list[int] = []
    monkeypatch.setattr(torch, "set_num_threads", used.append)
    assert run_cli(["train", "--resume", str(run), "--threads", "1"], monkeypatch) == 0
    assert used == [1] and "resuming with 1 torch threads (the run started with 2)" in capsys.readouterr().out
    assert (run / "config.json").read_text() == config


def test_a_ppo_checkpoint_from_before_exact_resume_is_refused_in_one_line(monkeypatch, capsys, tmp_path: Path) -> None:
    from tensegrity_bench.baselines.sb3_algos import SB3Config

    run = tmp_path / "old-ppo"
    rundir.write_config(run, SB3Config(algo="ppo", version=0, steps=4096))
    (run / "checkpoint").mkdir()
    torch.save({"step": 2048, "episode": 4, "wall_time_s": 9.0}, run / "checkpoint" / "state.pt")
    before = (run / "config.json").read_text()
    assert run_cli(["train", "--resume", str(run)], monkeypatch) == 2
    err = capsys.readouterr().err
    assert "predates exact PPO/TD3 resume" in err and err.count("\n") == 1
    assert (run / "config.json").read_text() == before


@pytest.mark.skipif(torch.cuda.is_available(), reason="the error is for machines without CUDA")
def test_device_cuda_without_a_gpu_is_a_one_line_error(monkeypatch, capsys, tmp_path: Path) -> None:
    assert run_cli(["train", "--device", "cuda", "--out", str(tmp_path / "r")], monkeypatch) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: --device cuda: no CUDA device here") and err.count("\n") == 1
    assert not (tmp_path / "r").exists()
    run = tmp_path / "gpu-run"  # a run started on a GPU machine, resumed on this one
    rundir.write_config(run, SACConfig(algo="m-sac", steps=600, device="cuda"))
    (run / "checkpoint").mkdir()
    torch.save({"step": 300}, run / "checkpoint" / "state.pt")
    before = (run / "config.json").read_text()
    assert run_cli(["train", "--resume", str(run)], monkeypatch) == 2
    err = capsys.readouterr().err
    assert "no CUDA device here" in err and "(--device moves the run)" in err and err.count("\n") == 1
    assert (run / "config.json").read_text() == before
    assert run_cli(["train", "--resume", str(run), "--steps", "900"], monkeypatch) == 2  # a new budget too
    assert "no CUDA device here" in capsys.readouterr().err and (run / "config.json").read_text() == before


def test_device_moves_the_graph_with_the_networks_and_keeps_checkpoints_as_they_were() -> None:
    """The graph and its plan move with ``.to(device)`` (the meta device stands in for a GPU here),
    and, being non-persistent buffers, are not in the state dicts that checkpoints hold."""
    env = gym.make("tbench/Tracking-v1", bars=3)
    agent = SACAgent(SACConfig(algo="g-sac", threads=1), env)
    assert agent.device == torch.device("cpu") and agent.log_alpha.device.type == "cpu"
    assert sorted(agent.actor.state_dict()) == sorted(
        [f"actor.{k}" for k in agent.actor.actor.state_dict()] + ["featurize.edge_index", "featurize.onehot"]
    )
    moved = agent.actor.to("meta")
    plan = moved.plan
    graph = (moved.edge_index, moved.active_edges, plan.order, plan.sender, plan.head_src, plan.head_edges)
    assert all(t.is_meta for t in graph) and plan.k == 4
    assert (
        SACConfig().device == "cpu"
        and rundir.config_from_json(Path("old"), {"algo": "g-sac"}, SACConfig).device == "cpu"
    )
