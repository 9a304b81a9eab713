"""Graph batching: turn the env's flat observations into the graph actor's node and edge tensors.

The replay buffer stores flat observations only (positions rel. centroid, velocities, task vector):
everything the graph observation holds follows from them, edge distances included, so one buffer
serves the graph actor and the flat critic. The result equals the env's ``graph`` observation.
"""

from __future__ import annotations

import torch
from torch import nn

from tensegrity_bench.envs.tasks import TASK_DIM


class GraphFeaturizer(nn.Module):
    """Flat observations [B, 6V + 2] -> (nodes [B, V, 8], edges [B, E, 4]) for one morphology's graph."""

    edge_index: torch.Tensor
    onehot: torch.Tensor

    def __init__(self, edge_index: torch.Tensor, edge_type: torch.Tensor, n_types: int = 3) -> None:
        super().__init__()
        self.register_buffer("edge_index", edge_index.long())
        self.register_buffer("onehot", torch.eye(n_types)[edge_type.long()])
        self.n_nodes = int(edge_index.max()) + 1

    def forward(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        batch, v = obs.shape[0], self.n_nodes
        pos = obs[:, : 3 * v].reshape(batch, v, 3)
        vel = obs[:, 3 * v : 6 * v].reshape(batch, v, 3)
        task = obs[:, 6 * v : 6 * v + TASK_DIM].unsqueeze(1).expand(batch, v, TASK_DIM)
        nodes = torch.cat([pos, vel, task], dim=-1)
        diff = pos.index_select(1, self.edge_index[1]) - pos.index_select(1, self.edge_index[0])
        dist = torch.linalg.vector_norm(diff, dim=-1, keepdim=True)
        edges = torch.cat([dist, self.onehot.unsqueeze(0).expand(batch, -1, -1)], dim=-1)
        return nodes, edges
