"""Hand-written backward passes of the SAC update: twin critic, MLP actor, squashed Gaussian; one Adam step.

A SAC update of 128 x 128 networks runs about a hundred small kernels, and autograd adds bookkeeping
around each (graph nodes, gradient buffers, zero-filled slice gradients) and three optimizer ``step``
calls: about a quarter of an M-SAC update on the 2-core machines ``tbench bench`` has run on. These
functions run the kernels autograd's derivative formulas run, with the same operand layouts
(``addmm``/``bmm`` on the same transposed views, ``threshold_backward``, ``softplus_backward``,
``tanh_backward``), and add each gradient's contributions in the order autograd's engine adds them,
so :meth:`SACAgent.update` gives the same bits as the autograd :meth:`SACAgent.update_reference`
(tests compare parameters and optimizer states after many updates). The G-SAC actor's backward
(the graph network with its compiled edge block) is written the same way in ``graph_grads``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import nn
from torch.nn import functional as F

from tensegrity_bench.baselines.networks import LOG_STD_MAX, LOG_STD_MIN, MLPActor, TwinCritic

aten = torch.ops.aten
LOG_2 = math.log(2.0)
HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)
SOFTPLUS_THRESHOLD = 20.0  # F.softplus's default: above it softplus(x) = x


class Squashed(NamedTuple):
    """A tanh-squashed Gaussian sample: the action, its log-probability, what its backward needs."""

    action: torch.Tensor
    log_prob: torch.Tensor
    std: torch.Tensor
    noise: torch.Tensor
    minus_2u: torch.Tensor


def squashed_gaussian(mu: torch.Tensor, log_std: torch.Tensor) -> Squashed:
    """tanh(mu + std * noise) and its log-probability with the tanh Jacobian.

    log N(u; mu, std) - log(1 - tanh(u)^2), the latter written 2 (log 2 - u - softplus(-2u)) for
    stability. The order of the operations is part of the contract: autograd numbers its graph
    nodes in this order, and :func:`squashed_gaussian_backward` adds gradients in the engine's order.
    """
    std, noise, u = _pre_tanh(mu, log_std)
    log_prob = -0.5 * noise.square() - log_std - HALF_LOG_2PI
    log_2_minus_u = LOG_2 - u
    minus_2u = -2.0 * u
    log_prob = log_prob - 2.0 * (log_2_minus_u - F.softplus(minus_2u))
    return Squashed(torch.tanh(u), log_prob.sum(dim=-1), std, noise, minus_2u)


def _pre_tanh(mu: torch.Tensor, log_std: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """std, the standard normal noise (one draw of torch's generator) and u = mu + std * noise."""
    std = log_std.exp()
    noise = torch.randn_like(mu)
    return std, noise, mu + std * noise


def squashed_action(mu: torch.Tensor, log_std: torch.Tensor) -> torch.Tensor:
    """:func:`squashed_gaussian`'s action alone (acting needs no log-probability): the same draws and bits."""
    return torch.tanh(_pre_tanh(mu, log_std)[2])


def squashed_gaussian_backward(
    s: Squashed, grad_action: torch.Tensor, grad_log_prob: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Gradients of (mu, log_std) from those of the action and of the summed log-probability."""
    g = grad_log_prob.unsqueeze(-1).expand_as(s.action)
    g_inner = -g * 2.0  # d/d(log 2 - u - softplus(-2u))
    g_minus_2u = aten.softplus_backward(-g_inner, s.minus_2u, 1.0, SOFTPLUS_THRESHOLD) * -2.0
    # the engine reaches u from tanh first, then from -2u, then from log 2 - u
    g_u = (aten.tanh_backward(grad_action, s.action) + g_minus_2u) + -g_inner
    return g_u, -g + (g_u * s.noise) * s.std


def clamp_backward(grad: torch.Tensor, raw: torch.Tensor) -> torch.Tensor:
    """Gradient through ``raw.clamp(LOG_STD_MIN, LOG_STD_MAX)``: zero where the clamp held."""
    inside = (raw >= LOG_STD_MIN).logical_and_(raw <= LOG_STD_MAX)
    return torch.where(inside, grad, torch.zeros((), dtype=grad.dtype, device=grad.device))


def _col_major(m: torch.Tensor) -> bool:
    return m.stride(0) == 1 and m.stride(1) == m.size(0)


def mm_mat1_grad(grad: torch.Tensor, mat1: torch.Tensor, mat2: torch.Tensor) -> torch.Tensor:
    """d mat1 of ``mat1 @ mat2`` from d output, as autograd's ``mm_mat1_backward`` forms it.

    Column-major (a product on the transposed views) where ``mat1`` was, row-major otherwise;
    :func:`mm_mat2_grad` likewise for ``mat2``.
    """
    return mat2.mm(grad.t()).t() if _col_major(mat1) else grad.mm(mat2.t())


def mm_mat2_grad(grad: torch.Tensor, mat1: torch.Tensor, mat2: torch.Tensor) -> torch.Tensor:
    """d mat2 of ``mat1 @ mat2`` from d output, as autograd's ``mm_mat2_backward`` forms it."""
    return grad.t().mm(mat1).t() if _col_major(mat2) else mat1.t().mm(grad)


def linear_input_grad(grad: torch.Tensor, x: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """d x of ``F.linear(x, weight[, bias])`` for a contiguous [..., in] ``x`` (a product of its 2-D view)."""
    return mm_mat1_grad(grad.reshape(-1, grad.shape[-1]), x.reshape(-1, x.shape[-1]), weight.t()).view(x.shape)


def linear_weight_grad(grad: torch.Tensor, x: torch.Tensor, weight: torch.Tensor) -> torch.Tensor:
    """d weight of ``F.linear(x, weight[, bias])``, as :func:`linear_input_grad`."""
    return mm_mat2_grad(grad.reshape(-1, grad.shape[-1]), x.reshape(-1, x.shape[-1]), weight.t()).t()


def bias_grad(grad: torch.Tensor) -> torch.Tensor:
    """The reduction autograd's engine runs for a bias broadcast over a linear layer's rows (sum_to)."""
    return grad.reshape(-1, grad.shape[-1]).sum(0, keepdim=True).view(grad.shape[-1])


class CriticPass(NamedTuple):
    """The twin critic's input (expanded per head) and hidden activations, kept for the backward."""

    x: torch.Tensor
    h1: torch.Tensor
    h2: torch.Tensor


def critic_forward(critic: TwinCritic, obs: torch.Tensor, action: torch.Tensor) -> tuple[torch.Tensor, CriticPass]:
    """Q values [n, B], the same kernels as ``TwinCritic.forward`` (a 3-layer critic, as built)."""
    x = torch.cat([obs, action], dim=-1).unsqueeze(0).expand(critic.n, -1, -1)
    (w1, w2, w3), (b1, b2, b3) = critic.weights, critic.biases
    h1 = torch.relu(torch.baddbmm(b1, x, w1))
    h2 = torch.relu(torch.baddbmm(b2, h1, w2))
    return torch.baddbmm(b3, h2, w3).squeeze(-1), CriticPass(x, h1, h2)


def _critic_hidden_grads(critic: TwinCritic, grad_q: torch.Tensor, saved: CriticPass) -> list[torch.Tensor]:
    """dL/d(pre-activation) of each layer, first to last, from dL/dQ [n, B]."""
    _, w2, w3 = critic.weights
    g3 = grad_q.unsqueeze(-1)
    g2 = aten.threshold_backward(g3.bmm(w3.transpose(1, 2)), saved.h2, 0)
    return [aten.threshold_backward(g2.bmm(w2.transpose(1, 2)), saved.h1, 0), g2, g3]


def critic_backward(critic: TwinCritic, grad_q: torch.Tensor, saved: CriticPass) -> list[torch.Tensor]:
    """Parameter gradients from dL/dQ [n, B], in ``critic.parameters()`` order (weights, then biases)."""
    hidden = _critic_hidden_grads(critic, grad_q, saved)
    grad_w = [x.transpose(1, 2).bmm(g) for x, g in zip((saved.x, saved.h1, saved.h2), hidden, strict=True)]
    return grad_w + [g.sum(1, keepdim=True) for g in hidden]


def critic_input_grad(critic: TwinCritic, grad_q: torch.Tensor, saved: CriticPass) -> torch.Tensor:
    """dL/d[obs, action] [B, D] from dL/dQ [n, B], summed over the heads."""
    return _critic_hidden_grads(critic, grad_q, saved)[0].bmm(critic.weights[0].transpose(1, 2)).sum(0)


class ActorPass(NamedTuple):
    """The MLP actor's input, hidden activations and unclamped log std, kept for the backward."""

    x: torch.Tensor
    h1: torch.Tensor
    h2: torch.Tensor
    raw_log_std: torch.Tensor


def _linears(actor: MLPActor) -> list[nn.Linear]:
    return [m for m in actor.net if isinstance(m, nn.Linear)]


def mlp_actor_forward(actor: MLPActor, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, ActorPass]:
    """(mu, log_std), the same kernels as ``MLPActor.forward`` (``F.linear`` on a matrix is ``addmm``)."""
    l1, l2, l3 = _linears(actor)
    h1 = torch.relu(torch.addmm(l1.bias, obs, l1.weight.t()))
    h2 = torch.relu(torch.addmm(l2.bias, h1, l2.weight.t()))
    out = torch.addmm(l3.bias, h2, l3.weight.t())
    raw = out[..., actor.act_dim :]
    return out[..., : actor.act_dim], raw.clamp(LOG_STD_MIN, LOG_STD_MAX), ActorPass(obs, h1, h2, raw)


def mlp_actor_backward(
    actor: MLPActor, grad_mu: torch.Tensor, grad_log_std: torch.Tensor, saved: ActorPass
) -> list[torch.Tensor]:
    """Parameter gradients in ``actor.parameters()`` order from those of (mu, clamped log_std)."""
    l1, l2, l3 = _linears(actor)
    g3 = torch.cat([grad_mu, clamp_backward(grad_log_std, saved.raw_log_std)], dim=-1)
    g2 = aten.threshold_backward(linear_input_grad(g3, saved.h2, l3.weight), saved.h2, 0)
    g1 = aten.threshold_backward(linear_input_grad(g2, saved.h1, l2.weight), saved.h1, 0)
    layers = ((g1, saved.x, l1), (g2, saved.h1, l2), (g3, saved.h2, l3))
    return [t for g, x, lin in layers for t in (linear_weight_grad(g, x, lin.weight), bias_grad(g))]


@torch.compiler.disable  # a compiled update (sac.compiled) runs it eagerly between its pieces
def adam_step(optimizers: tuple[torch.optim.Adam, ...]) -> None:
    """One fused Adam step of every parameter of ``optimizers`` (one group each, the same settings).

    The same two kernels ``Adam(fused=True).step`` runs per optimizer, once for all of them; the
    first step goes through ``step`` itself, which creates the optimizer state.
    """
    keys = ("lr", "betas", "eps", "weight_decay", "amsgrad", "maximize", "fused", "decoupled_weight_decay")
    groups = [group for opt in optimizers for group in opt.param_groups]
    if len(groups) != len(optimizers) or len({tuple(g[k] for k in keys) for g in groups}) != 1:
        raise ValueError(f"adam_step needs one param group per optimizer, all with the same {', '.join(keys)}")
    group = groups[0]
    if group["amsgrad"] or group["maximize"] or group["decoupled_weight_decay"] or not group["fused"]:
        raise ValueError("adam_step runs fused Adam without amsgrad, maximize or decoupled weight decay")
    if any(not opt.state for opt in optimizers):
        for opt in optimizers:
            opt.step()
        return
    params, grads, exp_avgs, exp_avg_sqs, steps = [], [], [], [], []
    for opt in optimizers:
        for p in opt.param_groups[0]["params"]:
            state = opt.state[p]
            params.append(p)
            grads.append(p.grad)
            exp_avgs.append(state["exp_avg"])
            exp_avg_sqs.append(state["exp_avg_sq"])
            steps.append(state["step"])
    torch._foreach_add_(steps, 1)
    beta1, beta2 = group["betas"]
    torch._fused_adam_(
        params,
        grads,
        exp_avgs,
        exp_avg_sqs,
        [],
        steps,
        amsgrad=False,
        lr=group["lr"],
        beta1=beta1,
        beta2=beta2,
        weight_decay=group["weight_decay"],
        eps=group["eps"],
        maximize=False,
        grad_scale=None,
        found_inf=None,
    )
