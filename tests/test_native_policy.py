"""The native runtime (tensegrity_bench.native_policy) against the TorchScript file it reads."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from tensegrity_bench.baselines.networks import GraphActor, MLPActor
from tensegrity_bench.baselines.sac import ExportedFlatPolicy, ExportedGraphPolicy
from tensegrity_bench.evaluation.runner import _stack
from tensegrity_bench.policy import Policy, PolicyError, PolicyMeta, save_policy


def _observations(env: gym.Env, count: int) -> list:
    """``count`` observations along a random-action rollout (moving caps, not only rest poses)."""
    rng = np.random.default_rng(0)
    obs, _ = env.reset(seed=1)
    out = []
    for _ in range(count):
        out.append(obs)
        for _ in range(int(rng.integers(1, 8))):
            obs, *_ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
    return out


@pytest.mark.parametrize(("layers", "hidden"), [(1, 32), (2, 128), (3, 64)])
def test_native_graph_policy_equals_its_torchscript_file_on_every_prism(
    tmp_path: Path, layers: int, hidden: int
) -> None:
    """G-SAC files of any depth and width, on 3, 4 and 5 bars, batched and one by one: the
    TorchScript file's actions to float rounding."""
    torch.manual_seed(layers)
    module = ExportedGraphPolicy(GraphActor(layers, hidden))
    path = save_policy(module, tmp_path / "g.pt", PolicyMeta("graph", "tracking", 3, f"g-sac-{layers}", "g"))
    reference, native = Policy(path), Policy(path, native=True)
    assert (reference.runtime, native.runtime) == ("torchscript", "native")
    for bars in (3, 4, 5):
        env = gym.make("tbench/Tracking-v1", bars=bars, obs_mode="graph")
        reference.bind(env)
        native.bind(env)
        observations = _observations(env, 6)
        batch = _stack(observations)
        want, got = reference.act(batch), native.act(batch)
        assert got.shape == want.shape == (6, bars * 2) and np.abs(got - want).max() < 1e-5
        assert np.abs(native.act_one(observations[2]) - want[2]).max() < 1e-5
        env.close()


def test_native_flat_policy_equals_its_torchscript_file(tmp_path: Path) -> None:
    torch.manual_seed(0)
    path = save_policy(
        ExportedFlatPolicy(MLPActor(38, 6)), tmp_path / "m.pt", PolicyMeta("flat", "tracking", 3, "m-sac", "m")
    )
    reference, native = Policy(path), Policy(path, native=True)
    env = gym.make("tbench/Tracking-v1", bars=3)
    reference.bind(env)
    native.bind(env)
    batch = _stack(_observations(env, 5))
    want, got = reference.act(batch), native.act(batch)
    assert got.shape == (5, 6) and np.abs(got - want).max() < 1e-5


def test_native_runtime_refuses_what_it_cannot_run(tmp_path: Path) -> None:
    flat = save_policy(torch.nn.Sequential(torch.nn.Linear(38, 6), torch.nn.Tanh()), tmp_path / "sb3.pt",
                       PolicyMeta("flat", "tracking", 3, "sac", "sb3"))  # fmt: skip
    with pytest.raises(PolicyError, match="runs G-SAC and M-SAC files, not a flat 'sac' one"):
        Policy(flat, native=True)
    impostor = save_policy(torch.nn.Sequential(torch.nn.Linear(38, 6)), tmp_path / "g.pt",
                           PolicyMeta("flat", "tracking", 3, "m-sac", "m"))  # fmt: skip
    with pytest.raises(
        PolicyError, match=r"g\.pt lacks parameter net\.4\.bias: not a m-sac file as tbench train writes it"
    ):
        Policy(impostor, native=True)
    onnx = tmp_path / "p.onnx"
    onnx.write_bytes(b"")
    with pytest.raises(PolicyError, match="reads TorchScript policy files, not ONNX"):
        Policy(onnx, native=True)


def test_eval_in_the_native_runtime_records_it_and_reproduces_bit_for_bit(tmp_path: Path) -> None:
    """``tbench eval --native``'s path: worker processes act natively too, the results say so, and
    ``reproduce`` replays them in the same runtime (the same bits on this machine); the two
    runtimes in one evaluation are refused."""
    from dataclasses import replace

    from tensegrity_bench.evaluation.evaluate import evaluate
    from tensegrity_bench.evaluation.reproduce import reproduce
    from tensegrity_bench.evaluation.results import write_results
    from tensegrity_bench.evaluation.suites import get_suite, quick

    torch.manual_seed(0)
    path = save_policy(ExportedGraphPolicy(GraphActor(2, 32)), tmp_path / "g.pt",
                       PolicyMeta("graph", "tracking", 3, "g-sac-2", "g"))  # fmt: skip
    suite = quick(get_suite("nominal"))
    suite = replace(suite, cells=tuple(replace(c, episodes=2, steps=40) for c in suite.cells))
    native = Policy(path, native=True)
    results = evaluate(suite, {t: native for t in suite.tasks()}, workers=1)
    assert results.provenance["policy_runtime"] == "native"
    reference = evaluate(suite, {t: Policy(path) for t in suite.tasks()}, workers=0)
    assert reference.provenance["policy_runtime"] == "torchscript"
    assert all(  # the same function: the same episodes' metrics to a few float roundings
        abs(a.metrics[m].mean - b.metrics[m].mean) < 1e-3 * (1 + abs(b.metrics[m].mean))
        for a, b in zip(results.cells, reference.cells, strict=True)
        for m in b.metrics
    )
    out = tmp_path / "native.json"
    write_results(results, out)
    assert reproduce(out, workers=0).identical
    mixed = {t: native if t == "tracking" else Policy(path) for t in suite.tasks()}
    with pytest.raises(PolicyError, match="must share a runtime, got native, torchscript"):
        evaluate(suite, mixed, workers=0)
