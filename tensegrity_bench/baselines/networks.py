"""Networks of the SAC baselines (paper Table II): the GNN actor, the MLP actor, the twin MLP critic.

GNN actor, per message-passing layer (d_v in, d_e = 4, d_h = 128, ReLU, sum aggregation):
    M_ij = MLP_m(V_i, V_j, E_ij) with MLP_m: (2 d_v + d_e) -> d_h -> d_h, i the receiver;
    M_i = sum_j M_ij;  V_i' = ReLU(MLP_f(V_i, M_i)) with MLP_f: (d_v + d_h) -> d_h.
Head on each actuator's active edge (i -> j): MLP_a(V_i, V_j, E_ij): (2 d_h + d_e) -> d_h -> 2 = (mu, log sigma).

Evaluations of the same parameters, selected by ``fast`` and ``fused``:
* naive: the formula as written, the message MLP run on every directed edge;
* fast (default): exact algebra. The first linear layer of MLP_m on a concatenation is
  W_r V_i + W_s V_j + W_e E_ij + b, so each node is projected once and the projections are gathered
  per edge; the sum over incoming messages commutes with MLP_m's last linear layer (no activation
  after it), so hidden activations are summed per node first and that layer runs once per node:
  sum_j (W h_ij + b) = W (sum_j h_ij) + deg_i b. Same function, about a quarter of the edge work.
A test checks the two agree to 1e-5.
* fused (default where numba is installed): the fast path with its edge term, per-edge gather/add/ReLU/sum and
  that block's backward as one compiled loop each (``edge_kernel``); same operations in the same
  order, so the same numbers as the torch expression (tests check outputs, gradients and updates).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable

import torch
from torch import nn
from torch.nn import functional as F

from tensegrity_bench.baselines import edge_kernel

LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0  # paper Table I
NODE_DIM = 8  # cap position rel. centroid (3), velocity (3), task vector (2)
EDGE_DIM = 4  # distance (1), one-hot type rod / passive / active (3)
FOLD_MIN_BATCH = 32  # below this batch the fused projections and folded weights cost more than they save


class MessageLayer(nn.Module):
    """One message-passing layer: MLP_m on edges, sum at the receiver, MLP_f on nodes."""

    def __init__(self, d_v: int, d_e: int, d_h: int) -> None:
        super().__init__()
        self.d_v = d_v
        self.msg1 = nn.Linear(2 * d_v + d_e, d_h)  # on [V_i (receiver), V_j (sender), E_ij]
        self.msg2 = nn.Linear(d_h, d_h)
        self.update = nn.Linear(d_v + d_h, d_h)  # on [V_i, M_i]

    def naive(self, v: torch.Tensor, e: torch.Tensor, src: torch.Tensor, dst: torch.Tensor) -> torch.Tensor:
        """The formula as written: MLP_m on every edge, index_add at the receivers."""
        pair = torch.cat([v.index_select(1, dst), v.index_select(1, src), e], dim=-1)
        per_edge = self.msg2(F.relu(self.msg1(pair)))
        messages = v.new_zeros(v.shape[0], v.shape[1], per_edge.shape[-1]).index_add_(1, dst, per_edge)
        return F.relu(self.update(torch.cat([v, messages], dim=-1)))

    def fast(self, v: torch.Tensor, e: torch.Tensor, plan: GraphPlan, fused: bool = False) -> torch.Tensor:
        """Exact algebra on a receiver-sorted graph of uniform in-degree k (``plan``); ``fused``: compiled edge block.

        hidden_ij = ReLU(W_r V_i + W_s V_j + W_e E_ij + b) is formed per edge from per-node
        projections (receivers broadcast, senders gathered); it is summed per receiver; MLP_m's last
        layer W4 and MLP_f's message block U_m fold into one matrix U_m W4, since no activation
        separates them: U_m (W4 S_i + k b4) = (U_m W4) S_i + k U_m b4.
        """
        batch, d = v.shape[0], self.d_v
        b1 = self.msg1.bias
        h = b1.shape[0]
        # split, not slices: the backward of a split is one concatenation, that of each slice a zero-filled copy
        w_r, w_s, w_e = self.msg1.weight.split([d, d, e.shape[-1]], dim=1)
        if batch >= FOLD_MIN_BATCH:  # one matmul for both roles: [W_r; W_s]
            both = F.linear(v, torch.cat([w_r, w_s], dim=0))
            if fused and edge_kernel.applies(e, both, w_e):  # its halves and the bias read in place
                summed = edge_kernel.edge_sum(both, None, b1, e, w_e, plan.sender, plan.k)
            else:
                recv, send = both.split(h, dim=-1)
                summed = _edge_sum(recv + b1, send, e, w_e, plan)
        else:
            recv, send = F.linear(v, w_r, b1), F.linear(v, w_s)
            if fused and edge_kernel.applies(e, recv, send, w_e):
                summed = edge_kernel.edge_sum(recv, send, None, e, w_e, plan.sender, plan.k)
            else:
                summed = _edge_sum(recv, send, e, w_e, plan)
        u_v, u_m = self.update.weight.split([d, h], dim=1)
        if batch >= FOLD_MIN_BATCH:  # folding costs d_h^3 once and saves V d_h^2 per sample
            messages = F.linear(summed, u_m @ self.msg2.weight)
            bias = self.update.bias + plan.k * (u_m @ self.msg2.bias)
        else:
            messages = F.linear(F.linear(summed, self.msg2.weight, plan.k * self.msg2.bias), u_m)
            bias = self.update.bias
        return F.relu(F.linear(v, u_v, bias) + messages)


def _edge_sum(
    recv: torch.Tensor, send: torch.Tensor, e: torch.Tensor, w_e: torch.Tensor, plan: GraphPlan
) -> torch.Tensor:
    """sum_k ReLU(recv_i + send_{sender(i,k)} + W_e E_ik) as torch ops: the reference of ``edge_kernel``."""
    batch, n, h = recv.shape
    edge_term = F.linear(e, w_e)
    gathered = send.index_select(1, plan.sender).view(batch, n, plan.k, h)
    return F.relu(recv.unsqueeze(2) + gathered + edge_term.view(batch, n, plan.k, h)).sum(dim=2)


class GraphPlan(nn.Module):
    """The static graph arranged for the fast path: edges sorted by receiver, uniform in-degree k.

    A module of non-persistent buffers, so ``.to(device)`` moves it with the actor that owns it and
    state dicts (checkpoints) do not hold it.

    Attributes:
        order: edge ids sorted by receiver (stable), applied to the edge features.
        sender: sender node of each sorted edge.
        k: in-degree of every node.
        head_src, head_dst: end nodes of each actuator's active edge; head_edges: its edge id.
    """

    order: torch.Tensor
    sender: torch.Tensor
    head_src: torch.Tensor
    head_dst: torch.Tensor
    head_edges: torch.Tensor

    def __init__(self, edge_index: torch.Tensor, active: torch.Tensor) -> None:
        super().__init__()
        src, dst = edge_index[0].long(), edge_index[1].long()
        n = int(edge_index.max()) + 1
        counts = torch.bincount(dst, minlength=n)
        if not bool((counts == counts[0]).all()):
            raise ValueError("the fast graph actor needs every node to have the same in-degree")
        self.k = int(counts[0])
        order = torch.argsort(dst, stable=True)
        buffers = {
            "order": order,
            "sender": src.index_select(0, order),
            "head_src": src.index_select(0, active),
            "head_dst": dst.index_select(0, active),
            "head_edges": active.long(),
        }
        for name, value in buffers.items():
            self.register_buffer(name, value, persistent=False)


def message_layers(names: Iterable[str]) -> int:
    """How many message-passing layers the parameter ``names`` of a GraphActor (or its policy module) hold."""
    return len({name.split(".")[1] for name in names if name.startswith("layers.")})


class GraphActor(nn.Module):
    """The paper's GNN actor: (mu, log sigma) for every actuator from graph observations."""

    def __init__(self, layers: int = 2, hidden: int = 128, fast: bool = True, fused: bool = True) -> None:
        super().__init__()
        if layers < 1:
            raise ValueError(f"layers must be >= 1, got {layers}")
        dims = [NODE_DIM] + [hidden] * layers
        self.layers: list[MessageLayer] = nn.ModuleList(  # type: ignore[assignment]  # a list to mypy
            MessageLayer(dims[k], EDGE_DIM, hidden) for k in range(layers)
        )
        self.head1 = nn.Linear(2 * hidden + EDGE_DIM, hidden)
        self.head2 = nn.Linear(hidden, 2)
        self.hidden = hidden
        self.fast = fast
        self.fused = fused and edge_kernel.available()  # the compiled edge block of the fast path

    def forward(
        self, nodes: torch.Tensor, edges: torch.Tensor, edge_index: torch.Tensor, active: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """nodes [B, V, 8], edges [B, E, 4], edge_index [2, E], active [A] -> mu, log_std [B, A]."""
        if self.fast:
            return self.planned(nodes, edges, GraphPlan(edge_index, active))
        src, dst = edge_index[0], edge_index[1]
        v = nodes
        for layer in self.layers:
            v = layer.naive(v, edges, src, dst)
        a_src, a_dst = src.index_select(0, active), dst.index_select(0, active)
        e_act = edges.index_select(1, active)
        hid = F.relu(self.head1(torch.cat([v.index_select(1, a_src), v.index_select(1, a_dst), e_act], dim=-1)))
        out = self.head2(hid)
        return out[..., 0], out[..., 1].clamp(LOG_STD_MIN, LOG_STD_MAX)

    def planned(self, nodes: torch.Tensor, edges: torch.Tensor, plan: GraphPlan) -> tuple[torch.Tensor, torch.Tensor]:
        """The fast path with a precomputed :class:`GraphPlan` (training reuses one per morphology)."""
        e_sorted = edges.index_select(1, plan.order)
        v = nodes
        for layer in self.layers:
            v = layer.fast(v, e_sorted, plan, self.fused)
        w_src, w_dst, w_e = self.head1.weight.split([self.hidden, self.hidden, edges.shape[-1]], dim=1)
        hid = F.relu(
            F.linear(v.index_select(1, plan.head_src), w_src, self.head1.bias)
            + F.linear(v.index_select(1, plan.head_dst), w_dst)
            + F.linear(edges.index_select(1, plan.head_edges), w_e)
        )
        out = self.head2(hid)
        return out[..., 0], out[..., 1].clamp(LOG_STD_MIN, LOG_STD_MAX)


class MLPActor(nn.Module):
    """M-SAC's actor: an MLP on the flat observation (2 x 128, ReLU) -> (mu, log sigma)."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int = 128) -> None:
        super().__init__()
        self.net = nn.Sequential(
            nn.Linear(obs_dim, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, 2 * act_dim)
        )
        self.act_dim = act_dim

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        out = self.net(obs)
        return out[..., : self.act_dim], out[..., self.act_dim :].clamp(LOG_STD_MIN, LOG_STD_MAX)


class TwinCritic(nn.Module):
    """Two Q MLPs (2 x 128, ReLU) on [state, action], evaluated as one batched matmul chain."""

    def __init__(self, obs_dim: int, act_dim: int, hidden: int = 128, n: int = 2) -> None:
        super().__init__()
        sizes = [obs_dim + act_dim, hidden, hidden, 1]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for fan_in, fan_out in itertools.pairwise(sizes):
            layers = [nn.Linear(fan_in, fan_out) for _ in range(n)]  # torch's default init, per head
            self.weights.append(nn.Parameter(torch.stack([lin.weight.T.detach() for lin in layers])))
            self.biases.append(nn.Parameter(torch.stack([lin.bias.detach().unsqueeze(0) for lin in layers])))
        self.n = n

    def forward(self, obs: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Q values [n, B]."""
        x = torch.cat([obs, action], dim=-1).unsqueeze(0).expand(self.n, -1, -1)
        last = len(self.weights) - 1
        for k, (w, b) in enumerate(zip(self.weights, self.biases, strict=True)):
            x = torch.baddbmm(b, x, w)
            if k < last:
                x = F.relu(x)
        return x.squeeze(-1)
