"""The observation contract of every tbench env, simulated or physical.

``flat``: float32 [caps - centroid (2N x 3, m), cap velocities (2N x 3, m/s), task vector (2)].
``graph``: Dict(``nodes`` [2N, 8] = cap position rel. centroid, velocity, task vector broadcast;
``edges`` [8N, 4] = cap-to-cap distance, one-hot edge type (rod, passive, active)).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from tensegrity_bench.envs.tasks import TASK_DIM
from tensegrity_bench.generator.graph import EDGE_TYPES

NODE_DIM = 6 + TASK_DIM
EDGE_DIM = 1 + len(EDGE_TYPES)


def observation_space(obs_mode: str, n_caps: int, n_edges: int) -> spaces.Space:
    """The observation space of ``obs_mode`` (see module docstring)."""
    if obs_mode == "flat":
        return spaces.Box(-np.inf, np.inf, shape=(6 * n_caps + TASK_DIM,), dtype=np.float32)
    return spaces.Dict(
        {
            "nodes": spaces.Box(-np.inf, np.inf, shape=(n_caps, NODE_DIM), dtype=np.float32),
            "edges": spaces.Box(-np.inf, np.inf, shape=(n_edges, EDGE_DIM), dtype=np.float32),
        }
    )


def observation_from_caps(
    obs_mode: str,
    caps: np.ndarray,
    velocities: np.ndarray,
    task: np.ndarray,
    edge_index: np.ndarray,
    edge_onehot: np.ndarray,
) -> Any:
    """The observation contract written once, from end caps (2N, 3), their velocities and the task vector.

    Perturbed envs (noisy caps) use it as is; the env's unperturbed fast path builds the same
    arrays in place, and a test holds it to this.
    """
    rel = caps - caps.mean(axis=0)
    if obs_mode == "flat":
        return np.concatenate([rel.ravel(), velocities.ravel(), task]).astype(np.float32)
    nodes = np.concatenate([rel, velocities, np.broadcast_to(task, (len(caps), TASK_DIM))], axis=1)
    distance = np.linalg.norm(caps[edge_index[1]] - caps[edge_index[0]], axis=1, keepdims=True)
    return {
        "nodes": nodes.astype(np.float32),
        "edges": np.concatenate([distance, edge_onehot], axis=1).astype(np.float32),
    }


def zero_observation(space: spaces.Space) -> Any:
    """All zeros in ``space`` (the observation after a failure)."""
    if isinstance(space, spaces.Dict):
        return {k: np.zeros(s.shape, dtype=np.float32) for k, s in space.spaces.items()}
    return np.zeros(space.shape, dtype=np.float32)
