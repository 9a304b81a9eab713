"""The typed results record: every committed file reads into it, round-trips, and a bad one is one line."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from tensegrity_bench.evaluation.results import Results, ResultsError, Summary, read_results, write_results

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = sorted(p for p in (ROOT / "results").rglob("*.json") if "cells" in json.loads(p.read_text()))


def test_every_committed_results_file_reads_and_round_trips(tmp_path: Path) -> None:
    assert len(COMMITTED) > 20
    for path in COMMITTED:
        results = read_results(path)
        assert results.cells and results.policy.sha256
        copy = tmp_path / path.name
        write_results(results, copy)
        again = read_results(copy)
        assert again == results, path
        if results.cells[0].version is not None:  # a file of the current layout comes back as it was
            assert json.loads(copy.read_text()) == json.loads(path.read_text()), path


def test_a_results_record_knows_its_played_policies_and_machine() -> None:
    results = read_results(ROOT / "results" / "v0" / "trajectory-g-sac-2-3bar-s0.json")
    assert set(results.primitives) == {"tracking", "turn-ccw", "turn-cw"}
    assert results.played("turn-cw").sha256 == results.primitives["turn-cw"].sha256
    assert results.played("not-a-task") is results.policy
    assert results.cell(results.cells[0].key) is results.cells[0] and results.cell("nope") is None


def test_non_finite_summaries_are_null_in_the_file_and_nan_in_floats(tmp_path: Path) -> None:
    results = read_results(COMMITTED[0])
    results.cells[0].metrics["return"] = Summary(math.nan, 0.0, math.inf)
    out = tmp_path / "nan.json"
    write_results(results, out)
    written = json.loads(out.read_text())["cells"][0]["metrics"]["return"]
    assert written == {"mean": None, "ci_low": 0.0, "ci_high": None}
    back = read_results(out).cells[0].metrics["return"]
    assert not back.finite() and math.isnan(back.floats()[0]) and back.floats()[1] == 0.0


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda d: d.pop("suite"), "suite is missing"),
        (lambda d: d["cells"][0].pop("metrics"), "cells[0].metrics is missing"),
        (lambda d: d["cells"][0]["metrics"]["return"].update(mean="high"), "return.mean must be a valid"),
        (lambda d: d["policy"].update(sha256=None), "policy.sha256"),
        (lambda d: d.update(cells={}), "no cells"),
    ],
)
def test_a_bad_results_file_is_one_line_naming_the_field(tmp_path: Path, edit, needle: str) -> None:
    data = json.loads(COMMITTED[0].read_text())
    edit(data)
    with pytest.raises(ResultsError) as err:
        Results.from_json(data, "bad.json")
    message = str(err.value)
    assert needle in message and "\n" not in message and message.startswith("bad.json"), message
