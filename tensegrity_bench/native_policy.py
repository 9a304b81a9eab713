"""The native runtime: a G-SAC or M-SAC policy file's deterministic action without torch, made for one observation.

A robot acts on one observation at a time, and there TorchScript's cost is its per-call overhead,
not its arithmetic: one G-SAC-2 action through ``Policy.act`` takes ~260-460 µs on a 2-core EPYC
where its 8 matrix products alone take ~100-230 µs (``tbench bench``: ``inference_p50_us``,
``inference_matmul_floor_us``). This runtime reads the file's parameters once and computes the same
function in compiled loops (numba): the graph actor by the exact algebra of
:meth:`~tensegrity_bench.baselines.networks.MessageLayer.fast` (each node projected once; the
message MLP's last layer folded into the update's, ``U_m W_2``, with ``deg_i U_m b_2`` for any
in-degree), the head on each actuator's active edge, ``tanh(mu)``; the MLP actor as its three
layers. Other operations in another order than TorchScript's: the actions agree to float rounding
(tests: within 1e-5 of the TorchScript file on 3, 4 and 5 bars), not bit for bit, so it is opt-in
(``Policy(path, native=True)``, ``tbench eval --native``, ``tbench hw eval --native``) and results
made with it say so in their provenance (``policy_runtime``).

Files it runs: those ``tbench train`` writes for G-SAC (any depth and width; ``algo`` ``g-sac-L``)
and M-SAC (``m-sac``), whose TorchScript modules are
:class:`~tensegrity_bench.baselines.sac.ExportedGraphPolicy` and
:class:`~tensegrity_bench.baselines.sac.ExportedFlatPolicy`. Any other file is refused in one line.
"""

from __future__ import annotations

from typing import Any

import numpy as np

njit: Any
try:
    from numba import njit
except ImportError:  # NativePolicy says so in one line
    njit = None

LAYER_BLOCKS = 8  # per message layer: W_r, W_s, W_e, b_1, U_v, (U_m W_2), b_u, U_m b_2
HEAD_BLOCKS = 6  # head: W_src, W_dst, W_e, b, w_mu, b_mu


class NativePolicyError(ValueError):
    """A policy file the native runtime cannot run (one line)."""


def _block(params: np.ndarray, layout: np.ndarray, r: int) -> np.ndarray:
    """Block ``r`` of the packed parameters: a [rows, cols] view."""
    off, rows, cols = layout[r, 0], layout[r, 1], layout[r, 2]
    return params[off : off + rows * cols].reshape(rows, cols)


def _affine(x: np.ndarray, wt: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:
    """out = x wt + b: x [n, d], wt [d, o] (the weight transposed), b [o]; vectorized over o.

    Four rows of ``wt`` per pass over the output row (a quarter of the loads and stores of one).
    """
    n, d = x.shape
    o = wt.shape[1]
    quads = d - d % 4
    for i in range(n):
        row, xi = out[i], x[i]
        for j in range(o):
            row[j] = b[j]
        for k in range(0, quads, 4):
            a0, a1, a2, a3 = xi[k], xi[k + 1], xi[k + 2], xi[k + 3]
            w0, w1, w2, w3 = wt[k], wt[k + 1], wt[k + 2], wt[k + 3]
            for j in range(o):
                row[j] += (a0 * w0[j] + a1 * w1[j]) + (a2 * w2[j] + a3 * w3[j])
        for k in range(quads, d):
            a, w = xi[k], wt[k]
            for j in range(o):
                row[j] += a * w[j]


def _graph_forward(
    nodes: np.ndarray,
    edges: np.ndarray,
    src: np.ndarray,
    dst: np.ndarray,
    active: np.ndarray,
    deg: np.ndarray,
    params: np.ndarray,
    layout: np.ndarray,
    out: np.ndarray,
) -> None:
    # nodes [B, V, 8], edges [B, E, 4], src/dst [E] (dst receives), active [A], deg [V] in-degrees -> out [B, A]
    batch, v = nodes.shape[0], nodes.shape[1]
    n_edges = src.shape[0]
    layers = (layout.shape[0] - HEAD_BLOCKS) // LAYER_BLOCKS
    zero = np.float32(0.0)
    for b in range(batch):
        x = nodes[b].copy()
        e = edges[b]
        for layer in range(layers):
            r = LAYER_BLOCKS * layer
            w_r, w_s, w_e = _block(params, layout, r), _block(params, layout, r + 1), _block(params, layout, r + 2)
            b_1, u_v, fold = (
                _block(params, layout, r + 3)[0],
                _block(params, layout, r + 4),
                _block(params, layout, r + 5),
            )
            b_u, c_m = _block(params, layout, r + 6)[0], _block(params, layout, r + 7)[0]
            h = w_r.shape[1]
            none = np.zeros(h, dtype=np.float32)
            recv, send = np.empty((v, h), dtype=np.float32), np.empty((v, h), dtype=np.float32)
            term = np.empty((n_edges, h), dtype=np.float32)
            _affine(x, w_r, b_1, recv)
            _affine(x, w_s, none, send)
            _affine(e, w_e, none, term)
            summed = np.zeros((v, h), dtype=np.float32)  # sum over incoming edges of ReLU(msg1)
            for q in range(n_edges):
                s_i, r_i, p_j, t_q = summed[dst[q]], recv[dst[q]], send[src[q]], term[q]
                for c in range(h):
                    s_i[c] += max(r_i[c] + p_j[c] + t_q[c], zero)
            nxt, part = np.empty((v, h), dtype=np.float32), np.empty((v, h), dtype=np.float32)
            _affine(x, u_v, b_u, nxt)
            _affine(summed, fold, none, part)
            for i in range(v):
                row, p_i = nxt[i], part[i]
                for c in range(h):
                    row[c] = max(row[c] + p_i[c] + deg[i] * c_m[c], zero)
            x = nxt
        r = LAYER_BLOCKS * layers
        w_src, w_dst, w_e = _block(params, layout, r), _block(params, layout, r + 1), _block(params, layout, r + 2)
        b_h, w_mu, b_mu = (
            _block(params, layout, r + 3)[0],
            _block(params, layout, r + 4)[0],
            _block(params, layout, r + 5),
        )
        h = w_src.shape[1]
        hid = np.empty((1, h), dtype=np.float32)
        tmp = np.empty((1, h), dtype=np.float32)
        none = np.zeros(h, dtype=np.float32)
        for a in range(active.shape[0]):
            q = active[a]
            _affine(x[src[q] : src[q] + 1], w_src, b_h, hid)
            _affine(x[dst[q] : dst[q] + 1], w_dst, none, tmp)
            hid[0] += tmp[0]
            _affine(e[q : q + 1], w_e, none, tmp)
            mu = b_mu[0, 0]
            for c in range(h):
                mu += max(hid[0, c] + tmp[0, c], zero) * w_mu[c]
            out[b, a] = np.tanh(mu)


def _mlp_forward(obs: np.ndarray, params: np.ndarray, layout: np.ndarray, out: np.ndarray) -> None:
    # obs [B, D] -> out [B, A]: ReLU between the layers, tanh of the last one's (mu) outputs
    x = obs
    last = layout.shape[0] // 2 - 1
    for layer in range(last + 1):
        wt, b = _block(params, layout, 2 * layer), _block(params, layout, 2 * layer + 1)[0]
        y = np.empty((x.shape[0], wt.shape[1]), dtype=np.float32)
        _affine(x, wt, b, y)
        if layer < last:
            for i in range(y.shape[0]):
                for j in range(y.shape[1]):
                    y[i, j] = max(y[i, j], np.float32(0.0))
        x = y
    for i in range(out.shape[0]):
        for j in range(out.shape[1]):
            out[i, j] = np.tanh(x[i, j])


if njit is not None:
    _block, _affine = (njit(cache=True, boundscheck=False)(f) for f in (_block, _affine))
    _graph_forward, _mlp_forward = (njit(cache=True, boundscheck=False)(f) for f in (_graph_forward, _mlp_forward))


def _pack(blocks: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """One float32 array of the 2-D ``blocks`` and its layout: (offset, rows, cols) per block."""
    layout = np.zeros((len(blocks), 3), dtype=np.int64)
    offset = 0
    for k, block in enumerate(blocks):
        layout[k] = (offset, *block.shape)
        offset += block.size
    return np.concatenate([b.ravel() for b in blocks]).astype(np.float32), layout


def _t(w: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(w.T, dtype=np.float32)


class NativePolicy:
    """A G-SAC or M-SAC policy file's deterministic action in compiled loops (see module docstring)."""

    def __init__(self, state: dict[str, Any], obs_mode: str, algo: str, name: str = "policy") -> None:
        if njit is None:
            raise NativePolicyError("the native runtime needs numba (pip install numba)")
        arrays = {k: v.detach().cpu().numpy() for k, v in state.items()}
        self.obs_mode = obs_mode
        self._graph: tuple[np.ndarray, ...] | None = None
        try:
            if obs_mode == "graph" and algo.startswith("g-sac"):
                self.params, self.layout = self._graph_blocks(arrays)
            elif obs_mode == "flat" and algo == "m-sac":
                self.params, self.layout = self._mlp_blocks(arrays)
                self.act_dim = int(self.layout[-1, 2])  # the mu bias block: [1, A]
            else:
                raise NativePolicyError(
                    f"{name}: the native runtime runs G-SAC and M-SAC files, not a {obs_mode} {algo!r} one"
                )
        except KeyError as err:
            raise NativePolicyError(
                f"{name} lacks parameter {err.args[0]}: not a {algo} file as tbench train writes it"
            ) from None

    @staticmethod
    def _graph_blocks(p: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        from tensegrity_bench.baselines.networks import message_layers

        blocks: list[np.ndarray] = []
        for layer in range(message_layers(p)):
            key = f"layers.{layer}."
            w_1, w_2, w_u = p[key + "msg1.weight"], p[key + "msg2.weight"].astype(np.float64), p[key + "update.weight"]
            d = (w_1.shape[1] - 4) // 2  # [V_i, V_j, E_ij] -> 2 d_v + 4
            u_m = w_u[:, d:].astype(np.float64)
            blocks += [
                _t(w_1[:, :d]), _t(w_1[:, d : 2 * d]), _t(w_1[:, 2 * d :]), p[key + "msg1.bias"][None],
                _t(w_u[:, :d]), _t(u_m @ w_2), p[key + "update.bias"][None],
                (u_m @ p[key + "msg2.bias"].astype(np.float64))[None].astype(np.float32),
            ]  # fmt: skip
        w, h = p["head1.weight"], p["head1.weight"].shape[0]
        blocks += [
            _t(w[:, :h]), _t(w[:, h : 2 * h]), _t(w[:, 2 * h :]), p["head1.bias"][None],
            p["head2.weight"][:1], p["head2.bias"][:1][None],
        ]  # fmt: skip
        return _pack(blocks)

    @staticmethod
    def _mlp_blocks(p: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        act_dim = p["net.4.bias"].shape[0] // 2
        return _pack(
            [_t(p["net.0.weight"]), p["net.0.bias"][None], _t(p["net.2.weight"]), p["net.2.bias"][None],
             _t(p["net.4.weight"][:act_dim]), p["net.4.bias"][:act_dim][None]]
        )  # fmt: skip

    def bind(self, edge_index: np.ndarray, active: np.ndarray) -> None:
        """The static graph of the env a graph policy plays (``edge_index`` [2, E], ``active`` [A])."""
        src, dst = (np.ascontiguousarray(edge_index[k], dtype=np.int64) for k in (0, 1))
        deg = np.bincount(dst, minlength=int(edge_index.max()) + 1).astype(np.float32)
        self._graph = (src, dst, np.ascontiguousarray(active, dtype=np.int64), deg)

    def __call__(self, obs: Any) -> np.ndarray:
        """Actions [B, A] for a flat batch [B, D] or a graph dict of ``nodes`` [B, V, 8] and ``edges`` [B, E, 4]."""
        if self.obs_mode == "flat":
            x = np.ascontiguousarray(obs, dtype=np.float32)
            out = np.empty((x.shape[0], self.act_dim), dtype=np.float32)
            _mlp_forward(x, self.params, self.layout, out)
            return out
        if self._graph is None:
            raise NativePolicyError("bind the graph (bind(edge_index, active)) before acting")
        src, dst, active, deg = self._graph
        nodes = np.ascontiguousarray(obs["nodes"], dtype=np.float32)
        edges = np.ascontiguousarray(obs["edges"], dtype=np.float32)
        out = np.empty((nodes.shape[0], active.shape[0]), dtype=np.float32)
        _graph_forward(nodes, edges, src, dst, active, deg, self.params, self.layout, out)
        return out
