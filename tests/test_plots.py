"""`tbench plot`: every figure from real runs and results files, and clear errors on wrong inputs."""

from __future__ import annotations

import inspect
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from tensegrity_bench.cli.plot import curves
from tensegrity_bench.evaluation.results import CellResult, PolicyRecord, Results, Summary
from tensegrity_bench.plots import REFERENCE_COLORS, SMOOTH, _curve, line_looks, palette, seed_band, seed_summary

from .test_cli import run_cli
from .test_eval import EdgePolicy, write

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "baselines" / "v0" / "policies" / "nominal-commands.pt"


def _png(path: Path) -> bool:
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_one_algo_keeps_its_colour_across_budgets() -> None:
    """Lines of one algo at two budgets share its colour and differ in style; other tasks start afresh."""
    looks = line_looks(
        [
            ("tracking", "g-sac-2 v1 1500k", "g-sac-2"),
            ("tracking", "m-sac v1 1500k", "m-sac"),
            ("tracking", "g-sac-2 v1 300k", "g-sac-2"),
            ("turn-cw", "g-sac-2", "g-sac-2"),
            ("tracking", "my-algo", "my-algo"),
        ]
    )
    assert looks[("tracking", "g-sac-2 v1 1500k")] == {"color": REFERENCE_COLORS["g-sac-2"], "linestyle": "-"}
    assert looks[("tracking", "g-sac-2 v1 300k")] == {"color": REFERENCE_COLORS["g-sac-2"], "linestyle": "--"}
    assert looks[("tracking", "m-sac v1 1500k")] == {"color": REFERENCE_COLORS["m-sac"], "linestyle": "-"}
    assert looks[("turn-cw", "g-sac-2")]["linestyle"] == "-"
    assert looks[("tracking", "my-algo")]["color"] not in REFERENCE_COLORS.values()


def test_smoothing_window(tmp_path: Path) -> None:
    """A curve is the trailing mean over ``smooth`` episodes, at the step of the episode that completes it."""
    (tmp_path / "config.json").write_text(json.dumps({"algo": "m-sac", "task": "tracking", "seed": 0, "steps": 100}))
    rows = [f"{5 * k},{0.5 * k},{k},5,,,,," for k in range(1, 21)]
    eval_row = "50,25.0,,,3.0,,,,"  # evaluation rows have no episodic return: left out
    header = "step,wall_time_s,episodic_return,episode_length,eval_return,sps,loss_q,loss_pi,alpha"
    (tmp_path / "curve.csv").write_text("\n".join([header, *rows[:9], eval_row, *rows[9:]]) + "\n")
    _, steps, wall, ret = _curve(tmp_path, smooth=5)
    np.testing.assert_allclose(ret, np.arange(3, 19))  # mean of k-4 ... k
    np.testing.assert_allclose(steps, 5 * np.arange(5, 21))
    np.testing.assert_allclose(wall, 0.5 * np.arange(5, 21))
    _, _, _, raw = _curve(tmp_path, smooth=1)
    np.testing.assert_allclose(raw, np.arange(1, 21))
    _, _, _, few = _curve(tmp_path, smooth=50)  # fewer episodes than the window: the raw returns
    np.testing.assert_allclose(few, np.arange(1, 21))
    assert inspect.signature(curves).parameters["smooth"].default == SMOOTH  # the CLI's default is the library's


def test_every_figure(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    run = tmp_path / "run"
    assert (
        run_cli(["train", "--algo", "m-sac", "--steps", "1000", "--out", str(run), "--threads", "1"], monkeypatch) == 0
    )
    assert run_cli(["plot", "curves", str(run), "--out", str(tmp_path / "c.png")], monkeypatch) == 0
    assert _png(tmp_path / "c.png")
    capsys.readouterr()
    assert run_cli(["plot", "curves", str(run), "--smooth", "0", "--out", str(tmp_path / "bad.png")], monkeypatch) == 2
    assert "--smooth must be a whole number of episodes >= 1, got 0" in capsys.readouterr().err
    seed1 = tmp_path / "seed1"  # a second seed of the same algo: drawn as a mean with a band
    shutil.copytree(run, seed1)
    config = json.loads((seed1 / "config.json").read_text())
    (seed1 / "config.json").write_text(json.dumps({**config, "seed": 1}))
    assert run_cli(["plot", "curves", str(run), str(seed1), "--out", str(tmp_path / "c2.png")], monkeypatch) == 0
    assert _png(tmp_path / "c2.png")
    capsys.readouterr()
    assert run_cli(["plot", "curves", str(run), str(seed1), "--out", str(tmp_path / "c2.png")], monkeypatch) == 2
    assert "exists (figures are never replaced silently)" in capsys.readouterr().err
    twin = tmp_path / "twin"  # the same seed again is not a second seed
    shutil.copytree(run, twin)
    assert run_cli(["plot", "curves", str(run), str(twin), "--out", str(tmp_path / "bad.png")], monkeypatch) == 2
    assert "are both seed 0 of m-sac" in capsys.readouterr().err
    (twin / "config.json").write_text(json.dumps({**config, "steps": 300_000}))  # a probe at another budget
    assert run_cli(["plot", "curves", str(run), str(twin), "--out", str(tmp_path / "c3.png")], monkeypatch) == 0
    (twin / "config.json").write_text(json.dumps({**config, "compile": True}))  # the same seed, the compiled update
    assert run_cli(["plot", "curves", str(run), str(twin), "--out", str(tmp_path / "c4.png")], monkeypatch) == 0
    (twin / "config.json").write_text(json.dumps({**config, "matmul": "onednn"}))  # the same seed, other products
    assert run_cli(["plot", "curves", str(run), str(twin), "--out", str(tmp_path / "c5.png")], monkeypatch) == 0
    empty = tmp_path / "empty"  # a run killed before its first episode ended
    shutil.copytree(run, empty)
    header = (empty / "curve.csv").read_text().splitlines()[0]
    (empty / "curve.csv").write_text(header + "\n")
    capsys.readouterr()
    assert run_cli(["plot", "curves", str(empty), "--out", str(tmp_path / "bad.png")], monkeypatch) == 2
    assert "has no finished episode yet" in capsys.readouterr().err

    nominal = tmp_path / "nominal.json"
    assert (
        run_cli(
            ["eval", str(NOMINAL), "--suite", "nominal", "--quick", "--any-task", "--out", str(nominal)], monkeypatch
        )
        == 0
    )
    assert run_cli(["plot", "nominal", str(nominal), "--out", str(tmp_path / "n.png")], monkeypatch) == 0
    assert _png(tmp_path / "n.png")

    graph = write(tmp_path / "g.pt", EdgePolicy(), obs_mode="graph")
    cross = tmp_path / "cross.json"
    assert (
        run_cli(["eval", str(graph), "--suite", "cross-morphology", "--quick", "--out", str(cross)], monkeypatch) == 0
    )
    assert run_cli(["plot", "cross-morphology", str(cross), "--out", str(tmp_path / "x.png")], monkeypatch) == 0
    assert _png(tmp_path / "x.png")

    traj = tmp_path / "traj.json"
    args = ["eval", "--policy", f"tracking={graph}", "--policy", f"turn-ccw={graph}", "--policy", f"turn-cw={graph}"]
    assert run_cli([*args, "--suite", "trajectory", "--quick", "--out", str(traj)], monkeypatch) == 0
    assert run_cli(["plot", "trajectory", str(traj), "--out", str(tmp_path / "t.png")], monkeypatch) == 0
    assert _png(tmp_path / "t.png")

    robust = tmp_path / "rob.json"
    assert (
        run_cli(
            ["eval", str(NOMINAL), "--suite", "robustness", "--quick", "--any-task", "--out", str(robust)], monkeypatch
        )
        == 0
    )
    assert run_cli(["plot", "robustness", str(robust), str(robust), "--out", str(tmp_path / "r.png")], monkeypatch) == 0
    assert _png(tmp_path / "r.png")
    full = tmp_path / "full.json"  # a full-suite result beside a --quick one: not seeds of one bar
    full.write_text(json.dumps({**json.loads(robust.read_text()), "quick": False}))
    capsys.readouterr()
    args = ["plot", "robustness", str(robust), str(full), "--out", str(tmp_path / "bad.png")]
    assert run_cli(args, monkeypatch) == 2
    assert "is a --quick smoke test and the other inputs are full suites" in capsys.readouterr().err

    capsys.readouterr()
    assert run_cli(["plot", "robustness", str(nominal), "--out", str(tmp_path / "bad.png")], monkeypatch) == 2
    assert "needs the 'robustness' suite" in capsys.readouterr().err
    old = json.loads(robust.read_text())
    for cell in old["cells"]:
        cell["metrics"].pop("approach", None)
    (tmp_path / "old.json").write_text(json.dumps(old))
    assert (
        run_cli(["plot", "robustness", str(tmp_path / "old.json"), "--out", str(tmp_path / "bad.png")], monkeypatch)
        == 2
    )
    assert "no tracking metric 'approach'" in capsys.readouterr().err
    assert run_cli(["plot", "curves", str(tmp_path)], monkeypatch) == 2
    assert "is not a run directory" in capsys.readouterr().err
    assert not (tmp_path / "bad.png").exists()


def test_seed_band_on_known_curves() -> None:
    steps_a, steps_b = np.array([0.0, 100.0]), np.array([50.0, 150.0])
    a = (steps_a, np.array([0.0, 10.0]), np.array([0.0, 100.0]))  # return = step
    b = (steps_b, np.array([0.0, 20.0]), np.array([0.0, 50.0]))  # return = (step - 50) / 2
    band = seed_band([a, b], points=3)
    np.testing.assert_allclose(band["steps"], [50.0, 75.0, 100.0])  # only the range both cover
    np.testing.assert_allclose(band["high"], [50.0, 75.0, 100.0])
    np.testing.assert_allclose(band["low"], [0.0, 12.5, 25.0])
    np.testing.assert_allclose(band["mean"], [25.0, 43.75, 62.5])
    np.testing.assert_allclose(band["wall"], [2.5, 6.25, 10.0])  # mean of 5/0, 7.5/5, 10/10
    with pytest.raises(ValueError, match="share no range"):
        seed_band([(np.array([0.0, 1.0]),) * 3, (np.array([2.0, 3.0]),) * 3])


def _result(algo: str, sha: str, means: dict[str, float]) -> Results:
    cells = [
        CellResult(task, task, 3, "none", 1, 1, {"m": Summary(mean, mean - 1.0, mean + 2.0)})
        for task, mean in means.items()
    ]
    return Results("nominal", 2, PolicyRecord(f"{sha}.pt", sha, {"algo": algo}), cells)


def test_seed_summary_on_a_known_case() -> None:
    results = [
        _result("a", "s0", {"tracking": 1.0, "turn-ccw": 5.0}),
        _result("a", "s1", {"tracking": 3.0}),
        _result("a", "s0", {"tracking": 1.0}),  # the same policy in a second file counts once
        _result("b", "t0", {"tracking": 7.0}),
    ]
    results[1].primitives = {"tracking": PolicyRecord("", "s1"), "turn-ccw": PolicyRecord("", "s1-ccw")}
    summary = seed_summary(results, "m", lambda c: c.task)
    assert summary["a"]["tracking"] == (2.0, 1.0, 3.0, 2)  # mean of the seed means, their min and max
    assert summary["a"]["turn-ccw"] == (5.0, 4.0, 7.0, 1)  # one policy: its own interval over episodes
    assert summary["b"] == {"tracking": (7.0, 6.0, 9.0, 1)}
    assert seed_summary(results, "m", lambda c: None) == {}
    assert seed_summary(results, "other", lambda c: c.task) == {}


def test_palette_keeps_a_reference_algo_colour_in_every_figure() -> None:
    ablation = palette(["g-sac-1", "g-sac-2", "g-sac-3"])
    grid = palette(["ppo", "g-sac-2", "my-algo", "ppo", "other"])
    assert ablation["g-sac-2"] == grid["g-sac-2"] == REFERENCE_COLORS["g-sac-2"]
    assert list(grid) == ["ppo", "g-sac-2", "my-algo", "other"]  # each label once, in order
    spare = {grid["my-algo"], grid["other"]}
    assert len(spare) == 2 and not spare & set(REFERENCE_COLORS.values())
