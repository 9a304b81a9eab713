"""The robot's graph: end caps as nodes, every rod and cable as two directed edges.

The JSON also carries the full generator ``spec`` the model was built from, so a morphology file
pair (``prismN.xml`` + ``prismN.graph.json``) is self-describing: an env loads it without the
family TOML.

Edges come in member order (rods, passive cross cables, active rings), each member as (a -> b)
followed by (b -> a) with a < b. ``active_edges`` lists, in actuator order, the index of the
(a -> b) edge of each active cable: the edge the graph actor's head reads for that motor.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from tensegrity_bench.generator.formfind import (
    ACTIVE,
    ROD,
    FormFound,
    member_lengths,
    nominal_setpoints,
    passive_rest_lengths,
)
from tensegrity_bench.generator.spec import PrismSpec

GRAPH_FORMAT = 1  # bump when the JSON layout changes
EDGE_TYPES = (ROD, "passive", ACTIVE)  # one-hot order of edge types


def build_graph(spec: PrismSpec, form: FormFound) -> dict[str, Any]:
    """The graph as a JSON-ready dict (see module docstring for the edge order)."""
    rest = passive_rest_lengths(spec, form)
    lengths = member_lengths(spec, form)
    setpoint = dict(
        zip([idx for idx, m in enumerate(form.members) if m.kind == ACTIVE], nominal_setpoints(spec, form), strict=True)
    )
    nodes = [
        {
            "id": k,
            "rod": k // 2,
            "side": "left" if k % 2 == 0 else "right",
            "site": f"cap_{k}",
            "rest_position": [round(float(x), 6) for x in form.nodes[k]],
        }
        for k in range(2 * spec.bars)
    ]
    edges: list[dict[str, Any]] = []
    active_edges: list[int] = []
    for idx, m in enumerate(form.members):
        for src, dst in ((m.a, m.b), (m.b, m.a)):
            edge: dict[str, Any] = {
                "id": len(edges),
                "src": src,
                "dst": dst,
                "type": m.kind,
                "length": round(float(lengths[idx]), 6),
                "rest_length": round(float(setpoint.get(idx, rest[idx])), 6),
                "force": round(float(form.forces[idx]), 4),
            }
            if m.kind == ROD:
                edge["body"] = f"rod_{m.a // 2}"
            else:
                edge["tendon"] = m.cable_name
            if m.kind == ACTIVE:
                edge["actuator"] = m.motor_name
                if src == m.a:
                    active_edges.append(edge["id"])
            edges.append(edge)
    return {
        "format": GRAPH_FORMAT,
        "family": "prism",
        "bars": spec.bars,
        "spec": {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(spec).items()},
        "edge_types": list(EDGE_TYPES),
        "nodes": nodes,
        "edges": edges,
        "edge_index": [[e["src"] for e in edges], [e["dst"] for e in edges]],
        "active_edges": active_edges,
        "actuators": [edges[i]["actuator"] for i in active_edges],
    }


def edge_arrays(graph: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(edge_index [2, E] int64, edge type ids [E] int64, active edge ids [A] int64) of a graph dict."""
    index = np.asarray(graph["edge_index"], dtype=np.int64)
    types = np.asarray([EDGE_TYPES.index(e["type"]) for e in graph["edges"]], dtype=np.int64)
    return index, types, np.asarray(graph["active_edges"], dtype=np.int64)
