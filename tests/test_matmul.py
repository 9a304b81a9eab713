"""Where the SAC update's fp32 products run (``tbench train --matmul``): torch's BLAS or oneDNN, in fp32."""

from __future__ import annotations

import json
import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

from tensegrity_bench.baselines import matmul
from tensegrity_bench.baselines.sac import SACAgent, SACConfig

from .test_baselines import _agent_state, _random_buffer
from .test_cli import run_cli

try:
    matmul.check("onednn", "cpu")
    ONEDNN, WHY = True, ""
except ValueError as err:
    ONEDNN, WHY = False, str(err)
needs_onednn = pytest.mark.skipif(not ONEDNN, reason=f"oneDNN's fp32 products do not run here: {WHY}")


def _products_log(capfd, backend: matmul.Matmul) -> str:
    """oneDNN's own log of one 64 x 64 product run with ``backend`` (its verbose mode writes to fd 1)."""
    a = torch.rand(64, 64)
    capfd.readouterr()
    with torch.backends.mkldnn.verbose(torch.backends.mkldnn.VERBOSE_ON), matmul.products(backend):
        a @ a
    return capfd.readouterr().out


@needs_onednn
def test_onednn_runs_the_products_in_fp32_and_blas_does_not_reach_it(capfd) -> None:
    log = _products_log(capfd, "onednn")
    executed = [line for line in log.splitlines() if line.startswith("onednn_verbose") and ",exec," in line]
    assert executed and all(",matmul," in line and "src:f32" in line and "dst:f32" in line for line in executed)
    assert ",exec," not in _products_log(capfd, "blas")
    assert matmul._probe_error() < 1e-5


def test_products_restore_the_setting_they_found() -> None:
    backend = torch.backends.mkldnn.matmul
    before = backend.fp32_precision
    with pytest.raises(RuntimeError, match="inside"), matmul.products("onednn"):
        assert backend.fp32_precision == "bf16"
        raise RuntimeError("inside")
    assert backend.fp32_precision == before


def _relative(a: torch.Tensor, b: torch.Tensor) -> float:
    return float((a - b).norm() / b.norm().clamp_min(1e-30))


@pytest.mark.parametrize(
    ("name", "device", "routed", "error", "needle"),
    [
        ("mkl", "cpu", True, 0.0, "expected one of blas, onednn, got 'mkl'"),
        ("onednn", "cuda", True, 0.0, "onednn runs the CPU's products, got device cuda"),
        ("onednn", "cpu", False, 0.0, "torch sends fp32 products to oneDNN on AVX-512 CPUs only"),
        ("onednn", "cpu", True, 2e-3, "oneDNN rounds fp32 products to bf16 on this CPU (relative error 2.0e-03"),
    ],
)
def test_check_refuses_what_would_not_run_in_fp32(monkeypatch, name, device, routed, error, needle) -> None:
    monkeypatch.setattr(matmul, "_routed", lambda: routed)
    monkeypatch.setattr(matmul, "_probe_error", lambda: error)
    with pytest.raises(ValueError, match="^" + re.escape(needle)):
        matmul.check(name, device)
    assert matmul.check("blas", device) == "blas"  # the default runs anywhere


def test_an_agent_refuses_products_that_would_not_run(monkeypatch) -> None:
    monkeypatch.setattr(matmul, "_routed", lambda: False)
    env = gym.make("tbench/Tracking-v1", bars=3)
    with pytest.raises(ValueError, match=r"^matmul: torch sends fp32 products to oneDNN on AVX-512 CPUs only"):
        SACAgent(SACConfig(algo="g-sac", matmul="onednn"), env)


@needs_onednn
@pytest.mark.parametrize("algo", ["g-sac", "m-sac"])
def test_onednn_updates_stay_close_to_the_blas_ones_and_repeat_bit_for_bit(algo: str) -> None:
    """From the same state and batches: after one update every tensor of the agent (parameters, Adam's moments)
    within float rounding's reach of the BLAS's, in norm (Adam's first step, lr sign(g), magnifies the last bits of
    gradients near 0 element-wise); after 20 still close, not equal (other kernels); a second oneDNN agent gives
    the same bits."""
    env = gym.make("tbench/Tracking-v1", bars=3)
    buffer = _random_buffer(terminal_share=0.1)
    agents = {}
    for name in ("blas", "onednn", "onednn again"):
        torch.manual_seed(0)
        agents[name] = SACAgent(SACConfig(algo=algo, threads=1), env)
    rng = np.random.default_rng(1)
    for k, batch in enumerate(buffer.sample(128, rng) for _ in range(20)):
        for name, agent in agents.items():
            torch.manual_seed(k)
            with matmul.products("blas" if name == "blas" else "onednn"):
                agent.update(batch)
        if k == 0:
            blas, fast = (_agent_state(agents[n]) for n in ("blas", "onednn"))
            assert all(_relative(a, b) < 1e-5 for a, b in zip(blas, fast, strict=True) if a.is_floating_point())
    blas, fast, again = (_agent_state(a) for a in agents.values())
    params = [[p.detach() for p in (*a.actor.parameters(), *a.critic.parameters())] for a in agents.values()]
    assert all(torch.allclose(a, b, rtol=0.0, atol=0.02) for a, b in zip(params[0], params[1], strict=True))
    assert not all(torch.equal(a, b) for a, b in zip(blas, fast, strict=True))  # oneDNN ran: other bits
    assert all(torch.equal(a, b) for a, b in zip(fast, again, strict=True))


@needs_onednn
def test_matmul_is_the_run_s_own(monkeypatch, capsys, tmp_path: Path) -> None:
    """config.json records --matmul; a resume keeps it and refuses another (another numerics)."""
    run = tmp_path / "run"
    start = ["train", "--steps", "300", "--out", str(run), "--threads", "1", "--matmul", "onednn"]
    assert run_cli(start, monkeypatch) == 0
    assert json.loads((run / "config.json").read_text())["matmul"] == "onednn"
    config = (run / "config.json").read_text()
    assert run_cli(["train", "--resume", str(run), "--steps", "400", "--matmul", "blas"], monkeypatch) == 2
    err = capsys.readouterr().err
    assert "--matmul blas with --resume" in err and "keeps the products it started with (onednn" in err
    assert err.count("\n") == 1 and (run / "config.json").read_text() == config
    monkeypatch.setattr(matmul, "_routed", lambda: False)  # carried to a CPU without AVX-512
    assert run_cli(["train", "--resume", str(run), "--steps", "400"], monkeypatch) == 2
    err = capsys.readouterr().err
    assert f"--resume {run}: its --matmul onednn: torch sends fp32 products to oneDNN on AVX-512 CPUs only" in err
    assert err.count("\n") == 1 and (run / "config.json").read_text() == config
    monkeypatch.undo()
    assert run_cli(["train", "--resume", str(run), "--steps", "400"], monkeypatch) == 0
    assert json.loads((run / "config.json").read_text())["matmul"] == "onednn"


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--matmul", "mkl"], "--matmul: expected one of blas, onednn, got 'mkl'"),
        (["--matmul", "onednn", "--algo", "ppo"], "--matmul: SAC's products (g-sac, m-sac) only, got ppo"),
    ],
)
def test_train_refuses_a_bad_matmul(args: list[str], needle: str, monkeypatch, capsys, tmp_path: Path) -> None:
    assert run_cli(["train", "--out", str(tmp_path / "r"), *args], monkeypatch) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and needle in err and err.count("\n") == 1
    assert not (tmp_path / "r").exists()


def test_a_run_without_matmul_in_its_config_resumes_on_the_blas(monkeypatch, tmp_path: Path) -> None:
    """config.json files from before --matmul lack it: their runs trained on the BLAS and go on there."""
    run = tmp_path / "run"
    start = ["train", "--algo", "m-sac", "--steps", "300", "--out", str(run), "--threads", "1"]
    assert run_cli(start, monkeypatch) == 0
    raw = json.loads((run / "config.json").read_text())
    assert raw.pop("matmul") == "blas"
    (run / "config.json").write_text(json.dumps(raw))
    assert run_cli(["train", "--resume", str(run), "--steps", "400"], monkeypatch) == 0
