"""`tbench eval`: any policy file in the documented format, every suite, clear errors, same seed -> same file."""

from __future__ import annotations

import json
import math
import threading
from dataclasses import replace
from pathlib import Path

import pytest
import torch

from tensegrity_bench.evaluation.suites import SUITES, get_suite, quick
from tensegrity_bench.policy import Policy, torchscript

from .test_cli import run_cli

ROOT = Path(__file__).resolve().parents[1]


class FlatPolicy(torch.nn.Module):
    """What a user writes in plain torch: obs [B, 38] -> actions [B, 6] in [-1, 1]."""

    def __init__(self, dim: int = 38, actions: int = 6, scale: float = 1.0) -> None:
        super().__init__()
        torch.manual_seed(0)
        self.net = torch.nn.Sequential(torch.nn.Linear(dim, 16), torch.nn.Tanh(), torch.nn.Linear(16, actions))
        self.scale = scale

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.scale * torch.tanh(self.net(obs))


class EdgePolicy(torch.nn.Module):
    """A minimal size-agnostic graph policy: one linear layer on (V_i, V_j, E_ij) of each active edge."""

    def __init__(self) -> None:
        super().__init__()
        torch.manual_seed(0)
        self.head = torch.nn.Linear(8 + 8 + 4, 1)

    def forward(self, nodes: torch.Tensor, edges: torch.Tensor, edge_index: torch.Tensor, active: torch.Tensor):
        src, dst = edge_index[0, active], edge_index[1, active]
        x = torch.cat([nodes[:, src], nodes[:, dst], edges[:, active]], dim=-1)
        return torch.tanh(self.head(x)).squeeze(-1)


def write(path: Path, module: torch.nn.Module, **meta) -> Path:
    record = {"format": 1, "obs_mode": "flat", "task": "any", "bars": 3, "algo": "test", "name": path.stem}
    record.update(meta)
    with torchscript():
        torch.jit.save(torch.jit.script(module), str(path), _extra_files={"tbench.json": json.dumps(record)})
    return path


def test_flat_policy_through_the_quick_robustness_suite(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    policy = write(tmp_path / "flat.pt", FlatPolicy())
    out = tmp_path / "results" / "rob.json"
    assert run_cli(["eval", str(policy), "--suite", "robustness", "--quick", "--out", str(out)], monkeypatch) == 0
    results = json.loads(out.read_text())
    assert results["suite"] == "robustness" and results["suite_version"] == 2 and results["quick"]
    assert results["policy"]["sha256"] == Policy(policy).sha256
    made = results["provenance"]  # which machine and libraries made it: bit-exact only on the same
    assert made["machine"]["cpu"] and made["python"] and made["packages"]["mujoco"] and made["packages"]["torch"]
    assert {c["perturbation"] for c in results["cells"]} == {
        "stiffness",
        "obs_noise",
        "slope",
        "dynamic_stiffness",
        "actuation_bias",
    }
    assert len(results["cells"]) == len(get_suite("robustness").cells)
    for cell in results["cells"]:
        assert cell["episodes"] == 2 and not cell["flagged"]
        for m in cell["metrics"].values():
            assert all(math.isfinite(m[k]) for k in ("mean", "ci_low", "ci_high"))
            assert m["ci_low"] <= m["mean"] <= m["ci_high"] + 1e-12


def test_graph_policy_runs_cross_morphology_and_trajectory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    policy = write(tmp_path / "graph.pt", EdgePolicy(), obs_mode="graph")
    out = tmp_path / "cross.json"
    assert run_cli(["eval", str(policy), "--suite", "cross-morphology", "--quick", "--out", str(out)], monkeypatch) == 0
    cells = json.loads(out.read_text())["cells"]
    assert [c["bars"] for c in cells] == [3, 4, 5]
    out = tmp_path / "traj.json"
    args = ["eval", "--policy", f"tracking={policy}", "--policy", f"turn-ccw={policy}", "--policy", f"turn-cw={policy}"]
    assert run_cli([*args, "--suite", "trajectory", "--quick", "--out", str(out)], monkeypatch) == 0
    results = json.loads(out.read_text())
    assert {c["task"] for c in results["cells"]} == {"infinity", "spiral", "flower"}
    assert set(results["primitives"]) == {"tracking", "turn-ccw", "turn-cw"}
    assert all("waypoints_reached" in c["metrics"] for c in results["cells"])


def test_same_seed_gives_the_same_results_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    policy = write(tmp_path / "flat.pt", FlatPolicy())
    texts = []
    for name in ("a.json", "b.json"):
        args = ["eval", str(policy), "--suite", "nominal", "--quick", "--seed", "3", "--out", str(tmp_path / name)]
        assert run_cli(args, monkeypatch) == 0
        record = json.loads((tmp_path / name).read_text())
        record.pop("created")
        record["policy"].pop("path")
        texts.append(json.dumps(record, sort_keys=True))
    assert texts[0] == texts[1]


def test_in_process_and_worker_runs_agree(tmp_path: Path) -> None:
    from tensegrity_bench.evaluation.evaluate import evaluate

    policy = Policy(write(tmp_path / "flat.pt", FlatPolicy()))
    suite = quick(get_suite("nominal"))
    one = evaluate(suite, {t: policy for t in suite.tasks()}, seed=1, workers=0)
    two = evaluate(suite, {t: policy for t in suite.tasks()}, seed=1, workers=1)
    for a, b in zip(one.cells, two.cells, strict=True):
        assert a.per_episode == b.per_episode


def test_a_task_subset_plays_the_whole_suites_episodes_and_reproduce_replays_recorded_seeds(tmp_path: Path) -> None:
    from tensegrity_bench.evaluation.evaluate import evaluate
    from tensegrity_bench.evaluation.reproduce import reproduce
    from tensegrity_bench.evaluation.results import write_results

    policy = Policy(write(tmp_path / "flat.pt", FlatPolicy()))
    whole = quick(get_suite("nominal"))
    full = evaluate(whole, {t: policy for t in whole.tasks()}, seed=2, workers=0)
    turning = replace(whole, cells=tuple(c for c in whole.cells if c.task == "turn-cw"))  # the last cell alone
    subset = evaluate(turning, {"turn-cw": policy}, seed=2, workers=0)
    assert subset.cells[0].per_episode == full.cells[-1].per_episode  # same seeds, same episodes
    assert subset.cells[0].metrics == full.cells[-1].metrics  # and the same bootstrap interval
    old = full.cells[-1].per_episode  # a file whose seeds came from elsewhere (an older derivation) ...
    moved = replace(subset, cells=(replace(subset.cells[0], per_episode=list(reversed(old))),))
    path = tmp_path / "moved.json"
    write_results(moved, path)
    report = reproduce(path, workers=0)  # ... is re-run on its own recorded seeds, episode for episode
    assert (
        report.identical
        and [e["seed"] for e in report.new_results.cells[0].per_episode] == [e["seed"] for e in old][::-1]
    )


def test_results_do_not_depend_on_the_callers_torch_threads() -> None:
    """A multi-threaded policy call sums in another order: evaluation pins one thread, then restores."""
    from tensegrity_bench.evaluation.evaluate import evaluate

    policy = Policy(ROOT / "baselines" / "v0" / "runs" / "g-sac-2-tracking-3bar-s0" / "policy.pt")
    suite = quick(get_suite("cross-morphology"))
    before = torch.get_num_threads()
    per_thread_count = []
    try:
        for threads in (2, 1):
            torch.set_num_threads(threads)
            result = evaluate(suite, {"tracking": policy}, seed=3, workers=0)
            assert torch.get_num_threads() == threads
            per_thread_count.append([c.per_episode for c in result.cells])
    finally:
        torch.set_num_threads(before)
    assert per_thread_count[0] == per_thread_count[1]


def test_workers_fork_only_from_a_single_threaded_process(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from tensegrity_bench.evaluation import runner

    stop = threading.Event()
    other = threading.Thread(target=stop.wait)
    other.start()
    try:  # another thread could hold a lock the forked child would inherit, held forever
        assert runner.start_method() == "spawn"
    finally:
        stop.set()
        other.join()
    # `tbench eval` adds no thread of its own (its progress bar has no refresh thread) before the
    # workers start, so on Linux they fork when nothing else runs beside it
    threads_at_start = []
    real = runner.start_method
    monkeypatch.setattr(runner, "start_method", lambda: threads_at_start.append(threading.active_count()) or real())
    before = threading.active_count()
    path = str(write(tmp_path / "flat.pt", FlatPolicy()))
    args = ["eval", path, "--suite", "nominal", "--quick", "--workers", "1", "--out", str(tmp_path / "r.json")]
    assert run_cli(args, monkeypatch) == 0
    assert threads_at_start == [before]


def test_a_worker_that_dies_is_one_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from tensegrity_bench.evaluation import runner

    path = str(write(tmp_path / "flat.pt", FlatPolicy()))
    cell = quick(get_suite("nominal")).cells[0]
    jobs = [runner.CellJob(cell, [1, 2], "flat", {"tracking": path})]
    monkeypatch.setattr(runner, "_take", lambda claim, total: None)  # this process leaves every batch to the worker
    with runner.Runner(1) as run:
        run._remotes[0].proc.kill()
        run._remotes[0].proc.join()  # dead before the jobs are sent: the send fails, the wait notices
        with pytest.raises(RuntimeError, match=r"evaluation worker died \(exit code -9\)"):
            list(run.run_all(jobs))


def _err(args: list[str], monkeypatch, capsys) -> str:
    assert run_cli(["eval", *args], monkeypatch) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err
    return err


def test_bad_policy_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    out = tmp_path / "never.json"
    common = ["--quick", "--out", str(out)]
    assert "does not exist" in _err([str(tmp_path / "missing.pt"), *common], monkeypatch, capsys)
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a zip")
    assert "not a TorchScript file" in _err([str(junk), *common], monkeypatch, capsys)
    bare = tmp_path / "bare.pt"
    with torchscript():
        torch.jit.save(torch.jit.script(FlatPolicy()), str(bare))
    assert "no tbench.json" in _err([str(bare), *common], monkeypatch, capsys)
    bad = tmp_path / "bad.pt"
    with torchscript():
        torch.jit.save(torch.jit.script(FlatPolicy()), str(bad), _extra_files={"tbench.json": "{not json"})
    assert "not valid JSON" in _err([str(bad), *common], monkeypatch, capsys)
    wrong = write(tmp_path / "wrong.pt", FlatPolicy(), obs_mode="pixels")
    assert "obs_mode must be" in _err([str(wrong), *common], monkeypatch, capsys)
    flat = write(tmp_path / "flat.pt", FlatPolicy())
    assert "cannot act on 4 bars" in _err([str(flat), "--suite", "cross-morphology", *common], monkeypatch, capsys)
    shape = write(tmp_path / "shape.pt", FlatPolicy(actions=5))
    assert "shape" in _err([str(shape), *common], monkeypatch, capsys)
    loud = write(tmp_path / "loud.pt", FlatPolicy(scale=3.0))
    assert "outside [-1, 1]" in _err([str(loud), *common], monkeypatch, capsys)
    dim = write(tmp_path / "dim.pt", FlatPolicy(dim=40))
    assert "failed on the env's observation" in _err([str(dim), *common], monkeypatch, capsys)
    assert "unknown suite" in _err([str(flat), "--suite", "hard", *common], monkeypatch, capsys)
    assert "--policy takes TASK=FILE" in _err(["--policy", "dance=x.pt", *common], monkeypatch, capsys)
    assert not out.exists()


def test_a_policy_plays_its_own_tasks_cells_and_results_are_never_replaced(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    tracker = write(tmp_path / "policy.pt", FlatPolicy(), task="tracking", name="gsac2-run", version=1)
    out = tmp_path / "r.json"
    err = _err([str(tracker), "--quick", "--out", str(out)], monkeypatch, capsys)
    assert "trained on tracking but would play the suite's turn-ccw cells" in err and not out.exists()
    mapped = ["--policy", f"turn-ccw={tracker}", "--policy", f"turn-cw={tracker}"]  # the user said so
    for args in (["--task", "tracking"], ["--any-task"], mapped):
        assert run_cli(["eval", str(tracker), "--quick", "--out", str(out), "--overwrite", *args], monkeypatch) == 0
    monkeypatch.chdir(tmp_path)
    assert run_cli(["eval", str(tracker), "--quick", "--task", "tracking"], monkeypatch) == 0
    made = tmp_path / "results" / "nominal-gsac2-run-quick.json"  # named after the run, not the file stem
    before = made.read_bytes()
    capsys.readouterr()
    err = _err([str(tracker), "--quick", "--task", "tracking"], monkeypatch, capsys)
    assert "exists (results are never replaced silently)" in err and made.read_bytes() == before


class NaNPolicy(torch.nn.Module):
    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.full((obs.shape[0], 6), float("nan"))


def test_nan_actions_flag_the_episode_and_the_run_finishes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    policy = write(tmp_path / "nan.pt", NaNPolicy())
    out = tmp_path / "nan.json"
    assert run_cli(["eval", str(policy), "--suite", "nominal", "--quick", "--out", str(out)], monkeypatch) == 0
    cells = json.loads(out.read_text())["cells"]
    assert all(len(c["flagged"]) == c["episodes"] for c in cells)
    assert "non-finite action" in cells[0]["flagged"][0]["flags"][0]


def test_every_registered_suite_is_frozen_and_named() -> None:
    for name in SUITES:
        suite = get_suite(name)
        keys = [c.key for c in suite.cells]
        assert len(keys) == len(set(keys)), f"{name} has duplicate cells"
        assert suite.version >= 1
    assert len(get_suite("cross-morphology").cells) == 3
    assert all(c.episodes == 100 for c in get_suite("cross-morphology").cells)


def test_tracking_metrics_of_known_paths() -> None:
    import numpy as np

    from tensegrity_bench.evaluation.metrics import tracking_metrics

    start, target = np.zeros(2), np.array([2.0, 0.0])
    reached = tracking_metrics(np.array([[0.0, 0.0], [1.0, 0.5], [2.0, 0.0]]), start, target)
    assert reached["approach"] == 1.0 and reached["success"] == 1.0 and reached["progress"] == 2.0
    assert reached["lateral_deviation"] == pytest.approx(0.5 / 3)
    back = tracking_metrics(np.array([[0.0, 0.0], [-1.0, 0.0]]), start, target)
    assert back["approach"] == pytest.approx(-0.5) and back["success"] == 0.0 and back["progress"] == -1.0
    assert tracking_metrics(np.array([[0.0, 0.0], [2.0, 2.0]]), start, target)["approach"] == pytest.approx(0.0)


def test_eval_on_a_users_morphology_file_names_its_digest(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    models = tmp_path / "my_models"
    args = ["generate", "--bars", "5", "--set", "prestress=350", "--out", str(models), "--no-preview"]
    assert run_cli(args, monkeypatch) == 0
    policy = write(tmp_path / "edge.pt", EdgePolicy(), obs_mode="graph")
    out = tmp_path / "m.json"
    args = ["eval", str(policy), "--suite", "nominal", "--quick", "--morphology", str(models / "prism5.xml")]
    assert run_cli([*args, "--out", str(out)], monkeypatch) == 0
    from tensegrity_bench.generator.cache import load_morphology, load_morphology_file

    digest = load_morphology_file(models / "prism5.xml").digest
    assert digest != load_morphology(5).digest  # 350 N is not the family's 5-bar robot
    cells = json.loads(out.read_text())["cells"]
    assert all(
        c["bars"] == 5 and c["morphology"] == {"source": str(models / "prism5.xml"), "sha256": digest} for c in cells
    )
    bad = run_cli(
        ["eval", str(policy), "--suite", "cross-morphology", "--quick", "--morphology", str(models / "prism5.xml")],
        monkeypatch,
    )
    assert bad != 0 and not (tmp_path / "results").exists()


def test_reproduce_reruns_a_results_file_and_refuses_another_policy(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys
) -> None:
    policy = write(tmp_path / "flat.pt", FlatPolicy())
    out = tmp_path / "r.json"
    args = ["eval", str(policy), "--suite", "nominal", "--task", "turn-ccw", "--quick", "--out", str(out)]
    assert run_cli(args, monkeypatch) == 0
    from tensegrity_bench.evaluation.reproduce import reproduce

    report = reproduce(out, workers=0)
    assert report.same_machine and report.identical and all(c.inside for c in report.checks)
    assert {c.metric for c in report.checks} == {"yaw_rate_deg_s", "com_drift", "return"}
    report_path = tmp_path / "report.json"
    capsys.readouterr()
    monkeypatch.setenv("COLUMNS", "80")
    assert run_cli(["reproduce", str(out), "--workers", "0", "--out", str(report_path)], monkeypatch) == 0
    printed = capsys.readouterr().out
    summary = " ".join(printed.split())  # rich wraps the summary line at 80 columns
    assert "3 of 3 cell metrics inside" in summary and "(re-run on the same machine and library versions)" in summary
    written = json.loads(report_path.read_text())
    assert written["identical"] and written["same_machine"] and written["cpu_id_compared"]
    assert max(len(line) for line in printed.splitlines()) <= 80 and "Welch p" in printed
    write(tmp_path / "flat.pt", FlatPolicy(scale=0.5))  # the file the results name is not that policy any more
    assert run_cli(["reproduce", str(out)], monkeypatch) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and "SHA-256 differs" in err and err.count("\n") == 1


def test_runner_hooks_see_every_step_and_replace_the_planner(tmp_path: Path) -> None:
    """A per-step callback and a planner argument instead of patching the runner (Hooks)."""
    from tensegrity_bench.evaluation.episode import Hooks
    from tensegrity_bench.evaluation.evaluate import evaluate
    from tensegrity_bench.evaluation.suites import quick

    policy = Policy(write(tmp_path / "g.pt", EdgePolicy(), obs_mode="graph"))
    suite = quick(get_suite("trajectory"))
    seen: list[tuple[int, str]] = []

    def on_step(episode, primitive: str) -> None:
        seen.append((episode.steps, primitive))

    hooks = Hooks(on_step=on_step, planner=lambda com, yaw, waypoint, turning: "turn-ccw")
    results = evaluate(suite, dict.fromkeys(("tracking", "turn-ccw", "turn-cw"), policy), hooks=hooks)
    assert len(seen) == sum(e["steps"] for c in results.cells for e in c.per_episode)
    assert {p for _, p in seen} == {"turn-ccw"}  # the planner chose every step's primitive
    with pytest.raises(ValueError, match="hooks run in this process"):
        evaluate(suite, dict.fromkeys(("tracking", "turn-ccw", "turn-cw"), policy), workers=1, hooks=hooks)


def test_the_eval_table_fits_80_columns_with_a_summary_per_family() -> None:
    from rich.console import Console

    from tensegrity_bench.cli.evaluate import _print_table
    from tensegrity_bench.evaluation.results import read_results

    console = Console(width=80, record=True)
    _print_table(console, read_results(ROOT / "results" / "v0" / "robustness-g-sac-2-3bar-s0.json"))
    lines = console.export_text().splitlines()
    assert max(len(line) for line in lines) <= 80
    text = "\n".join(lines)
    sections = [line.strip() for line in lines if line.strip() and "  " not in line.strip()]
    assert {"stiffness", "obs_noise", "slope", "dynamic_stiffness", "actuation_bias"} <= set(sections)
    assert text.count("tracking: mean of") == 5 and "turn-cw 3b [0.4, 3.0]" in text
