"""The GNN actor's edge block as one compiled loop (numba), forward and backward.

For a receiver-sorted graph of uniform in-degree k, message passing needs per receiver i

    S_i = sum_k ReLU(R_i + P_{s(i,k)} + W_e E_ik)

(R: receiver projection with bias, P: sender projections, E: edge features, W_e: their block of the
message MLP's first layer, s(i,k): the k-th sender). Written with torch ops that is a split of the
[W_r; W_s] projection, a bias add, a matmul that writes the edge term W_e E as a [B, V k, d_h]
tensor, a gather, two broadcast adds, a ReLU and a sum over a [B, V, k, d_h] tensor, each a pass over
memory, with as many again in the backward. Here the forward reads R and P in place from the
projection, adds the bias, and forms each edge in one pass over its d_h lanes (its d_e = 4 products,
the pre-activation, the ReLU and the receiver's sum), keeping only the ReLU mask (one byte per
element; not even that where no gradient is wanted); the backward is one pass (after zeroing the
senders' rows) that writes the projection's gradient in the same layout; W_e's gradient and the
bias's are the same matmul and sum autograd runs for the torch expression. The loops add in the
order torch's ops do (the bias first, then the sender, then the edge term's products left to right,
as the GEMM accumulates them; with the one-hot edge types only the distance's product is rounded),
so results were bit-identical to the torch expression on the machines tested (the tests check
outputs and gradients to float tolerance, and whole SAC updates).

The loops run on the calling thread. Splitting the batch over numba's threads (``parallel=True``,
the same bits) was measured and left out: numba's OpenMP pool is not torch's, and once it had run,
the torch work of the same process (the rest of the update, another algorithm's loop in ``tbench
bench``) ran 1.2-1.4x slower in the runs measured, for no reliable gain of the update itself on a
2-core machine.

Both loops are also registered as torch custom ops, ``tbench::edge_forward`` and
``tbench::edge_backward`` (with their shapes for tracing), which :func:`run_forward` and
:func:`run_backward` call inside ``torch.compile``: a compiled SAC update runs them as they are.

numba compiles the loops on first use (cached on disk, ``cache=True``); the torch expression
(``networks._edge_sum``) stays the reference path and is used wherever this one does not apply (no
numba, not float32 on the CPU).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

D_E = 4  # the edge features the loops are written for (the graph observation's: distance, one-hot type)

njit: Any
try:
    from numba import njit
except ImportError:  # the torch path still works; ``available()`` says which one runs
    njit = None


def available() -> bool:
    """Whether the compiled edge block can run here (numba importable)."""
    return njit is not None


def _forward(
    rp: np.ndarray,
    sp: np.ndarray,
    s0: int,
    bias: np.ndarray,
    e: np.ndarray,
    w_t: np.ndarray,
    sender: np.ndarray,
    k: int,
    out: np.ndarray,
    mask: np.ndarray,
) -> None:
    # R_i is rp[b, i, 0] (+ bias where it has d_h entries), P_j is sp[b, j, s0]: rp and sp are
    # [B, V, parts, d_h], so the two halves of one projection are read in place, each row a contiguous
    # array (a column offset inside a row would defeat vectorization). Each edge is one pass over its
    # d_h lanes (d_e = 4, its four products summed left to right, as in the GEMM), which LLVM
    # vectorizes; the ReLU's zero is a float32, so no lane widens to float64. An empty ``mask`` is not
    # written (inference, no backward).
    nodes, hidden = out.shape[1], out.shape[2]
    zero = np.float32(0.0)
    has_bias, has_mask = bias.shape[0] == hidden, mask.shape[0] == out.shape[0]
    r = np.empty(hidden, dtype=out.dtype)  # the receiver's term
    acc = np.empty(hidden, dtype=out.dtype)  # the receiver's sum
    w0, w1, w2, w3 = w_t[0], w_t[1], w_t[2], w_t[3]
    for b in range(out.shape[0]):
        for i in range(nodes):
            row = rp[b, i, 0]
            if has_bias:
                for c in range(hidden):
                    r[c] = row[c] + bias[c]
            else:
                for c in range(hidden):
                    r[c] = row[c]
            for c in range(hidden):
                acc[c] = 0.0
            for kk in range(k):
                edge = i * k + kk
                p = sp[b, sender[edge], s0]
                x0, x1, x2, x3 = e[b, edge, 0], e[b, edge, 1], e[b, edge, 2], e[b, edge, 3]
                if has_mask:
                    m = mask[b, edge]
                    for c in range(hidden):
                        t = r[c] + p[c] + (((x0 * w0[c] + x1 * w1[c]) + x2 * w2[c]) + x3 * w3[c])
                        m[c] = t > zero
                        acc[c] += max(t, zero)
                else:  # the same lanes without the mask
                    for c in range(hidden):
                        t = r[c] + p[c] + (((x0 * w0[c] + x1 * w1[c]) + x2 * w2[c]) + x3 * w3[c])
                        acc[c] += max(t, zero)
            o = out[b, i]
            for c in range(hidden):
                o[c] = acc[c]


def _backward(
    grad: np.ndarray,
    mask: np.ndarray,
    sender: np.ndarray,
    k: int,
    gr: np.ndarray,
    gs: np.ndarray,
    s0: int,
    g_et: np.ndarray,
) -> None:
    # g_recv into gr[b, i, 0], g_send summed into gs[b, j, s0]; layouts as in _forward
    batch, nodes, hidden = grad.shape
    for b in range(batch):
        for j in range(gs.shape[1]):
            p = gs[b, j, s0]
            for c in range(hidden):
                p[c] = 0.0
    for b in range(batch):
        for i in range(nodes):
            g = grad[b, i]
            row = gr[b, i, 0]
            for c in range(hidden):
                row[c] = 0.0
            for kk in range(k):
                edge = i * k + kk
                p = gs[b, sender[edge], s0]
                m = mask[b, edge]
                ge = g_et[b, edge]
                for c in range(hidden):  # one loop: three split ones, vectorized, measured slower
                    x = g[c] * np.float32(m[c])
                    ge[c] = x
                    row[c] += x
                    p[c] += x


if njit is not None:
    _forward = njit(cache=True, boundscheck=False)(_forward)
    _backward = njit(cache=True, boundscheck=False)(_backward)


def edge_sum(
    recv: torch.Tensor,
    send: torch.Tensor | None,
    bias: torch.Tensor | None,
    edges: torch.Tensor,
    w_e: torch.Tensor,
    sender: torch.Tensor,
    k: int,
) -> torch.Tensor:
    """S [B, V, d_h] = sum_k ReLU(R_i + P_{sender(i,k)} + (edges W_e^T)_ik), differentiable in its tensors.

    ``recv`` [B, V, d_h] and ``send`` [B, V, d_h]; or ``send`` None and ``recv`` [B, V, 2 d_h], one
    projection whose halves are R and P, read in place (the fast path's [W_r; W_s] product), its
    gradient written the same way (no split, no concatenation). ``bias`` [d_h] or None is added to R
    first, as ``R + bias`` would be. ``edges`` [B, V k, 4] (receiver-sorted, no gradient), ``w_e``
    [d_h, 4]. Where no gradient is wanted (no_grad, inference) the ReLU mask is not written.
    """
    if w_e.shape[-1] != D_E:
        raise ValueError(f"the compiled edge block takes {D_E} edge features, got {w_e.shape[-1]}")
    wanted = (t for t in (recv, send, bias, w_e) if t is not None)
    if torch.is_grad_enabled() and any(t.requires_grad for t in wanted):
        return FusedEdgeSum.apply(recv, send, bias, edges, w_e, sender, k)
    return run_forward(recv, send, bias, edges, w_e, sender, k, keep_mask=False)[0]


def run_forward(
    recv: torch.Tensor,
    send: torch.Tensor | None,
    bias: torch.Tensor | None,
    edges: torch.Tensor,
    w_e: torch.Tensor,
    sender: torch.Tensor,
    k: int,
    keep_mask: bool,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The compiled forward on detached inputs: (S, the ReLU mask or an empty one, the edges it read).

    Inside ``torch.compile`` (a compiled SAC update) it runs as the custom op ``tbench::edge_forward``,
    which Inductor calls as it is; outside, directly.
    """
    edges = edges.detach().contiguous()
    op = torch.ops.tbench.edge_forward if torch.compiler.is_compiling() else _forward_impl
    out, mask = op(recv, send, bias, edges, w_e, sender, k, keep_mask)
    return out, mask, edges


def _forward_impl(
    recv: torch.Tensor,
    send: torch.Tensor | None,
    bias: torch.Tensor | None,
    edges: torch.Tensor,
    w_e: torch.Tensor,
    sender: torch.Tensor,
    k: int,
    keep_mask: bool,
) -> tuple[torch.Tensor, torch.Tensor]:
    hidden = w_e.shape[0]
    recv, edges = recv.detach().contiguous(), edges.detach().contiguous()
    rp = _parts(recv, hidden)
    sp, s0 = (rp, 1) if send is None else (_parts(send.detach().contiguous(), hidden), 0)
    bias_np = np.empty(0, np.float32) if bias is None else bias.detach().contiguous().numpy()
    out = torch.empty((*recv.shape[:2], hidden), dtype=recv.dtype)
    mask = torch.empty((*edges.shape[:2], hidden) if keep_mask else (0, 0, 0), dtype=torch.bool)
    w_t = w_e.detach().t().contiguous()
    _forward(rp, sp, s0, bias_np, edges.numpy(), w_t.numpy(), sender.numpy(), k, out.numpy(), mask.numpy())
    return out, mask


_forward_op = torch.library.custom_op("tbench::edge_forward", _forward_impl, mutates_args=())


@_forward_op.register_fake
def _(recv: torch.Tensor, *args: Any) -> tuple[torch.Tensor, torch.Tensor]:
    """The outputs' shapes for tracing: S [B, V, d_h] and the mask [B, V k, d_h] (empty unless kept)."""
    _, _, edges, w_e, _, _, keep_mask = args
    hidden = w_e.shape[0]
    mask = (*edges.shape[:2], hidden) if keep_mask else (0, 0, 0)
    return recv.new_empty((*recv.shape[:2], hidden)), recv.new_empty(mask, dtype=torch.bool)


def _parts(x: torch.Tensor, hidden: int) -> np.ndarray:
    """A contiguous [B, V, P d_h] tensor as the kernels' [B, V, P, d_h] array (the same memory)."""
    return x.numpy().reshape(*x.shape[:2], -1, hidden)


class FusedEdgeSum(torch.autograd.Function):
    """:func:`edge_sum` with its backward (the ReLU mask kept)."""

    @staticmethod
    def forward(
        ctx: Any,
        recv: torch.Tensor,
        send: torch.Tensor | None,
        bias: torch.Tensor | None,
        edges: torch.Tensor,
        w_e: torch.Tensor,
        sender: torch.Tensor,
        k: int,
    ) -> torch.Tensor:
        out, mask, edges = run_forward(recv, send, bias, edges, w_e, sender, k, keep_mask=True)
        ctx.save_for_backward(mask, edges)
        ctx.sender, ctx.k = sender, k
        ctx.shapes = recv.shape, None if send is None else send.shape
        return out

    @staticmethod
    def backward(ctx: Any, grad: torch.Tensor) -> tuple[torch.Tensor | None, ...]:
        mask, edges = ctx.saved_tensors
        recv_shape, send_shape = ctx.shapes
        g_recv, g_send, g_bias, g_w = run_backward(
            grad, mask, edges, ctx.sender, ctx.k, recv_shape, send_shape, ctx.needs_input_grad[2]
        )
        return g_recv, g_send, g_bias, None, g_w, None, None


def run_backward(
    grad: torch.Tensor,
    mask: torch.Tensor,
    edges: torch.Tensor,
    sender: torch.Tensor,
    k: int,
    recv_shape: tuple[int, ...],
    send_shape: tuple[int, ...] | None,
    wants_bias: bool,
) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor | None, torch.Tensor]:
    """The compiled backward from dS and :func:`run_forward`'s mask and edges: (dR, dP or None, d bias or None, dW_e).

    dR (and dP) in the layout R (and P) came in; the bias's and W_e's gradients are the sum and the
    product autograd forms for the torch expression. Inside ``torch.compile`` the kernel runs as the
    custom op ``tbench::edge_backward``.
    """
    op = torch.ops.tbench.edge_backward if torch.compiler.is_compiling() else _backward_impl
    g_recv, g_send, g_et = op(grad, mask, sender, k, list(recv_shape), list(send_shape or ()))
    hidden = grad.shape[2]
    # the sum autograd forms for the broadcast R + bias (sum_to: over the leading dims, kept, then viewed)
    g_bias = g_recv[..., :hidden].sum((0, 1), keepdim=True).view(hidden) if wants_bias else None
    # the product autograd forms for F.linear(edges, w_e): (edges^T g) transposed, the same kernel and layouts
    g_w = edges.reshape(-1, edges.shape[2]).t().mm(g_et.view(-1, g_et.shape[2])).t()
    return g_recv, g_send if send_shape is not None else None, g_bias, g_w


def _backward_impl(
    grad: torch.Tensor, mask: torch.Tensor, sender: torch.Tensor, k: int, recv_shape: list[int], send_shape: list[int]
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """(dR, dP, the per-edge gradient); dP empty where ``send_shape`` is (R and P in one projection)."""
    grad = grad.contiguous()
    hidden = grad.shape[2]
    g_recv = torch.empty(recv_shape, dtype=grad.dtype)  # every element written by the kernel
    g_send = torch.empty(send_shape or (0,), dtype=grad.dtype)
    gr = _parts(g_recv, hidden)
    gs, s0 = (gr, 1) if not send_shape else (_parts(g_send, hidden), 0)
    g_et = torch.empty(mask.shape, dtype=grad.dtype)
    _backward(grad.numpy(), mask.numpy(), sender.numpy(), k, gr, gs, s0, g_et.numpy())
    return g_recv, g_send, g_et


_backward_op = torch.library.custom_op("tbench::edge_backward", _backward_impl, mutates_args=())


@_backward_op.register_fake
def _(grad: torch.Tensor, mask: torch.Tensor, *args: Any) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The outputs' shapes for tracing: dR, dP (empty where R and P are one projection), the per-edge gradient."""
    _, _, recv_shape, send_shape = args
    return grad.new_empty(recv_shape), grad.new_empty(send_shape or (0,)), grad.new_empty(mask.shape)


def applies(edges: torch.Tensor, *tensors: torch.Tensor) -> bool:
    """Whether the compiled block takes these inputs: numba present, float32 tensors on the CPU, 4 edge features."""
    on_cpu = all(t.device.type == "cpu" and t.dtype == torch.float32 for t in (edges, *tensors))
    return available() and on_cpu and edges.shape[-1] == D_E
