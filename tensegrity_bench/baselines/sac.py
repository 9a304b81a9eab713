"""Soft Actor-Critic, one core for G-SAC (graph actor) and M-SAC (MLP actor), paper Tables I-II.

Read top to bottom: the config, the agent (sampling, one update with hand-written gradients and its
autograd reference), the training loop with curve, checkpoints and resume, and the export to a policy
file. Shared pieces live in their own modules (networks, grads, replay, graph_batch, rundir).
"""

from __future__ import annotations

import copy
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from pydantic import NonNegativeFloat, NonNegativeInt, PositiveFloat, PositiveInt
from torch import nn
from torch.nn import functional as F

from tensegrity_bench import __version__
from tensegrity_bench.baselines import device as devices
from tensegrity_bench.baselines import grads, graph_grads, matmul, rundir
from tensegrity_bench.baselines.graph_batch import GraphFeaturizer
from tensegrity_bench.baselines.matmul import Matmul
from tensegrity_bench.baselines.networks import GraphActor, GraphPlan, MLPActor, TwinCritic
from tensegrity_bench.baselines.replay import ReplayBuffer
from tensegrity_bench.baselines.rundir import Bars, Fraction, Layers
from tensegrity_bench.envs import make
from tensegrity_bench.policy import PolicyMeta, save_policy, torchscript


@dataclass
class SACConfig:
    """Everything that defines a SAC run (written to config.json)."""

    algo: str = "g-sac"  # "g-sac" (graph actor) or "m-sac" (MLP actor)
    task: str = "tracking"  # tracking, turn-ccw, turn-cw
    version: NonNegativeInt = 1  # task version, env tbench/<Task>-v<version> (config.json files before v1 lack it: 0)
    task_kwargs: dict[str, Any] = field(default_factory=dict)  # the task's keywords (v1: alive=False, weights)
    morphology: str | None = None  # an MJCF file (graph JSON beside it) to train on instead of the family's
    bars: Bars = 3  # morphology trained on
    steps: PositiveInt = 100_000  # env steps in total
    seed: NonNegativeInt = 0  # seeds torch, numpy and every episode
    layers: Layers = 2  # G-SAC message-passing layers (1, 2 or 3)
    hidden: PositiveInt = 128  # d_h of every network (paper Table II)
    lr: PositiveFloat = 3e-4  # all optimizers (paper Table I)
    gamma: Fraction = 0.99  # discount
    tau: Fraction = 0.005  # target-critic Polyak rate
    batch_size: PositiveInt = 128
    buffer_size: PositiveInt = 1_000_000
    warmup: NonNegativeInt = 256  # uniform random actions before the first update
    updates_per_step: PositiveInt = 1
    eval_every: NonNegativeInt = 10_000  # env steps between deterministic evaluation episodes
    checkpoint_minutes: NonNegativeFloat = 5.0  # wall-clock minutes between checkpoints
    snapshot_every: NonNegativeInt = 0  # env steps between policy snapshots (snapshots/policy-STEP.pt); 0: none
    threads: PositiveInt = 2  # torch threads
    device: str = "cpu"  # where the networks train: cpu or cuda[:N] (config.json files before it lack it: cpu)
    compile: bool = False  # SAC on the CPU: the update through torch.compile, faster, other bits (compiled)
    matmul: Matmul = "blas"  # the CPU's fp32 products on torch's BLAS or on oneDNN (other bits; matmul module)
    tbench_version: str = field(default=__version__)


def check_compile(algo: str, device: str) -> None:
    """ValueError (one line) unless a compiled update runs here: SAC (g-sac, m-sac), the CPU, a C++ compiler."""
    if algo not in ("g-sac", "m-sac") or torch.device(device).type != "cpu":
        raise ValueError(f"SAC's update (g-sac, m-sac) on the CPU only, got {algo} on {device}")
    if not any(shutil.which(cxx) for cxx in ("g++", "c++", "clang++")):
        raise ValueError("torch.compile's CPU kernels need a C++ compiler (g++ or clang++), none found")


def compiled(
    update: Callable[[tuple[torch.Tensor, ...]], dict[str, torch.Tensor]], config: SACConfig
) -> Callable[[tuple[torch.Tensor, ...]], dict[str, torch.Tensor]]:
    """The SAC update through ``torch.compile`` (Inductor, static shapes, its C++ wrapper), compiled at the first call.

    The Adam steps stay eager between the compiled pieces (``grads.adam_step`` is not traced); the
    noise comes from torch's own generator as in eager mode (Inductor's ``fallback_random``), so a
    compiled run draws the same numbers as an eager one and differs from it only by the fused kernels'
    rounding, which SAC's updates then amplify: a change of numerics, checked by learning
    (``baselines/v1/learning_check.py``), not by bits. G-SAC's update compiles whole because its
    actor's backward is hand-written too (``graph_grads``); the compiled edge block's numba loops run
    inside it as the custom ops ``tbench::edge_forward`` and ``tbench::edge_backward``, called as they
    are. Inductor needs a C++ compiler.
    """
    try:
        check_compile(config.algo, config.device)
    except ValueError as err:
        raise ValueError(f"compile: {err}") from None
    options: dict[str, str | int | bool | Callable[..., Any]] = {"cpp_wrapper": True, "fallback_random": True}
    with torchscript():  # Inductor's first import defines torch.jit modules (torch.utils.mkldnn): torch's own notice
        return torch.compile(update, dynamic=False, options=options)  # type: ignore[return-value]


class GraphPolicyNet(nn.Module):
    """Flat observation -> (mu, log sigma) through the graph featurizer and the fast GNN actor."""

    edge_index: torch.Tensor
    active_edges: torch.Tensor

    def __init__(self, actor: GraphActor, env: Any) -> None:
        super().__init__()
        base = env.unwrapped
        self.actor = actor
        # buffers, so .to(device) moves the graph too; not persistent, so state dicts stay the actor's
        self.register_buffer("edge_index", torch.as_tensor(base.edge_index), persistent=False)
        self.register_buffer("active_edges", torch.as_tensor(base.active_edges), persistent=False)
        self.featurize = GraphFeaturizer(torch.as_tensor(base.edge_index), torch.as_tensor(base.edge_type))
        self.plan = GraphPlan(torch.as_tensor(base.edge_index), torch.as_tensor(base.active_edges))

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        nodes, edges = self.featurize(obs)
        if not self.actor.fast:  # the straightforward edge-MLP evaluation, for benchmarks and tests
            return self.actor(nodes, edges, self.edge_index, self.active_edges)
        return self.actor.planned(nodes, edges, self.plan)

    def forward_saving(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, graph_grads.GraphPass] | None:
        """:meth:`forward`'s (mu, log sigma) and the pass :meth:`backward` needs; None where it does not apply."""
        nodes, edges = self.featurize(obs)
        if not graph_grads.applies(self.actor, nodes, edges):
            return None
        return graph_grads.graph_actor_forward(self.actor, nodes, edges, self.plan)

    def backward(
        self, grad_mu: torch.Tensor, grad_log_std: torch.Tensor, saved: graph_grads.GraphPass
    ) -> list[torch.Tensor]:
        """Parameter gradients (``parameters()`` order) from those of :meth:`forward_saving`'s outputs."""
        return graph_grads.graph_actor_backward(self.actor, self.plan, grad_mu, grad_log_std, saved)


class SACAgent:
    """Actor, twin critic and target, temperature, optimizers; ``update`` is one SAC gradient step."""

    def __init__(self, config: SACConfig, env: Any, naive: bool = False) -> None:
        self.config = config
        obs_dim = int(np.prod(env.observation_space.shape))
        act_dim = int(env.action_space.shape[0])
        if config.algo == "g-sac":
            self.actor: nn.Module = GraphPolicyNet(GraphActor(config.layers, config.hidden, fast=not naive), env)
        else:
            self.actor = MLPActor(obs_dim, act_dim, config.hidden)
        self.critic = TwinCritic(obs_dim, act_dim, config.hidden)
        self.critic_target = TwinCritic(obs_dim, act_dim, config.hidden)
        self.critic_target.load_state_dict(self.critic.state_dict())
        self.critic_target.requires_grad_(False)
        # Built on the CPU (the same initial weights from the same seed on any device), then moved.
        self.device = torch.device(config.device)
        for net in (self.actor, self.critic, self.critic_target):
            net.to(self.device)
        self.log_alpha = torch.zeros(1, device=self.device, requires_grad=True)
        self.target_entropy = -float(act_dim)  # paper Table I: -|A|
        self.opt_pi = torch.optim.Adam(self.actor.parameters(), lr=config.lr, fused=True)
        self.opt_q = torch.optim.Adam(self.critic.parameters(), lr=config.lr, fused=True)
        self.opt_alpha = torch.optim.Adam([self.log_alpha], lr=config.lr, fused=True)
        self._critic_params = list(self.critic.parameters())
        self._target_params = list(self.critic_target.parameters())
        self._policy_module: torch.jit.ScriptModule | None = None
        self._update: Callable[[tuple[torch.Tensor, ...]], dict[str, torch.Tensor]] = self._update_eager
        if config.compile:
            self._update = compiled(self._update_eager, config)
        try:
            matmul.check(config.matmul, config.device)
        except ValueError as err:
            raise ValueError(f"matmul: {err}") from None

    def policy_module(self) -> torch.jit.ScriptModule:
        """The policy-file module (deterministic tanh(mu)) on the CPU, scripted once.

        Training scripts it before the first step, so a module that cannot be scripted fails at once and
        edits to the source during a long run cannot break the export at its end. On the CPU it shares
        the actor's parameters; on another device each call scripts a CPU copy of them.
        """
        if self._policy_module is None:
            with torchscript():
                self._policy_module = torch.jit.script(self.policy_nn().eval())
        if self.device.type != "cpu":
            with torchscript():
                return torch.jit.script(self.policy_nn().eval())
        return self._policy_module

    def policy_nn(self) -> nn.Module:
        """The policy-file module as plain PyTorch (for exporters that trace Python), on the CPU.

        It shares the actor's parameters on the CPU and holds a copy of them on another device.
        """
        actor: Any = self.actor
        module = ExportedGraphPolicy(actor.actor) if self.config.algo == "g-sac" else ExportedFlatPolicy(actor)
        return module if self.device.type == "cpu" else copy.deepcopy(module).cpu()

    def sample(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """tanh-squashed Gaussian action and its log-probability (with the tanh Jacobian)."""
        s = grads.squashed_gaussian(*self.actor(obs))
        return s.action, s.log_prob

    @torch.inference_mode()
    def act(self, obs: np.ndarray, deterministic: bool) -> np.ndarray:
        """One action for one observation: tanh(mu), or :meth:`sample`'s action (the same draw and bits)."""
        x = torch.from_numpy(np.asarray(obs, dtype=np.float32)).unsqueeze(0).to(self.device)
        mu, log_std = self.actor(x)
        action = torch.tanh(mu) if deterministic else grads.squashed_action(mu, log_std)
        return action[0].cpu().numpy()

    def update(self, batch: tuple[torch.Tensor, ...]) -> dict[str, torch.Tensor]:
        """One gradient step of critic, actor and temperature, then the Polyak update (no .item()).

        Gradients are written by hand (``grads``, ``graph_grads``): the same kernels and the same bits
        as :meth:`update_reference`, at a fraction of autograd's overhead.
        With ``config.compile`` the same code runs through :func:`compiled`: other bits.
        """
        return self._update(batch)

    def _update_eager(self, batch: tuple[torch.Tensor, ...]) -> dict[str, torch.Tensor]:
        obs, action, reward, next_obs, terminated = self._on_device(batch)
        batch_size = obs.shape[0]
        with torch.no_grad():
            alpha = self.log_alpha.exp()
            y = self._target(reward, next_obs, terminated, alpha)
            q, saved = grads.critic_forward(self.critic, obs, action)
            error = q - y
            loss_q = error.square().mean(dim=1).sum()
            grad_q = grads.critic_backward(self.critic, (2.0 * error) * (1.0 / batch_size), saved)
            for p, g in zip(self._critic_params, grad_q, strict=True):
                p.grad = g
            grads.adam_step((self.opt_q,))

            mu, log_std, actor_backward = self._actor_pass(obs)
            s = grads.squashed_gaussian(mu.detach(), log_std.detach())
            q_pi, critic_pass = grads.critic_forward(self.critic, obs, s.action)
            min_q, head = q_pi.min(dim=0)
            loss_pi = (alpha * s.log_prob - min_q).mean()
            grad_mean = torch.ones((), device=obs.device).expand(batch_size) / batch_size  # d mean / d item
            grad_q_pi = torch.zeros_like(q_pi).scatter_(0, head.unsqueeze(0), -grad_mean.unsqueeze(0))
            grad_x = grads.critic_input_grad(self.critic, grad_q_pi, critic_pass)
            grad_mu, grad_log_std = grads.squashed_gaussian_backward(s, grad_x[:, obs.shape[1] :], grad_mean * alpha)
            if actor_backward is not None:
                for p, g in zip(self.actor.parameters(), actor_backward(grad_mu, grad_log_std), strict=True):
                    p.grad = g
            else:
                self.opt_pi.zero_grad(set_to_none=True)
                torch.autograd.backward((mu, log_std), (grad_mu, grad_log_std))

            # d/d log_alpha of -(log_alpha (logp + target)).mean()
            self.log_alpha.grad = ((-grad_mean) * (s.log_prob + self.target_entropy)).sum(0, keepdim=True)
            grads.adam_step((self.opt_pi, self.opt_alpha))
            torch._foreach_lerp_(self._target_params, self._critic_params, self.config.tau)  # type: ignore[arg-type]
        return {"loss_q": loss_q, "loss_pi": loss_pi, "alpha": alpha}

    def _actor_pass(
        self, obs: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, Callable[[torch.Tensor, torch.Tensor], list[torch.Tensor]] | None]:
        """The actor's (mu, log sigma) for an update and their backward to its parameter gradients.

        The backward is hand-written for the MLP actor and the fast fused graph actor; None for a graph
        actor it does not cover (naive, torch-only edge block, a batch below the fold size), whose
        outputs then carry autograd's graph.
        """
        actor = self.actor
        if isinstance(actor, MLPActor):
            mu, log_std, mlp_pass = grads.mlp_actor_forward(actor, obs)
            return mu, log_std, lambda g_mu, g_ls: grads.mlp_actor_backward(actor, g_mu, g_ls, mlp_pass)
        if isinstance(actor, GraphPolicyNet) and (saving := actor.forward_saving(obs)) is not None:
            mu, log_std, graph_pass = saving
            return mu, log_std, lambda g_mu, g_ls: actor.backward(g_mu, g_ls, graph_pass)
        with torch.enable_grad():
            mu, log_std = actor(obs)
        return mu, log_std, None

    def update_reference(self, batch: tuple[torch.Tensor, ...]) -> dict[str, torch.Tensor]:
        """:meth:`update` through autograd and ``Adam.step``: the reference tests and benchmarks compare to."""
        obs, action, reward, next_obs, terminated = self._on_device(batch)
        alpha = self.log_alpha.detach().exp()
        with torch.no_grad():
            y = self._target(reward, next_obs, terminated, alpha)
        q = self.critic(obs, action)
        loss_q = (q - y).square().mean(dim=1).sum()
        self.opt_q.zero_grad(set_to_none=True)
        loss_q.backward()
        self.opt_q.step()

        self.critic.requires_grad_(False)  # the actor loss needs dQ/da, not critic weight gradients
        new_action, logp = self.sample(obs)
        loss_pi = (alpha * logp - self.critic(obs, new_action).min(dim=0).values).mean()
        self.opt_pi.zero_grad(set_to_none=True)
        loss_pi.backward()
        self.opt_pi.step()
        self.critic.requires_grad_(True)

        loss_alpha = -(self.log_alpha * (logp.detach() + self.target_entropy)).mean()
        self.opt_alpha.zero_grad(set_to_none=True)
        loss_alpha.backward()
        self.opt_alpha.step()

        with torch.no_grad():
            torch._foreach_lerp_(self._target_params, self._critic_params, self.config.tau)  # type: ignore[arg-type]
        return {"loss_q": loss_q.detach(), "loss_pi": loss_pi.detach(), "alpha": alpha}

    def _on_device(self, batch: tuple[torch.Tensor, ...]) -> tuple[torch.Tensor, ...]:
        if self.device.type == "cpu":
            return batch
        return tuple(t.to(self.device, non_blocking=True) for t in batch)

    def _target(
        self, reward: torch.Tensor, next_obs: torch.Tensor, terminated: torch.Tensor, alpha: torch.Tensor
    ) -> torch.Tensor:
        """The soft Bellman target r + gamma (1 - done) (min Q'(s', a') - alpha log pi(a'|s')), no grad."""
        next_action, next_logp = self.sample(next_obs)
        target_q = self.critic_target(next_obs, next_action).min(dim=0).values - alpha * next_logp
        return reward + self.config.gamma * (1.0 - terminated) * target_q

    def state_dict(self) -> dict[str, Any]:
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "log_alpha": self.log_alpha.detach().clone(),
            "opt_pi": self.opt_pi.state_dict(),
            "opt_q": self.opt_q.state_dict(),
            "opt_alpha": self.opt_alpha.state_dict(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.critic_target.load_state_dict(state["critic_target"])
        with torch.no_grad():
            self.log_alpha.copy_(state["log_alpha"])
        self.opt_pi.load_state_dict(state["opt_pi"])
        self.opt_q.load_state_dict(state["opt_q"])
        self.opt_alpha.load_state_dict(state["opt_alpha"])


class ExportedGraphPolicy(nn.Module):
    """The policy-file module of a G-SAC actor: the documented graph signature, deterministic tanh(mu)."""

    def __init__(self, actor: GraphActor) -> None:
        super().__init__()
        self.layers = actor.layers
        self.head1, self.head2 = actor.head1, actor.head2

    def forward(
        self, nodes: torch.Tensor, edges: torch.Tensor, edge_index: torch.Tensor, active: torch.Tensor
    ) -> torch.Tensor:
        src, dst = edge_index[0], edge_index[1]
        v = nodes
        for layer in self.layers:
            v = layer.naive(v, edges, src, dst)
        v_src = v.index_select(1, src.index_select(0, active))
        v_dst = v.index_select(1, dst.index_select(0, active))
        hid = F.relu(self.head1(torch.cat([v_src, v_dst, edges.index_select(1, active)], dim=-1)))
        return torch.tanh(self.head2(hid)[..., 0])


class ExportedFlatPolicy(nn.Module):
    """The policy-file module of an M-SAC actor: deterministic tanh(mu) of the flat observation."""

    def __init__(self, actor: MLPActor) -> None:
        super().__init__()
        self.net, self.act_dim = actor.net, actor.act_dim

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.net(obs)[..., : self.act_dim])


def _meta(agent: SACAgent, name: str, morphology: str) -> PolicyMeta:
    cfg = agent.config
    obs_mode, algo = ("graph", f"g-sac-{cfg.layers}") if cfg.algo == "g-sac" else ("flat", "m-sac")
    return PolicyMeta(obs_mode, cfg.task, cfg.bars, algo, name, version=cfg.version, morphology=morphology)


def export(agent: SACAgent, path: Path, name: str, morphology: str = "") -> Path:
    """Write the agent's deterministic policy as a tbench policy file (``morphology``: the digest trained on)."""
    return save_policy(agent.policy_module(), path, _meta(agent, name, morphology))


def export_onnx(agent: SACAgent, path: Path, name: str, morphology: str = "") -> Path:
    """The same policy as :func:`export`, as an ONNX policy file (tensegrity_bench.onnx_policy)."""
    from tensegrity_bench.onnx_policy import export_onnx as write_onnx

    return write_onnx(agent.policy_nn(), path, _meta(agent, name, morphology))


def replay_capacity(config: SACConfig) -> int:
    """Rows of a run's replay buffer: ``buffer_size``, or the run's steps where fewer."""
    return min(config.buffer_size, config.steps)


def episode_seed(seed: int, episode: int, stream: int = 0) -> int:
    """The reset seed of a run's training ``episode`` (stream 0), or of its evaluation at step ``episode`` (1)."""
    return int(np.random.SeedSequence([seed, stream, episode]).generate_state(1)[0])


def train(
    config: SACConfig,
    run: Path,
    resume: bool = False,
    on_progress: Callable[[int, float, float | None], None] | None = None,
    tensorboard: Path | None = None,
) -> Path:
    """Train, writing curve.csv and checkpoints into ``run``; returns the exported policy path.

    ``on_progress(step, steps_per_s, recent_return)`` is called after every episode; ``tensorboard``:
    a folder for TensorBoard event files (``DIR/<run name>``) with the curve's figures. Every matrix
    product of the run, acting and updating, runs on ``config.matmul``'s library.
    """
    with matmul.products(config.matmul):
        return _train(config, run, resume, on_progress, tensorboard)


def _train(
    config: SACConfig,
    run: Path,
    resume: bool,
    on_progress: Callable[[int, float, float | None], None] | None,
    tensorboard: Path | None,
) -> Path:
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    where = {"bars": config.bars, "morphology": config.morphology}
    env = make(config.task, config.version, **where, **config.task_kwargs)
    eval_env = make(config.task, config.version, **where, **config.task_kwargs)
    agent = SACAgent(config, env)
    agent.policy_module()  # scripted now: fails before training, immune to source edits during the run
    digest = env.unwrapped.morphology.digest  # type: ignore[attr-defined]
    buffer = ReplayBuffer.for_env(replay_capacity(config), env)
    rng = np.random.default_rng(config.seed)
    step = episode = 0
    wall_offset = 0.0
    if resume:
        state = torch.load(run / "checkpoint" / "state.pt", weights_only=False, map_location="cpu")
        agent.load_state_dict(state["agent"])
        buffer.load(run / "checkpoint" / "replay.npz")
        rng.bit_generator.state = state["numpy_rng"]
        torch.set_rng_state(state["torch_rng"])
        devices.set_rng_state(config.device, state.get("cuda_rng", []))
        step, episode, wall_offset = state["step"], state["episode"], state["wall_time_s"]
    curve = rundir.Curve(run, resume_step=step if resume else None)
    board = rundir.TensorBoard(tensorboard, run.name)

    start = time.perf_counter()
    last_checkpoint = start
    obs, _ = env.reset(seed=episode_seed(config.seed, episode))
    ep_return, ep_len, recent = 0.0, 0, list[float]()
    losses: dict[str, torch.Tensor] = {}
    sps_mark, sps_step = start, step
    while step < config.steps:
        if step < config.warmup:
            action = rng.uniform(-1.0, 1.0, size=env.action_space.shape).astype(np.float32)
        else:
            action = agent.act(obs, deterministic=False)
        next_obs, reward, terminated, truncated, _ = env.step(action)
        buffer.add(obs, action, float(reward), next_obs, terminated)
        obs = next_obs
        ep_return += float(reward)
        ep_len += 1
        step += 1
        if step >= config.warmup:
            for _ in range(config.updates_per_step):
                losses = agent.update(buffer.sample(config.batch_size, rng))
        if terminated or truncated:
            episode += 1
            now = time.perf_counter()
            sps = (step - sps_step) / max(now - sps_mark, 1e-9)
            sps_mark, sps_step = now, step
            recent = [*recent[-9:], ep_return]
            scalars = {k: round(float(v), 5) for k, v in losses.items()}
            curve.append(
                step=step,
                wall_time_s=round(wall_offset + now - start, 3),
                episodic_return=round(ep_return, 4),
                episode_length=ep_len,
                sps=round(sps, 1),
                **scalars,
            )
            board.episode(step, ep_return, ep_len, sps, scalars)
            if on_progress is not None:
                on_progress(step, sps, float(np.mean(recent)))
            obs, _ = env.reset(seed=episode_seed(config.seed, episode))
            ep_return, ep_len = 0.0, 0
        if rundir.snapshot_due(config, step):
            export(agent, rundir.snapshot_path(run, step), f"{run.name}@{step}", digest)
        if step % config.eval_every == 0 or step == config.steps:
            eval_return = evaluate_return(agent, eval_env, episode_seed(config.seed, step, 1))
            curve.append(
                step=step,
                wall_time_s=round(wall_offset + time.perf_counter() - start, 3),
                eval_return=round(eval_return, 4),
            )
            board.scalar("eval/return", eval_return, step)
        if time.perf_counter() - last_checkpoint > 60 * config.checkpoint_minutes and ep_len == 0:
            _checkpoint(run, agent, buffer, rng, step, episode, wall_offset + time.perf_counter() - start)
            last_checkpoint = time.perf_counter()
    _checkpoint(run, agent, buffer, rng, step, episode, wall_offset + time.perf_counter() - start)
    board.close()
    env.close()
    eval_env.close()
    export_onnx(agent, run / "policy.onnx", run.name, digest)
    return export(agent, run / "policy.pt", run.name, digest)


def evaluate_return(agent: SACAgent, env: Any, seed: int) -> float:
    """Return of one deterministic episode."""
    obs, _ = env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        obs, reward, terminated, truncated, _ = env.step(agent.act(obs, deterministic=True))
        total += float(reward)
        done = terminated or truncated
    return total


def _checkpoint(
    run: Path,
    agent: SACAgent,
    buffer: ReplayBuffer,
    rng: np.random.Generator,
    step: int,
    episode: int,
    wall_time_s: float,
) -> None:
    """Checkpoints are taken between episodes, so a resumed run starts the next episode afresh."""
    staging = rundir.new_staging(run)
    state = {
        "agent": agent.state_dict(),
        "numpy_rng": rng.bit_generator.state,
        "torch_rng": torch.get_rng_state(),
        "cuda_rng": devices.rng_state(agent.config.device),
        "step": step,
        "episode": episode,
        "wall_time_s": wall_time_s,
    }
    torch.save(state, staging / "state.pt")
    buffer.save(staging / "replay.npz")
    rundir.commit_checkpoint(run, staging)
