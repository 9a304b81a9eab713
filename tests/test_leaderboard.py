"""Leaderboards: validation, duplicates, concurrent submits, corrupt inputs refused untouched, IQM and CI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from tensegrity_bench.evaluation.suites import get_suite
from tensegrity_bench.leaderboard import COLUMNS, board_path, iqm_with_ci, ranking, read_board

from .test_cli import run_cli

ROOT = Path(__file__).resolve().parents[1]


def fake_results(suite_name: str, sha: str, algo: str = "g-sac-2", score: float = 0.5) -> dict:
    """A results file as `tbench eval` writes it, built with the results record (episodes made up, summaries
    computed); returned as its JSON so a test can break it."""
    from tensegrity_bench.evaluation.metrics import aggregate
    from tensegrity_bench.evaluation.results import CellResult, PolicyRecord, Results

    suite = get_suite(suite_name)
    cells = []
    for index, cell in enumerate(suite.cells):
        spread = np.linspace(-0.1, 0.1, cell.episodes)
        names = ("approach", "yaw_rate_deg_s", "waypoints_reached", "return")
        values = {name: (score + spread).tolist() for name in names}
        metrics = aggregate(values, 0 + index)  # seed 0, as the file says
        per_episode = [{"seed": k, "steps": 500, **{n: values[n][k] for n in names}} for k in range(cell.episodes)]
        cells.append(CellResult.for_cell(cell, metrics, per_episode=per_episode))
    meta = {"format": 1, "obs_mode": "graph", "task": "tracking", "bars": 3, "algo": algo, "name": sha}
    policy = PolicyRecord(f"{sha}.pt", sha, meta)
    return Results(suite.name, suite.version, policy, cells, seed=0).to_json()


def write(tmp: Path, name: str, results: dict) -> Path:
    path = tmp / name
    path.write_text(json.dumps(results))
    return path


def submit(args: list[str], monkeypatch, capsys) -> tuple[int, str]:
    code = run_cli(["submit", *args], monkeypatch)
    return code, capsys.readouterr().err


def test_submit_appends_rows_with_the_schema(tmp_path: Path, monkeypatch, capsys) -> None:
    root = tmp_path / "boards"
    res = write(tmp_path, "a.json", fake_results("nominal", "aaa"))
    code, err = submit(
        [str(res), "--name", "gsac-s0", "--train-steps", "100000", "--seed", "0", "--root", str(root)],
        monkeypatch,
        capsys,
    )
    assert code == 0, err
    rows = read_board(board_path(root, "nominal"))
    assert len(rows) == len(get_suite("nominal").cells) * 4
    assert tuple(rows[0]) == COLUMNS
    assert {r["submission"] for r in rows} == {"gsac-s0"} and rows[0]["train_steps"] == "100000"
    assert any(r["metric"].startswith("approach@-30deg") for r in rows)
    assert board_path(root, "cross-morphology").name == "cross_morphology.csv"


def test_duplicates_and_invalid_results_leave_the_board_unchanged(tmp_path: Path, monkeypatch, capsys) -> None:
    root = tmp_path / "boards"
    good = write(tmp_path, "a.json", fake_results("nominal", "aaa"))
    assert submit([str(good), "--name", "one", "--root", str(root)], monkeypatch, capsys)[0] == 0
    board = board_path(root, "nominal")
    before = board.read_bytes()

    def refused(path: Path, name: str, needle: str) -> None:
        code, err = submit([str(path), "--name", name, "--root", str(root)], monkeypatch, capsys)
        assert code == 2 and needle in err and err.count("\n") == 1, err
        assert board.read_bytes() == before

    refused(good, "two", "already on nominal.csv")  # same policy again
    refused(write(tmp_path, "b.json", fake_results("nominal", "bbb")), "one", "submission named 'one'")
    truncated = tmp_path / "t.json"
    truncated.write_text(good.read_text()[:-40])
    refused(truncated, "t", "not a complete results JSON")
    short = fake_results("nominal", "ccc")
    short["cells"] = short["cells"][:-1]
    refused(write(tmp_path, "c.json", short), "c", "lacks 1 cell")
    quick = fake_results("nominal", "ddd")
    quick["cells"][0]["episodes"] = 2
    refused(write(tmp_path, "d.json", quick), "d", "has 2 episodes, the suite 20")
    old = fake_results("nominal", "eee")
    old["suite_version"] = 0
    refused(write(tmp_path, "e.json", old), "e", "suite version 0")
    nan = fake_results("nominal", "fff")
    nan["cells"][1]["metrics"]["approach"]["mean"] = None
    refused(write(tmp_path, "f.json", nan), "f", "is not finite")
    refused(tmp_path / "missing.json", "g", "does not exist")


@pytest.mark.parametrize(
    ("corrupt", "why"),
    [
        (lambda text: text + "broken,row\n", "is corrupt (policy_sha256 is empty)"),  # a row cut short
        (lambda text: text + text.splitlines()[1] + ",extra\n", "is corrupt (Expected 24 fields in line"),
        (lambda text: text.replace(text.splitlines()[1].split(",")[10], "high", 1), "line 2 is corrupt (mean/ci"),
        (lambda text: text.replace(text.splitlines()[1].split(",")[10], "nan", 1), "line 2 is corrupt (mean/ci"),
        (lambda text: text.replace("\r\none,", "\r\n,", 1), "line 2 is corrupt (submission is empty)"),
    ],
)
def test_a_corrupt_board_is_refused_not_rewritten(tmp_path: Path, monkeypatch, capsys, corrupt, why: str) -> None:
    root = tmp_path / "boards"
    assert (
        submit(
            [str(write(tmp_path, "a.json", fake_results("nominal", "aaa"))), "--name", "one", "--root", str(root)],
            monkeypatch,
            capsys,
        )[0]
        == 0
    )
    board = board_path(root, "nominal")
    board.write_bytes(corrupt(board.read_bytes().decode()).encode())
    before = board.read_bytes()
    code, err = submit(
        [str(write(tmp_path, "b.json", fake_results("nominal", "bbb"))), "--name", "two", "--root", str(root)],
        monkeypatch,
        capsys,
    )
    assert code == 2 and why in err and err.count("\n") == 1, err
    assert board.read_bytes() == before


def test_two_concurrent_submits_both_land(tmp_path: Path) -> None:
    root = tmp_path / "boards"
    paths = [write(tmp_path, f"{k}.json", fake_results("robustness", f"sha{k}")) for k in range(2)]
    cmd = [sys.executable, "-c", "from tensegrity_bench.cli import main; main()", "submit"]
    procs = [subprocess.Popen([*cmd, str(p), "--name", f"run{k}", "--root", str(root)]) for k, p in enumerate(paths)]
    assert [p.wait(timeout=120) for p in procs] == [0, 0]
    rows = read_board(board_path(root, "robustness"))
    assert {r["submission"] for r in rows} == {"run0", "run1"}
    assert len(rows) == 2 * 4 * len(get_suite("robustness").cells)


def test_iqm_and_stratified_bootstrap_on_a_known_case() -> None:
    scores = np.arange(40, dtype=float).reshape(8, 5)  # 8 runs x 5 cells
    point, low, high = iqm_with_ci(scores)
    assert point == pytest.approx(stats.trim_mean(np.arange(40), 0.25)) == pytest.approx(19.5)
    assert low < point < high and high - low < 20
    same = np.full((4, 3), 2.0)
    assert iqm_with_ci(same) == (2.0, 2.0, 2.0)
    one_run = iqm_with_ci(scores[:1])  # a single run: no interval to resample
    assert one_run[0] == one_run[1] == one_run[2] == pytest.approx(stats.trim_mean(np.arange(5.0), 0.25))


def test_ranking_normalises_per_cell_and_orders_algos(tmp_path: Path, monkeypatch, capsys) -> None:
    root = tmp_path / "boards"
    for k, (algo, score) in enumerate([("g-sac-2", 0.9), ("g-sac-2", 0.8), ("m-sac", 0.3), ("m-sac", 0.4)]):
        res = write(tmp_path, f"{k}.json", fake_results("nominal", f"s{k}", algo, score))
        assert submit([str(res), "--name", f"r{k}", "--root", str(root)], monkeypatch, capsys)[0] == 0
    ranked = ranking(read_board(board_path(root, "nominal")))
    assert [r["algo"] for r in ranked] == ["g-sac-2", "m-sac"]
    assert ranked[0]["submissions"] == ["r0", "r1"] and ranked[1]["submissions"] == ["r2", "r3"]
    assert ranked[0]["runs"] == 2 and ranked[0]["iqm"] == pytest.approx((0.9 + 0.8) / 2 / 0.9)
    assert run_cli(["leaderboard", "nominal", "--root", str(root)], monkeypatch) == 0
    out = capsys.readouterr().out
    assert "g-sac-2" in out and "n/a (1 seed)" not in out  # two seeds each: an interval
    assert "r0, r1" in out  # a submitter sees their submission's name
    res = write(tmp_path, "td3.json", fake_results("nominal", "t0", "td3", 0.5))
    assert submit([str(res), "--name", "td3-0", "--root", str(root)], monkeypatch, capsys)[0] == 0
    assert run_cli(["leaderboard", "nominal", "--root", str(root)], monkeypatch) == 0
    assert "n/a (1 seed)" in capsys.readouterr().out  # over seeds, one seed has no interval


def test_rows_carry_the_results_provenance_and_old_boards_still_read(tmp_path: Path, monkeypatch, capsys) -> None:
    from tensegrity_bench.leaderboard import PROVENANCE_COLUMNS

    root = tmp_path / "boards"
    root.mkdir()
    old_columns = COLUMNS[: -len(PROVENANCE_COLUMNS)]  # a board written before the provenance columns
    old_row = dict.fromkeys(old_columns, "x") | {"mean": "0.5", "ci_low": "0.4", "ci_high": "0.6", "algo": "old"}
    old_row |= {"submission": "old-0", "policy_sha256": "o1", "seed": "0"}
    path = board_path(root, "nominal")
    path.write_text(",".join(old_columns) + "\n" + ",".join(old_row[c] for c in old_columns) + "\n")
    assert read_board(path)[0]["cpu"] == ""
    made = {
        "machine": {"cpu": "Some CPU", "cores": 2, "isa": ["avx2", "amx_tile"]},
        "os": "Linux-x",
        "python": "3.11.7",
        "packages": {"mujoco": "4.0.1", "torch": "2.13.0+cpu"},
    }
    res = write(tmp_path, "p.json", {**fake_results("nominal", "p01"), "provenance": made})
    assert submit([str(res), "--name", "with-prov", "--root", str(root)], monkeypatch, capsys)[0] == 0
    rows = read_board(path)
    assert path.read_text().splitlines()[0] == ",".join(COLUMNS)  # the board gained the columns
    new = [r for r in rows if r["submission"] == "with-prov"]
    assert {r["cpu"] for r in new} == {"Some CPU"} and new[0]["isa"] == "avx2 amx_tile"
    assert new[0]["packages"] == "mujoco=4.0.1;torch=2.13.0+cpu" and new[0]["python"] == "3.11.7"
    assert [r["cpu"] for r in rows if r["submission"] == "old-0"] == [""]
    res = write(tmp_path, "q.json", fake_results("nominal", "q01"))  # made before provenance existed
    assert submit([str(res), "--name", "no-prov", "--root", str(root)], monkeypatch, capsys)[0] == 0
    assert {r["cpu"] for r in read_board(path) if r["submission"] == "no-prov"} == {"unknown"}
    made["machine"] |= {"cpu_id": "AuthenticAMD family 23 model 49 stepping 0"}  # recorded from 2026-12-24
    res = write(tmp_path, "r.json", {**fake_results("nominal", "r01"), "provenance": made})
    assert submit([str(res), "--name", "with-id", "--root", str(root)], monkeypatch, capsys)[0] == 0
    cpus = {r["cpu"] for r in read_board(path) if r["submission"] == "with-id"}
    assert cpus == {"Some CPU (AuthenticAMD family 23 model 49 stepping 0)"}
    runtimes = {r["submission"]: r["policy_runtime"] for r in read_board(path)}
    assert runtimes["old-0"] == "" and runtimes["with-id"] == "unknown"  # made before the runtime was recorded
    res = write(
        tmp_path, "n.json", {**fake_results("nominal", "n01"), "provenance": made | {"policy_runtime": "native"}}
    )
    assert submit([str(res), "--name", "native", "--root", str(root)], monkeypatch, capsys)[0] == 0
    assert {r["policy_runtime"] for r in read_board(path) if r["submission"] == "native"} == {"native"}


def test_a_board_from_before_the_runtime_column_reads_and_gains_it(tmp_path: Path, monkeypatch, capsys) -> None:
    root = tmp_path / "boards"
    root.mkdir()
    earlier = COLUMNS[:-1]  # a board written between the provenance columns and the runtime's (2026-12-17 to -25)
    row = dict.fromkeys(earlier, "x") | {"mean": "0.5", "ci_low": "0.4", "ci_high": "0.6", "algo": "old"}
    row |= {"submission": "old-0", "policy_sha256": "o1", "seed": "0"}
    path = board_path(root, "nominal")
    path.write_text(",".join(earlier) + "\n" + ",".join(row[c] for c in earlier) + "\n")
    assert read_board(path)[0]["cpu"] == "x" and read_board(path)[0]["policy_runtime"] == ""
    made = {"machine": {"cpu": "Some CPU"}, "policy_runtime": "torchscript"}
    res = write(tmp_path, "p.json", {**fake_results("nominal", "p01"), "provenance": made})
    assert submit([str(res), "--name", "ts", "--root", str(root)], monkeypatch, capsys)[0] == 0
    assert path.read_text().splitlines()[0] == ",".join(COLUMNS)
    assert next(r["policy_runtime"] for r in read_board(path) if r["submission"] == "ts") == "torchscript"


def test_forged_summaries_and_failed_episodes_and_repeated_seeds(tmp_path: Path, monkeypatch, capsys) -> None:
    root = tmp_path / "boards"
    forged = fake_results("nominal", "f01")
    forged["cells"][0]["metrics"]["approach"]["mean"] = 1e9  # outside its own interval and its episodes
    code, err = submit(
        [str(write(tmp_path, "forged.json", forged)), "--name", "x", "--root", str(root)], monkeypatch, capsys
    )
    assert code == 2 and "disagrees with its episodes" in err and not root.exists()
    wide = fake_results("nominal", "f02")
    wide["cells"][2]["metrics"]["approach"]["ci_high"] += 0.5  # a made-up interval
    code, err = submit(
        [str(write(tmp_path, "wide.json", wide)), "--name", "x", "--root", str(root)], monkeypatch, capsys
    )
    assert code == 2 and "disagrees with its episodes" in err
    # A flagged episode (a NaN action) scores as a failure: no credit above 0 in the cell's score.
    failing = fake_results("nominal", "f03", score=0.5)
    failing["cells"][0]["flagged"] = [{"seed": k, "flags": ["non-finite action at step 3"]} for k in range(20)]
    args = [str(write(tmp_path, "failing.json", failing)), "--name", "nan", "--seed", "0", "--root", str(root)]
    assert submit(args, monkeypatch, capsys)[0] == 0
    rows = read_board(board_path(root, "nominal"))
    approach = [r for r in rows if r["metric"] == "approach@-30deg"]
    assert float(approach[0]["mean"]) == 0.0  # every episode failed: none of its progress counts
    again = fake_results("nominal", "f04")
    args = [str(write(tmp_path, "again.json", again)), "--name", "nan-2", "--seed", "0", "--root", str(root)]
    code, err = submit(args, monkeypatch, capsys)
    assert code == 2 and "g-sac-2 seed 0 is already on" in err
    assert read_board(board_path(root, "nominal")) == rows


def test_boards_and_results_as_dataframes(tmp_path: Path) -> None:
    from tensegrity_bench import leaderboard
    from tensegrity_bench.results import to_frame

    board = leaderboard.load("nominal-v0", ROOT / "leaderboards")
    assert len(board) == len(read_board(board_path(ROOT / "leaderboards", "nominal-v0"))) > 0
    assert board["mean"].dtype == float and set(board["suite"]) == {"nominal-v0"}
    with pytest.raises(leaderboard.LeaderboardError, match="no leaderboard for 'nominal'"):
        leaderboard.load("nominal", tmp_path)
    a = write(tmp_path, "a.json", fake_results("nominal", "aaa", "g-sac-2", 0.5))
    b = write(tmp_path, "b.json", fake_results("nominal", "bbb", "m-sac", 0.3))
    frame = to_frame([a, b])
    cells = sum(len(c["metrics"]) for c in fake_results("nominal", "x")["cells"])
    assert len(frame) == 2 * cells and set(frame["algo"]) == {"g-sac-2", "m-sac"}
    means = frame[frame["metric"] == "approach"].groupby("algo")["mean"].mean()
    assert means["g-sac-2"] == pytest.approx(0.5) and means["m-sac"] == pytest.approx(0.3)


def test_algo_names_are_canonical_on_the_board(tmp_path: Path, monkeypatch, capsys) -> None:
    """`GSAC2`, `g_sac_2` and `g-sac-2` are one algorithm; a user's own name is kept (normalised)."""
    from tensegrity_bench.algos import canonical

    assert {canonical(n) for n in ("GSAC2", "g_sac_2", "G-SAC-2", " gsac-2 ")} == {"g-sac-2"}
    assert canonical("MSAC") == "m-sac" and canonical("sac_mlp") == "m-sac" and canonical("My Algo") == "my-algo"
    root = tmp_path / "boards"
    for k, algo in enumerate(("GSAC2", "g_sac_2")):
        res = write(tmp_path, f"{k}.json", fake_results("nominal", f"c{k}", algo, 0.5 + 0.1 * k))
        assert submit([str(res), "--name", f"r{k}", "--seed", str(k), "--root", str(root)], monkeypatch, capsys)[0] == 0
    ranked = ranking(read_board(board_path(root, "nominal")))
    assert [(r["algo"], r["runs"]) for r in ranked] == [("g-sac-2", 2)]
    res = write(tmp_path, "dup.json", fake_results("nominal", "c9", "G-SAC-2"))
    code, err = submit([str(res), "--name", "r9", "--seed", "0", "--root", str(root)], monkeypatch, capsys)
    assert code == 2 and "g-sac-2 seed 0 is already on" in err


def test_submit_checks_the_policy_file_against_its_recorded_sha(tmp_path: Path, monkeypatch, capsys) -> None:
    import hashlib

    policy = tmp_path / "p.pt"
    policy.write_bytes(b"the scored policy")
    results = fake_results("nominal", hashlib.sha256(b"the scored policy").hexdigest())
    results["policy"]["path"] = str(policy)
    res = write(tmp_path, "r.json", results)
    root = tmp_path / "boards"
    policy.write_bytes(b"retrained since")  # the file on disk is no longer what was scored
    code, err = submit([str(res), "--name", "x", "--root", str(root)], monkeypatch, capsys)
    assert code == 2 and "the file changed after it was scored" in err and not root.exists()
    policy.write_bytes(b"the scored policy")
    assert submit([str(res), "--name", "x", "--root", str(root)], monkeypatch, capsys)[0] == 0
    policy.unlink()  # not at hand: nothing to check it against
    res2 = write(tmp_path, "r2.json", {**results, "policy": {**results["policy"], "sha256": "f" * 64}})
    assert submit([str(res2), "--name", "y", "--root", str(root)], monkeypatch, capsys)[0] == 0
