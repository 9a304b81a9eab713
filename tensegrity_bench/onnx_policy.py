"""ONNX policy files: the same policy as a TorchScript file, in the format JAX, TensorFlow and PyTorch export.

An ONNX policy file holds the model with the ``tbench.json`` record of :mod:`tensegrity_bench.policy`
in its ``metadata_props`` under the key ``tbench``; its inputs are named after the observation
(``obs`` for flat policies; ``nodes``, ``edges``, ``edge_index`` (int64), ``active_edges`` (int64)
for graph policies, with dynamic node, edge and actuator counts so one file runs on any N) and its
output ``action``. ONNX Runtime runs it. Any ONNX file with those names and that metadata is scored
like a native one, e.g. ``torch.onnx.export(my_module, ..., input_names=["obs"], output_names=
["action"])`` followed by ``onnx`` adding the record (see the README).

Exports are checked before they are written: ONNX Runtime's actions must equal the module's on
sample observations (for graph policies on two bar counts), else nothing is written.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import warnings
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tensegrity_bench.atomic import atomic_path

META_KEY = "tbench"
INPUTS = {"flat": ("obs",), "graph": ("nodes", "edges", "edge_index", "active_edges")}
OUTPUT = "action"
TOLERANCE = 1e-4  # |ONNX Runtime - torch| on an action in [-1, 1]


class OnnxPolicyError(ValueError):
    """An ONNX file that cannot be used as a policy, or an export that does not match (one line)."""


def sample_inputs(obs_mode: str, bars: int, batch: int = 3, seed: int = 0) -> dict[str, np.ndarray]:
    """Observations of ``bars``'s env (random states around its rest pose) as the policy's named inputs."""
    from tensegrity_bench.envs import make

    env = make("tracking", bars=bars, obs_mode=obs_mode)
    rng = np.random.default_rng(seed)
    obs = [env.reset(seed=int(rng.integers(1 << 30)))[0] for _ in range(batch)]
    env.close()
    if obs_mode == "flat":
        return {"obs": np.stack(obs).astype(np.float32)}
    base: Any = env.unwrapped
    return {
        "nodes": np.stack([o["nodes"] for o in obs]).astype(np.float32),
        "edges": np.stack([o["edges"] for o in obs]).astype(np.float32),
        "edge_index": np.asarray(base.edge_index, dtype=np.int64),
        "active_edges": np.asarray(base.active_edges, dtype=np.int64),
    }


def export_onnx(module: torch.nn.Module, path: str | os.PathLike[str], meta: Any) -> Path:
    """Write ``module`` (a policy-file module, see :mod:`tensegrity_bench.policy`) as an ONNX policy file.

    Graph modules go through ``torch.export`` (dynamic batch, node, edge and actuator counts); flat
    ones through the TorchScript-based exporter (dynamic batch), which also takes TorchScript modules.
    """
    import onnx

    names = INPUTS[meta.obs_mode]
    example = sample_inputs(meta.obs_mode, meta.bars, batch=2)
    args = tuple(torch.as_tensor(example[n]) for n in names)
    out = Path(path)
    quiet = contextlib.redirect_stdout(io.StringIO())  # the exporter prints its progress
    with atomic_path(out, suffix=".onnx") as tmp, quiet, warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the exporters' deprecation and tracer notes, not the user's
        if meta.obs_mode == "graph":
            batch, nodes, edges, acts = (torch.export.Dim(n) for n in ("batch", "nodes", "edges", "actuators"))
            shapes = ({0: batch, 1: nodes}, {0: batch, 1: edges}, {1: edges}, {0: acts})
            torch.onnx.export(
                module.eval(), args, str(tmp), input_names=list(names), output_names=[OUTPUT],
                dynamic_shapes=shapes, dynamo=True, verbose=False,
            )  # fmt: skip
        else:
            axes = {"obs": {0: "batch"}, OUTPUT: {0: "batch"}}
            torch.onnx.export(
                module.eval(), args, str(tmp), input_names=["obs"], output_names=[OUTPUT], dynamic_axes=axes,
                dynamo=False,
            )  # fmt: skip
        model = onnx.load(str(tmp))
        del model.metadata_props[:]
        entry = model.metadata_props.add()
        entry.key, entry.value = META_KEY, json.dumps(asdict(meta), sort_keys=True)
        onnx.save(model, str(tmp))
        check_export(module, tmp, meta)
    return out


def from_policy_file(policy: Any, out: str | os.PathLike[str]) -> Path:
    """The ONNX file of a loaded TorchScript policy file (:class:`tensegrity_bench.policy.Policy`).

    Flat modules export as they are. A graph module is rebuilt from its parameters where it is a
    G-SAC file (the TorchScript-based exporter fixes a scripted graph module's node count); another
    graph module must be exported from its own PyTorch code (``torch.onnx.export(..., dynamo=True)``).
    """
    meta = policy.meta
    module = policy.module
    if meta.obs_mode == "graph":
        module = _rebuilt_graph_module(policy)
    return export_onnx(module, out, meta)


def _rebuilt_graph_module(policy: Any) -> torch.nn.Module:
    from tensegrity_bench.baselines.networks import GraphActor, message_layers
    from tensegrity_bench.baselines.sac import ExportedGraphPolicy

    state = policy.module.state_dict()
    layers = message_layers(state)
    if not policy.meta.algo.startswith("g-sac") or not layers or "head1.weight" not in state:
        raise OnnxPolicyError(
            f"{policy.path.name} is a graph policy but not a G-SAC file: export it from its PyTorch module with "
            "torch.onnx.export(..., dynamo=True) and the input names of tensegrity_bench.onnx_policy"
        )
    module = ExportedGraphPolicy(GraphActor(layers, int(state["head1.weight"].shape[0])))
    module.load_state_dict(state)
    return module


def check_export(module: Any, onnx_path: Path, meta: Any) -> None:
    """ONNX Runtime's actions equal ``module``'s on sample observations (graph: at N and N + 2 bars)."""
    runner = OnnxRunner(onnx_path)
    for bars in (meta.bars, meta.bars + 2) if meta.obs_mode == "graph" else (meta.bars,):
        feeds = sample_inputs(meta.obs_mode, bars)
        with torch.no_grad():
            want = module(*(torch.as_tensor(feeds[n]) for n in INPUTS[meta.obs_mode])).numpy()
        got = runner(feeds)
        if got.shape != want.shape or not np.allclose(got, want, atol=TOLERANCE, rtol=0.0):
            gap = np.abs(got - want).max() if got.shape == want.shape else f"shape {got.shape} vs {want.shape}"
            raise OnnxPolicyError(f"the ONNX export disagrees with the module on {bars} bars ({gap}); nothing written")


class OnnxRunner:
    """An ONNX policy file in ONNX Runtime: ``runner(feeds) -> actions``; ``meta_json`` its tbench record."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        import onnxruntime as ort

        self.path = Path(path)
        options = ort.SessionOptions()
        options.log_severity_level = 3  # errors only: no warnings on stderr per file
        options.intra_op_num_threads = 1  # one observation or a small batch: threads cost more than they give
        try:
            self.session = ort.InferenceSession(str(self.path), options, providers=["CPUExecutionProvider"])
        except Exception:  # onnxruntime raises its own Fail / InvalidGraph with multi-line messages
            raise OnnxPolicyError(f"{self.path} is not a readable ONNX model") from None
        self.meta_json = self.session.get_modelmeta().custom_metadata_map.get(META_KEY, "")
        self.inputs = [i.name for i in self.session.get_inputs()]
        self.outputs = [o.name for o in self.session.get_outputs()]

    def check_names(self, obs_mode: str) -> None:
        """The file's inputs and output are the ones its obs_mode documents."""
        want = list(INPUTS[obs_mode])
        if sorted(self.inputs) != sorted(want) or OUTPUT not in self.outputs:
            raise OnnxPolicyError(
                f"{self.path.name}: a {obs_mode} ONNX policy needs inputs {', '.join(want)} and output {OUTPUT!r}, "
                f"it has inputs {', '.join(self.inputs)} and outputs {', '.join(self.outputs)}"
            )

    def __call__(self, feeds: dict[str, np.ndarray]) -> np.ndarray:
        return np.asarray(self.session.run([OUTPUT], {n: feeds[n] for n in self.inputs})[0])
