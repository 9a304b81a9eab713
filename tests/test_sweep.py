"""`tbench sweep`: a tiny grid on the process pool and on a local Ray instance; resume and bad files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tensegrity_bench.sweep import SweepError, load_sweep

from .test_cli import run_cli

TINY = """
[sweep]
steps = 300
algos = ["m-sac"]
tasks = ["tracking", "turn-ccw", "turn-cw"]
bars = [3]
seeds = [0]
suites = ["nominal"]
quick = true
"""


def test_local_sweep_trains_evaluates_and_skips_on_rerun(tmp_path: Path, monkeypatch, capsys) -> None:
    file = tmp_path / "tiny.toml"
    file.write_text(TINY)
    assert run_cli(["sweep", str(file), "--threads", "1"], monkeypatch) == 0
    out = capsys.readouterr().out
    assert out.count("trained") == 3 and "wrote   nominal-m-sac-3bar-s0-quick.json" in out
    results = json.loads((tmp_path / "results" / "nominal-m-sac-3bar-s0-quick.json").read_text())
    assert set(results["primitives"]) == {"tracking", "turn-ccw", "turn-cw"}
    assert run_cli(["sweep", str(file), "--threads", "1"], monkeypatch) == 0
    assert capsys.readouterr().out.count("done") == 4


def test_half_finished_runs_resume(tmp_path: Path, monkeypatch, capsys) -> None:
    from tensegrity_bench.sweep import run_train

    file = tmp_path / "tiny.toml"
    file.write_text(TINY.replace('suites = ["nominal"]', "suites = []"))
    job = load_sweep(file).train[0]
    assert run_train(job, threads=1).startswith("trained")
    (job.run / "policy.pt").unlink()  # as if killed after its last checkpoint
    assert run_train(job, threads=1).startswith("resumed")
    assert (job.run / "policy.pt").is_file()


def test_ray_backend_runs_a_tiny_sweep(tmp_path: Path, monkeypatch, capsys) -> None:
    pytest.importorskip("ray")
    file = tmp_path / "tiny.toml"
    file.write_text(
        TINY.replace('tasks = ["tracking", "turn-ccw", "turn-cw"]', 'tasks = ["tracking"]').replace(
            'suites = ["nominal"]', "suites = []"
        )
    )
    assert run_cli(["sweep", str(file), "--backend", "ray", "--threads", "1"], monkeypatch) == 0
    assert "trained m-sac-tracking-3bar-s0" in capsys.readouterr().out
    assert (tmp_path / "runs" / "m-sac-tracking-3bar-s0" / "policy.pt").is_file()


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ('algos = ["m-sac"]', 'algos = ["dqn"]', "sweep.algos has 'dqn'"),
        ("steps = 300", "steps = 0", "sweep.steps must be"),
        ('suites = ["nominal"]', 'suites = ["hard"]', "sweep.suites has 'hard'"),
        ('tasks = ["tracking", "turn-ccw", "turn-cw"]', 'tasks = ["tracking"]', "suite 'nominal' needs"),
        ("quick = true", 'quick = true\nmatmul = "mkl"', "sweep.matmul: expected one of blas, onednn, got 'mkl'"),
    ],
)
def test_bad_sweep_files(tmp_path: Path, old: str, new: str, needle: str, monkeypatch, capsys) -> None:
    file = tmp_path / "bad.toml"
    file.write_text(TINY.replace(old, new))
    with pytest.raises(SweepError):
        load_sweep(file)
    assert run_cli(["sweep", str(file)], monkeypatch) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1
    assert not (tmp_path / "runs").exists()


def test_reference_sweep_file_is_valid() -> None:
    sweep = load_sweep(Path(__file__).resolve().parents[1] / "baselines" / "v0" / "sweep_reference.toml")
    assert len(sweep.train) == 4 * 3 * 3 and len(sweep.evals) == 4 * 3 * 3 + 3  # cross-morphology for g-sac only
    assert {job.version for job in sweep.train} == {0}
    assert sweep.evals[0].out.name == "nominal-m-sac-3bar-s0.json"  # the file names of results/v0/


def test_a_sweep_refuses_suites_of_another_task_version(tmp_path: Path) -> None:
    path = tmp_path / "sweep.toml"
    grid = 'steps = 10\nalgos = ["m-sac"]\ntasks = ["tracking", "turn-ccw", "turn-cw"]\nbars = [3]\nseeds = [0]\n'
    path.write_text(f'[sweep]\n{grid}suites = ["nominal-v0"]\n')
    with pytest.raises(SweepError, match=r"other task versions than sweep\.version 1"):
        load_sweep(path)
    path.write_text(f'[sweep]\n{grid}version = 0\nsuites = ["nominal-v0"]\n')
    assert load_sweep(path).train[0].version == 0


def test_a_sweep_trains_its_sac_jobs_on_its_products_and_keeps_a_run_s_own(tmp_path: Path, monkeypatch) -> None:
    """sweep.matmul reaches each SAC job's config.json; a killed run resumes only on the products it started with."""
    from tensegrity_bench.baselines import matmul
    from tensegrity_bench.sweep import run_train

    file = tmp_path / "tiny.toml"
    file.write_text(TINY.replace('suites = ["nominal"]', "suites = []") + 'matmul = "onednn"\n')
    with monkeypatch.context() as patch:  # a CPU where oneDNN does not run them: refused at load
        patch.setattr(matmul, "_routed", lambda: False)
        with pytest.raises(SweepError, match=r"^sweep\.matmul: torch sends fp32 products to oneDNN on AVX-512"):
            load_sweep(file)
    try:
        matmul.check("onednn", "cpu")
    except ValueError as err:
        pytest.skip(f"oneDNN's fp32 products do not run here: {err}")
    job = load_sweep(file).train[0]
    assert job.matmul == "onednn" and run_train(job, threads=1).startswith("trained")
    assert json.loads((job.run / "config.json").read_text())["matmul"] == "onednn"
    (job.run / "policy.pt").unlink()  # as if killed after its last checkpoint
    other = file.with_name("blas.toml")  # the same grid and runs folder, on the BLAS
    other.write_text(file.read_text().replace('matmul = "onednn"', 'matmul = "blas"'))
    blas = load_sweep(other).train[0]
    with pytest.raises(SweepError, match="trained on matmul 'onednn', the sweep file says 'blas'"):
        run_train(blas, threads=1)
    assert run_train(job, threads=1).startswith("resumed")
