"""The G-SAC actor's backward by hand: the fast graph network with its compiled edge block, no autograd.

:func:`graph_actor_forward` runs the kernels ``GraphActor.planned`` runs (batch >= FOLD_MIN_BATCH,
fused edge block) and keeps what the backward needs; :func:`graph_actor_backward` runs the kernels
autograd's derivative formulas run for that graph. Every matrix product goes through
``grads.mm_mat1_grad`` / ``grads.mm_mat2_grad``, which pick the operand layouts the way autograd's
``mm_mat1_backward`` and ``mm_mat2_backward`` do from the forward operands' strides, so each
gradient is the same kernel on the same layout. No gradient here has more than two contributions,
so the order in which autograd's engine adds them cannot change a bit; :meth:`SACAgent.update`
gives the bits of the autograd :meth:`SACAgent.update_reference` (tests compare parameters and
optimizer states after many updates).

Where the fast fused path does not run (no numba, a batch below FOLD_MIN_BATCH, another dtype or
device), :func:`applies` is False and the update keeps the actor on autograd.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch.nn import functional as F

from tensegrity_bench.baselines import edge_kernel
from tensegrity_bench.baselines.grads import (
    aten,
    bias_grad,
    clamp_backward,
    linear_input_grad,
    linear_weight_grad,
    mm_mat1_grad,
    mm_mat2_grad,
)
from tensegrity_bench.baselines.networks import FOLD_MIN_BATCH, LOG_STD_MAX, LOG_STD_MIN, GraphActor, GraphPlan


def applies(actor: GraphActor, nodes: torch.Tensor, edges: torch.Tensor) -> bool:
    """Whether the hand-written backward covers this actor on these inputs (fast, fused, a batch to fold)."""
    fits = actor.fast and actor.fused and nodes.shape[0] >= FOLD_MIN_BATCH
    return fits and edge_kernel.applies(edges, nodes, actor.head1.weight)


class LayerPass(NamedTuple):
    """One message-passing layer's input, [W_r; W_s], ReLU mask of its edge block, edge sum, folded weight, output."""

    v: torch.Tensor
    w_rs: torch.Tensor
    mask: torch.Tensor
    summed: torch.Tensor
    folded: torch.Tensor
    out: torch.Tensor


class GraphPass(NamedTuple):
    """What the actor's backward needs: the sorted edges, each layer's pass, the head's inputs and activations."""

    edges: torch.Tensor
    layers: list[LayerPass]
    v_src: torch.Tensor
    v_dst: torch.Tensor
    e_head: torch.Tensor
    hid: torch.Tensor
    out: torch.Tensor


def graph_actor_forward(
    actor: GraphActor, nodes: torch.Tensor, edges: torch.Tensor, plan: GraphPlan
) -> tuple[torch.Tensor, torch.Tensor, GraphPass]:
    """(mu, log_std) with the kernels of ``actor.planned`` (where :func:`applies`), and the pass for the backward."""
    e_sorted = edges.index_select(1, plan.order)
    v = nodes
    passes = []
    for layer in actor.layers:
        d, h = layer.d_v, layer.msg1.bias.shape[0]
        w_r, w_s, w_e = layer.msg1.weight.split([d, d, e_sorted.shape[-1]], dim=1)
        w_rs = torch.cat([w_r, w_s], dim=0)
        both = F.linear(v, w_rs)
        summed, mask, _ = edge_kernel.run_forward(
            both, None, layer.msg1.bias, e_sorted, w_e, plan.sender, plan.k, keep_mask=True
        )
        u_v, u_m = layer.update.weight.split([d, h], dim=1)
        folded = u_m @ layer.msg2.weight
        bias = layer.update.bias + plan.k * (u_m @ layer.msg2.bias)
        out = F.relu(F.linear(v, u_v, bias) + F.linear(summed, folded))
        passes.append(LayerPass(v, w_rs, mask, summed, folded, out))
        v = out
    w_src, w_dst, w_e = actor.head1.weight.split([actor.hidden, actor.hidden, edges.shape[-1]], dim=1)
    v_src, v_dst = v.index_select(1, plan.head_src), v.index_select(1, plan.head_dst)
    e_head = edges.index_select(1, plan.head_edges)
    hid = F.relu(F.linear(v_src, w_src, actor.head1.bias) + F.linear(v_dst, w_dst) + F.linear(e_head, w_e))
    out = actor.head2(hid)
    saved = GraphPass(e_sorted, passes, v_src, v_dst, e_head, hid, out)
    return out[..., 0], out[..., 1].clamp(LOG_STD_MIN, LOG_STD_MAX), saved


def graph_actor_backward(
    actor: GraphActor, plan: GraphPlan, grad_mu: torch.Tensor, grad_log_std: torch.Tensor, saved: GraphPass
) -> list[torch.Tensor]:
    """Parameter gradients in ``actor.parameters()`` order from those of (mu, clamped log_std)."""
    out = saved.out
    # the two selects' gradients (zeros but for their column), added as the engine adds them
    g_mu, g_ls = torch.zeros_like(out), torch.zeros_like(out)
    g_mu[..., 0] = grad_mu
    g_ls[..., 1] = clamp_backward(grad_log_std, out[..., 1])
    g_out = g_mu + g_ls
    g_hid = linear_input_grad(g_out, saved.hid, actor.head2.weight)
    head2 = [linear_weight_grad(g_out, saved.hid, actor.head2.weight), bias_grad(g_out)]
    g_pre = aten.threshold_backward(g_hid, saved.hid, 0)
    w_src, w_dst, w_e = actor.head1.weight.split([actor.hidden, actor.hidden, saved.e_head.shape[-1]], dim=1)
    g_w_head = [
        linear_weight_grad(g_pre, x, w) for x, w in ((saved.v_src, w_src), (saved.v_dst, w_dst), (saved.e_head, w_e))
    ]
    head1 = [torch.cat(g_w_head, dim=1), bias_grad(g_pre)]
    # the two index_selects' gradients (zeros.index_add_ each), then their sum; not one buffer, which
    # would add a node's repeated contributions in another order
    v_out = saved.layers[-1].out
    g_v = torch.zeros_like(v_out).index_add_(1, plan.head_src, linear_input_grad(g_pre, saved.v_src, w_src))
    g_v = g_v + torch.zeros_like(v_out).index_add_(1, plan.head_dst, linear_input_grad(g_pre, saved.v_dst, w_dst))
    layer_grads: list[list[torch.Tensor]] = []
    for index in reversed(range(len(actor.layers))):
        layer, lp = actor.layers[index], saved.layers[index]
        d, h = layer.d_v, layer.msg1.bias.shape[0]
        g_pre = aten.threshold_backward(g_v, lp.out, 0)
        g_summed = linear_input_grad(g_pre, lp.summed, lp.folded)
        g_folded = linear_weight_grad(g_pre, lp.summed, lp.folded)
        u_v, u_m = layer.update.weight.split([d, h], dim=1)
        g_bias = bias_grad(g_pre)
        g_mv = g_bias * plan.k  # through bias = b_f + k U_m b4 (a matrix-vector product)
        g_u_m = mm_mat1_grad(g_folded, u_m, layer.msg2.weight) + g_mv.outer(layer.msg2.bias)
        g_update = torch.cat([linear_weight_grad(g_pre, lp.v, u_v), g_u_m], dim=1)
        g_w4, g_b4 = mm_mat2_grad(g_folded, u_m, layer.msg2.weight), u_m.t().mv(g_mv)
        g_both, _, g_b1, g_w_e = edge_kernel.run_backward(
            g_summed, lp.mask, saved.edges, plan.sender, plan.k, (*lp.summed.shape[:2], 2 * h), None, True
        )
        g_w_rs = linear_weight_grad(g_both, lp.v, lp.w_rs)
        g_w1 = torch.cat([g_w_rs[:h], g_w_rs[h:], g_w_e], dim=1)
        layer_grads.append([g_w1, g_b1, g_w4, g_b4, g_update, g_bias])  # type: ignore[list-item]  # g_b1 is wanted
        if index > 0:  # the first layer's input is the observation's: no gradient
            g_v = linear_input_grad(g_both, lp.v, lp.w_rs) + linear_input_grad(g_pre, lp.v, u_v)
    return [g for grads in reversed(layer_grads) for g in grads] + head1 + head2
