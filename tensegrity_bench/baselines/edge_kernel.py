"""The GNN actor's edge block as one compiled loop (numba), forward and backward.

For a receiver-sorted graph of uniform in-degree k, message passing needs per receiver i

    S_i = sum_k ReLU(R_i + P_{s(i,k)} + W_e E_ik)

(R: receiver projection with bias, P: sender projections, E: edge features, W_e: their block of the
message MLP's first layer, s(i,k): the k-th sender). Written with torch ops that is a matmul that
writes the edge term W_e E as a [B, V k, d_h] tensor, a gather, two broadcast adds, a ReLU and a sum
over a [B, V, k, d_h] tensor, each a pass over memory, with as many again in the backward. Here the
forward is one pass that forms each edge's term in a scratch row of d_h floats (d_e = 4 products per
element) and keeps only the ReLU mask (one byte per element), and the backward one pass that writes
the input gradients; W_e's gradient is the same matmul autograd runs for the torch expression. The
loops add in the order torch's ops do (the edge term's products left to right, as the GEMM
accumulates them; with the one-hot edge types only the distance's product is rounded), so results
were bit-identical to the torch expression on the machines tested (the tests check outputs and
gradients to float tolerance, and whole SAC updates).

numba compiles the loops on first use (cached on disk, ``cache=True``); the torch expression in
``networks.MessageLayer.fast`` stays the reference path and is used wherever this one does not apply
(no numba, not float32 on the CPU).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

njit: Any
try:
    from numba import njit
except ImportError:  # the torch path still works; ``available()`` says which one runs
    njit = None


def available() -> bool:
    """Whether the compiled edge block can run here (numba importable)."""
    return njit is not None


def _forward(
    recv: np.ndarray, send: np.ndarray, e: np.ndarray, w_t: np.ndarray, sender: np.ndarray, k: int, out, mask
) -> None:
    batch, nodes, hidden = recv.shape
    d_e = e.shape[2]
    t = np.empty(hidden, dtype=recv.dtype)  # one edge's term, in cache
    for b in range(batch):
        for i in range(nodes):
            for c in range(hidden):
                out[b, i, c] = 0.0
            for kk in range(k):
                edge = i * k + kk
                s = sender[edge]
                for c in range(hidden):
                    t[c] = e[b, edge, 0] * w_t[0, c]
                for q in range(1, d_e):
                    for c in range(hidden):
                        t[c] += e[b, edge, q] * w_t[q, c]
                for c in range(hidden):
                    x = recv[b, i, c] + send[b, s, c] + t[c]
                    mask[b, edge, c] = x > 0.0
                    out[b, i, c] += max(x, 0.0)


def _backward(grad: np.ndarray, mask: np.ndarray, sender: np.ndarray, k: int, g_recv, g_send, g_et) -> None:
    batch, nodes, hidden = grad.shape
    g_send[:] = 0.0
    for b in range(batch):
        for i in range(nodes):
            for c in range(hidden):
                g_recv[b, i, c] = 0.0
            for kk in range(k):
                edge = i * k + kk
                s = sender[edge]
                for c in range(hidden):
                    g = grad[b, i, c] * mask[b, edge, c]
                    g_et[b, edge, c] = g
                    g_recv[b, i, c] += g
                    g_send[b, s, c] += g


if njit is not None:
    _forward = njit(cache=True, boundscheck=False)(_forward)
    _backward = njit(cache=True, boundscheck=False)(_backward)


class FusedEdgeSum(torch.autograd.Function):
    """S [B, V, d_h] = sum_k ReLU(recv_i + send_{sender(i,k)} + (edges W_e^T)_ik), differentiable in recv, send, W_e.

    ``edges`` [B, V k, d_e] (receiver-sorted, no gradient), ``w_e`` [d_h, d_e].
    """

    @staticmethod
    def forward(
        ctx: Any,
        recv: torch.Tensor,
        send: torch.Tensor,
        edges: torch.Tensor,
        w_e: torch.Tensor,
        sender: torch.Tensor,
        k: int,
    ) -> torch.Tensor:
        recv, send, edges = (t.detach().contiguous() for t in (recv, send, edges))
        out = torch.empty_like(recv)
        mask = torch.empty((*edges.shape[:2], recv.shape[2]), dtype=torch.bool)
        sender_np = sender.numpy()
        w_t = w_e.detach().t().contiguous()
        _forward(recv.numpy(), send.numpy(), edges.numpy(), w_t.numpy(), sender_np, k, out.numpy(), mask.numpy())
        ctx.save_for_backward(mask, edges)
        ctx.sender, ctx.k, ctx.send_shape = sender_np, k, send.shape
        return out

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        mask, edges = ctx.saved_tensors
        grad = grad.contiguous()
        g_recv = torch.empty_like(grad)
        g_send = torch.empty(ctx.send_shape, dtype=grad.dtype)
        g_et = torch.empty(mask.shape, dtype=grad.dtype)
        _backward(grad.numpy(), mask.numpy(), ctx.sender, ctx.k, g_recv.numpy(), g_send.numpy(), g_et.numpy())
        # the product autograd forms for F.linear(edges, w_e): (edges^T g) transposed, the same kernel and layouts
        g_w = edges.reshape(-1, edges.shape[2]).t().mm(g_et.view(-1, g_et.shape[2])).t()
        return g_recv, g_send, None, g_w, None, None


def applies(*tensors: torch.Tensor) -> bool:
    """Whether the compiled block takes these inputs: numba present, float32 tensors on the CPU."""
    return available() and all(t.device.type == "cpu" and t.dtype == torch.float32 for t in tensors)
