"""The committed reference results (v0, and the v1 grid so far): complete, on their boards, from committed policies."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
RESULTS = sorted((ROOT / "results" / "v0").glob("*.json")) + sorted(
    p
    for p in (ROOT / "results").glob("*.json")
    if p.name != "physics_check.json"  # the v1 probes' results
)


def _script(*args: str, tbench: str = "false") -> subprocess.CompletedProcess[str]:
    """Run a baselines/ script with ``tbench`` replaced by a command: by default one that fails if
    called, so nothing may be left to evaluate. The scripts start a Python per results file they
    check: ~10 s for snapshot_results.sh on 58 runs on a 2-core Zen 2 beside two training lanes,
    over 60 s when the test run itself is niced below them, hence the generous timeout."""
    env = {**os.environ, "TBENCH": tbench}
    return subprocess.run(["bash", *args], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)


@pytest.mark.parametrize(
    ("version", "args"),
    [
        *[("v0", [algo, str(seed)]) for algo in ("g-sac-2", "m-sac", "td3", "ppo") for seed in range(3)],
        *[("v0", [algo, str(seed), "cross-morphology"]) for algo in ("g-sac-1", "g-sac-3") for seed in range(3)],
        # v1: the grid's landed seeds so far
        *[("v1", [algo, str(seed)]) for algo in ("m-sac", "td3", "ppo") for seed in range(3)],
        *[("v1", ["m-sac", str(seed)]) for seed in (3, 4)],  # M-SAC's seeds 3-4: the central comparison's five
        *[("v1", ["g-sac-2", str(seed)]) for seed in (3, 4)],  # G-SAC-2's seeds 3-4: the five
        *[("v1", ["m-sac", str(seed), "trajectory", "robustness"]) for seed in range(3)],
        *[("v1", [algo, str(seed), "trajectory"]) for algo in ("td3", "ppo") for seed in range(3)],
        *[
            ("v1", ["g-sac-2", str(seed), "nominal", "trajectory", "robustness", "cross-morphology"])
            for seed in range(3)
        ],
        *[  # the depth ablation
            ("v1", [algo, str(seed), "cross-morphology"]) for algo in ("g-sac-1", "g-sac-3") for seed in range(3)
        ],
    ],
)
def test_every_reference_result_exists_and_is_on_its_board(version: str, args: list[str]) -> None:
    done = _script(f"baselines/{version}/reference_results.sh", *args)
    assert done.returncode == 0, done.stdout + done.stderr
    lines = done.stdout.splitlines()
    assert lines and all(line.startswith(("have:", "on board:")) for line in lines), done.stdout


@pytest.mark.parametrize("algo", ["g-sac-2", "m-sac"])
def test_the_mirror_results_exist(algo: str) -> None:
    done = _script("baselines/v1/mirror_results.sh", algo, "0")
    assert done.returncode == 0 and done.stdout.startswith("have:"), done.stdout + done.stderr


def test_every_probe_result_exists() -> None:
    done = _script("baselines/v0/probe_results.sh")
    assert done.returncode == 0, done.stdout + done.stderr
    lines = done.stdout.splitlines()
    assert sum(line.startswith("have:") for line in lines) >= 18, done.stdout
    assert all(line.startswith(("have:", "not yet:")) for line in lines), done.stdout


@pytest.mark.parametrize("version", ["v0", "v1"])
def test_every_committed_figure_has_its_command(version: str) -> None:
    """baselines/VERSION/figures.sh draws every PNG of its figures folder from inputs that are all committed."""
    done = _script(f"baselines/{version}/figures.sh", tbench="true")  # checks the inputs, draws nothing
    assert done.returncode == 0, done.stdout + done.stderr
    drawn = {Path(line.split()[1]).name for line in done.stdout.splitlines() if line.startswith("plot:")}
    folder = ROOT / "results" / ("v0" if version == "v0" else "") / "figures"
    committed = {p.name for p in folder.glob("*.png")}
    assert committed <= drawn, f"no command in baselines/{version}/figures.sh for {sorted(committed - drawn)}"
    assert drawn <= committed, f"figures not committed: {sorted(drawn - committed)}"


def _tracked() -> set[str] | None:
    """The files git tracks here (None outside a git checkout): a policy that exists only in an ignored
    training folder is on this machine but not in the repository."""
    done = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True)
    return set(done.stdout.splitlines()) if done.returncode == 0 and done.stdout else None


TRACKED = _tracked()


def test_every_landed_grid_run_has_its_snapshot_results() -> None:
    """snapshot_results.sh finds each landed v1 run's snapshots scored from the committed policy files."""
    runs = sorted(  # the grid's runs are named by their budget (...-300k); the probes are not
        p.name for p in (ROOT / "baselines" / "v1" / "runs").glob("*-*k") if (p / "policy.pt").is_file()
    )
    done = _script("baselines/v1/snapshot_results.sh", *runs)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "evaluate:" not in done.stdout and "again:" not in done.stdout, done.stdout


def _v1_script(name: str) -> Any:
    """A baselines/v1/NAME.py script, imported as a module."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "baselines" / "v1" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # a dataclass looks its module up there
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize("budget", [300, 1500])
def test_the_results_page_holds_the_grid_tables_of_the_committed_results(budget: int) -> None:
    """results/README.md's grid tables (300k runs, 1.5M runs) are baselines/v1/grid_table.py's output,
    so no row is typed by hand."""
    grid = _v1_script("grid_table")
    held = grid.held_table((ROOT / "results" / "README.md").read_text(), budget=budget)
    want = grid.grid_table(budget=budget)
    assert held == want, "results/README.md: run .venv/bin/python baselines/v1/grid_table.py --write"


def test_the_grid_table_names_a_budget_it_has_no_table_for() -> None:
    with pytest.raises(SystemExit, match="budget 600k: expected one of 300k, 1500k"):
        _v1_script("grid_table").grid_table(budget=600)


def test_seed_stats_counts_pairs_and_gives_the_exact_one_sided_p() -> None:
    """Four seeds all above five: 20 of 20 pairs, p = 1/126 (the 126 orderings of 4 among 9); reversed, p = 1."""
    stats = _v1_script("seed_stats")
    apart = stats.Comparison("turn-cw", 300, {s: 1.0 + s for s in range(4)}, {s: -1.0 - s for s in range(5)})
    assert apart.pairs_favouring_a == 20
    assert apart.p_one_sided == pytest.approx(1 / 126)
    assert stats.Comparison("turn-cw", 300, apart.b, apart.a).p_one_sided == pytest.approx(1.0)


def test_seed_stats_compares_g_sac_2_and_m_sac_on_every_primitive_of_the_committed_grid() -> None:
    stats = _v1_script("seed_stats")
    found = stats.comparisons(ROOT / "results", "g-sac-2", "m-sac", 300)
    assert {(c.task, c.at) for c in found} == {
        (t, at) for t in ("tracking", "turn-ccw", "turn-cw") for at in (100, 200, 300)
    }
    assert all(len(c.a) == 5 and len(c.b) == 5 for c in found)


def test_budget_stats_reports_a_run_still_training_only_when_asked(tmp_path: Path) -> None:
    """--partial: a run with only its 300k and 600k snapshots scored is reported on those two, and the
    paired change matches the full run's; without it the run is left out. A snapshot the budget has not
    is named."""
    stats = _v1_script("budget_stats")
    name = "nominal-turn-cw-only-g-sac-2-turn-cw-3bar-s0-1500k-at-{}k{}.json"
    for at in (300, 600):
        for suffix in ("", "-seed1"):
            shutil.copy(ROOT / "results" / name.format(at, suffix), tmp_path)
    assert stats.runs(tmp_path) == {}
    report = stats.report(stats.runs(tmp_path, partial=True), "g-sac-2", "m-sac").replace("\u2212", "-")
    full = stats.report(stats.runs(ROOT / "results"), "g-sac-2", "m-sac").replace("\u2212", "-").splitlines()
    at = full.index("turn-cw, G-SAC-2 seed 0: 40 episodes a snapshot (evaluation seeds 0, 1)")
    assert report.splitlines() == [
        "turn-cw, G-SAC-2 seed 0: 40 episodes a snapshot (evaluation seeds 0, 1; still training, 2 of 5 snapshots)",
        *full[at + 1 : at + 3],
    ]
    shutil.copy(ROOT / "results" / name.format(300, ""), tmp_path / name.format(450, ""))
    with pytest.raises(SystemExit, match=r"has snapshots \[300, 450, 600\]k, expected some of"):
        stats.runs(tmp_path, partial=True)


@pytest.mark.parametrize(
    ("heading", "line"),
    [  # results/README.md, "Five times the budget": the 1.5M runs on two evaluation seeds' starts
        ("tracking, G-SAC-2 seed 0:", "   1500k 0.391 [0.355, 0.427]; since 300k -0.159 [-0.209, -0.108]"),
        ("tracking, M-SAC seed 0:", "   1500k 0.413 [0.384, 0.443]; since 300k -0.005 [-0.052, +0.041]"),
        ("tracking, G-SAC-2 seed 0 - M-SAC seed 0", "    300k +0.132 [+0.080, +0.183]"),
        ("tracking, G-SAC-2 seed 0 - M-SAC seed 0", "   1500k -0.022 [-0.066, +0.022]"),
        ("turn-ccw, M-SAC seed 0:", "   1500k 2.451 [2.169, 2.735]; since 300k +0.641 [+0.245, +1.052]"),
        ("turn-ccw, G-SAC-2 seed 0:", "   1500k 2.258 [1.973, 2.544]; since 300k +0.720 [+0.332, +1.118]"),
        ("turn-ccw, G-SAC-2 seed 0 - M-SAC seed 0", "   1500k -0.192 [-0.560, +0.172]"),
        ("turn-cw, M-SAC seed 0:", "   1500k 0.790 [0.706, 0.874]; since 300k +0.246 [+0.162, +0.337]"),
        ("turn-cw, G-SAC-2 seed 0:", "   1500k 0.728 [0.652, 0.804]; since 300k +0.135 [+0.048, +0.230]"),
        ("turn-cw, G-SAC-2 seed 0 - M-SAC seed 0", "   1500k -0.062 [-0.117, -0.004]"),
    ],
)
def test_the_budget_figures_on_the_results_page(heading: str, line: str) -> None:
    """The pooled 1.5M-run figures results/README.md states (copied above with ASCII minus signs, rounded there) are
    budget_stats.py's, each under its run's heading, from the committed results of both evaluation seeds."""
    stats = _v1_script("budget_stats")
    report = stats.report(stats.runs(ROOT / "results"), "g-sac-2", "m-sac").replace("\u2212", "-").splitlines()
    at = next(i for i, text in enumerate(report) if text.startswith(heading))
    assert "same starts" in report[at] or "(evaluation seeds 0, 1)" in report[at], report[at]
    assert line in report[at + 1 : at + 6], "\n".join(report[at : at + 6])


def test_budget_stats_pairs_only_the_same_starts_and_names_a_bad_file(tmp_path: Path) -> None:
    stats = _v1_script("budget_stats")
    a = {("tracking/3bar/none/offset0", 0, (1, 2, 3)): np.array([0.5, 0.6, 0.7])}
    b = {("tracking/3bar/none/offset0", 0, (1, 2, 3)): np.array([0.4, 0.5, 0.6])}
    other = {("tracking/3bar/none/offset0", 1, (4, 5, 6)): np.array([0.1, 0.2, 0.3])}
    assert stats.mean_ci(stats.paired(a, b)) == pytest.approx((0.1, 0.1, 0.1))  # a constant change: no spread
    assert stats.paired(a, other) == {}  # other starts: nothing to pair
    (tmp_path / "nominal-tracking-only-g-sac-2-tracking-3bar-s0-1500k-at-300k-seed1x.json").write_text("{}")
    with pytest.raises(SystemExit, match=r"expected nominal-TASK-only-ALGO-TASK-3bar-sSEED-1500k-at-STEPk\[-seedN\]"):
        stats.runs(tmp_path)


def _learning_check(algo: str, monkeypatch: pytest.MonkeyPatch, *extra: str) -> object:
    """learning_check.py's exit (status or message) for seeds 0-2 of a committed grid algo against G-SAC-2's runs."""
    runs = [str(ROOT / "baselines" / "v1" / "runs" / f"{algo}-tracking-3bar-s{s}-300k") for s in range(3)]
    monkeypatch.setattr(sys, "argv", ["learning_check.py", *runs, "--reference", "g-sac-2", *extra])
    check = _v1_script("learning_check")
    with pytest.raises(SystemExit) as exit_:
        check.main()
    return exit_.value.code


@pytest.mark.parametrize(
    ("algo", "outcomes", "status"),
    [  # baselines/v1/learning_check.py's docstring: what the check says of the grid's other algorithms at 100k
        ("td3", ["differs", "differs", "differs"], 1),
        ("m-sac", ["passes", "passes", "unclear"], 1),
        ("g-sac-1", ["passes", "passes", "passes"], 0),
        ("g-sac-3", ["unclear", "passes", "unclear"], 1),
    ],
)
def test_the_learning_check_on_the_committed_runs(
    algo: str, outcomes: list[str], status: int, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    code = _learning_check(algo, monkeypatch)
    lines = capsys.readouterr().out.splitlines()
    scores = [line for line in lines if line.startswith("  ")]
    assert [line.split(": ")[0].strip() for line in scores] == [
        "training return",
        "late training return",
        "nominal approach",
    ]
    assert [line.rsplit(": ", 1)[1] for line in scores] == outcomes
    assert "against G-SAC-2 seeds 0, 1, 2, 3, 4" in lines[0]
    assert code == status


@pytest.mark.parametrize(
    ("name", "reference", "approach", "option"),
    [  # the committed checks of `--compile` (M-SAC, G-SAC-2) and `--matmul onednn` (README, issue 21)
        ("m-sac-compile", "M-SAC", "0.334 / 0.375 / 0.333 (mean 0.347)", ("compile", True)),
        ("g-sac-2-onednn", "G-SAC-2", "0.369 / 0.419 / 0.386 (mean 0.391)", ("matmul", "onednn")),
        ("g-sac-2-compile", "G-SAC-2", "0.386 / 0.417 / 0.372 (mean 0.392)", ("compile", True)),
    ],
)
def test_the_committed_numerics_changes_pass_their_learning_checks(
    name: str,
    reference: str,
    approach: str,
    option: tuple[str, object],
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Each change's three 100k-step runs against its algo's grid seeds 0-4: every score passes."""
    checks = ROOT / "baselines" / "v1" / "checks"
    runs = [str(checks / f"{name}-tracking-3bar-s{s}-100k") for s in range(3)]
    monkeypatch.setattr(sys, "argv", ["learning_check.py", *runs, "--results", str(ROOT / "results" / "checks")])
    with pytest.raises(SystemExit) as exit_:
        _v1_script("learning_check").main()
    out = capsys.readouterr().out
    assert exit_.value.code == 0, out
    assert f"against {reference} seeds 0, 1, 2, 3, 4" in out and out.count(": passes") == 3
    assert f"nominal approach: candidates {approach}" in out
    key, value = option
    assert all(json.loads(Path(run, "config.json").read_text())[key] == value for run in runs)


def test_the_learning_check_leaves_out_a_score_it_lacks_and_names_bad_runs(tmp_path: Path) -> None:
    check = _v1_script("learning_check")
    runs = ROOT / "baselines" / "v1" / "runs"
    candidate = tmp_path / "g-sac-2-bf16-s0"  # no nominal results file under this name
    candidate.mkdir()
    for name in ("config.json", "curve.csv"):
        shutil.copy(runs / "g-sac-2-tracking-3bar-s0-300k" / name, candidate / name)
    reference = [check.load(runs / f"g-sac-2-tracking-3bar-s{s}-300k", 100_000, ROOT / "results") for s in (1, 2, 3)]
    text, ok = check.report([check.load(candidate, 100_000, tmp_path)], reference, 100_000)
    assert "nominal approach: left out" in text and "RUN/policy.pt" in text
    assert ok and text.endswith("verdict: consistent with the reference")
    with pytest.raises(SystemExit, match="trained to 300,000 steps, expected at least 400,000"):
        check.load(candidate, 400_000, tmp_path)
    with pytest.raises(SystemExit, match="expected a 3-bar v1 tracking run"):
        check.load(runs / "g-sac-2-turn-ccw-3bar-s0-300k", 100_000, tmp_path)
    with pytest.raises(SystemExit, match=r"expected a training run folder \(config.json, curve.csv\)"):
        check.load(tmp_path, 100_000, tmp_path)


def test_the_learning_check_refuses_a_bad_step_count(monkeypatch: pytest.MonkeyPatch) -> None:
    code = _learning_check("td3", monkeypatch, "--steps", "1500")
    assert code == "--steps: expected a multiple of 1000 of at least 10000, got 1500"


@pytest.mark.parametrize(
    ("seed", "counts"),
    [
        (0, (87, 42, 1, 2)),
        (1, (87, 61, 4, 0)),
        (2, (87, 59, 3, 1)),
    ],  # results/README.md, robustness: cells, G-SAC-2 above, apart either way
)
def test_the_robustness_counts_on_the_results_page(seed: int, counts: tuple[int, int, int, int]) -> None:
    """The G-SAC-2-vs-M-SAC robustness counts results/README.md states (copied above) are compare_cells.py's."""
    cmp = _v1_script("compare_cells")
    files = [ROOT / "results" / "v1" / f"robustness-{algo}-3bar-s{seed}-300k.json" for algo in ("g-sac-2", "m-sac")]
    c = cmp.compare(*(cmp.headline(f) for f in files))
    assert (len(c["shared"]), len(c["above"]), len(c["a_apart"]), len(c["b_apart"])) == counts


def test_compare_cells_names_a_file_that_is_not_results(tmp_path: Path) -> None:
    bad = tmp_path / "x.json"
    bad.write_text("[]")
    with pytest.raises(SystemExit, match="expected a tbench results file"):
        _v1_script("compare_cells").headline(bad)


@pytest.mark.parametrize("path", RESULTS, ids=[p.name for p in RESULTS])
def test_results_name_the_committed_policy_files(path: Path) -> None:
    primitives = json.loads(path.read_text())["primitives"]
    assert primitives
    for entry in primitives.values():
        policy = ROOT / entry["path"]
        assert policy.is_file(), f"{path.name}: {entry['path']} is not committed"
        assert TRACKED is None or entry["path"] in TRACKED, f"{path.name}: {entry['path']} is not tracked by git"
        assert hashlib.sha256(policy.read_bytes()).hexdigest() == entry["sha256"], f"{path.name}: {entry['path']}"
