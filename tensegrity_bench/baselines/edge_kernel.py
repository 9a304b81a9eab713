"""The GNN actor's edge block as one compiled loop (numba), forward and backward.

For a receiver-sorted graph of uniform in-degree k, message passing needs per receiver i

    S_i = sum_k ReLU(R_i + P_{s(i,k)} + T_ik)

(R: receiver projection with bias, P: sender projections, T: edge term, s(i,k): the k-th sender).
Written with torch ops that is a gather, two broadcast adds, a ReLU and a sum over a
[B, V, k, d_h] tensor, each a pass over memory, with as many again in the backward. Here the forward
is one pass that keeps only the ReLU mask (one byte per element), and the backward one pass that
writes the three input gradients. The loops add in the order torch's ops do, so results are
bit-identical to the torch expression on the machines tested (the test checks them to float tolerance
and the update test checks whole SAC updates).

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


def _forward(recv: np.ndarray, send: np.ndarray, et: np.ndarray, sender: np.ndarray, k: int, out, mask) -> None:
    batch, nodes, hidden = recv.shape
    for b in range(batch):
        for i in range(nodes):
            for c in range(hidden):
                out[b, i, c] = 0.0
            for kk in range(k):
                edge = i * k + kk
                s = sender[edge]
                for c in range(hidden):
                    x = recv[b, i, c] + send[b, s, c] + et[b, edge, c]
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
    """S [B, V, d_h] = sum_k ReLU(recv_i + send_{sender(i,k)} + edge_term_ik), differentiable in all three."""

    @staticmethod
    def forward(
        ctx: Any, recv: torch.Tensor, send: torch.Tensor, edge_term: torch.Tensor, sender: torch.Tensor, k: int
    ) -> torch.Tensor:
        recv, send, edge_term = (t.detach().contiguous() for t in (recv, send, edge_term))
        out = torch.empty_like(recv)
        mask = torch.empty(edge_term.shape, dtype=torch.bool)
        sender_np = sender.numpy()
        _forward(recv.numpy(), send.numpy(), edge_term.numpy(), sender_np, k, out.numpy(), mask.numpy())
        ctx.save_for_backward(mask)
        ctx.sender, ctx.k, ctx.send_shape = sender_np, k, send.shape
        return out

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        (mask,) = ctx.saved_tensors
        grad = grad.contiguous()
        g_recv = torch.empty_like(grad)
        g_send = torch.empty(ctx.send_shape, dtype=grad.dtype)
        g_et = torch.empty(mask.shape, dtype=grad.dtype)
        _backward(grad.numpy(), mask.numpy(), ctx.sender, ctx.k, g_recv.numpy(), g_send.numpy(), g_et.numpy())
        return g_recv, g_send, g_et, None, None


def applies(*tensors: torch.Tensor) -> bool:
    """Whether the compiled block takes these inputs: numba present, float32 tensors on the CPU."""
    return available() and all(t.device.type == "cpu" and t.dtype == torch.float32 for t in tensors)
