"""``tbench generate`` from the command line: outputs, determinism and one-line errors on bad input."""

from __future__ import annotations

import contextlib
import dataclasses
import sys
from pathlib import Path

import pytest

from tensegrity_bench.cli import app, main
from tensegrity_bench.generator.spec import SpecError, load_spec, parse_overrides, spec_from_dict

ROOT = Path(__file__).resolve().parents[1]


def run_cli(args: list[str], monkeypatch: pytest.MonkeyPatch) -> int:
    """Run ``tbench ARGS`` in-process; returns the exit code (0 when main returns normally)."""
    monkeypatch.setattr(sys, "argv", ["tbench", *args])
    try:
        main()
    except SystemExit as done:
        return int(done.code or 0)
    return 0


def test_generate_writes_three_files_and_is_byte_identical(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        assert run_cli(["generate", "--bars", "3", "--out", str(out)], monkeypatch) == 0
    names = sorted(p.name for p in a.iterdir())
    assert names == ["prism3.graph.json", "prism3.png", "prism3.xml"]
    for name in names:
        assert (a / name).read_bytes() == (b / name).read_bytes()


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--bars", "2"], "--bars must be a whole number from 3 to 12"),
        (["--bars", "0"], "--bars must be a whole number from 3 to 12"),
        (["--bars", "abc"], "--bars must be a whole number from 3 to 12"),
        (["--bars", "13"], "--bars must be a whole number from 3 to 12"),
        (["--set", "passive_stiffness=-5"], "passive_stiffness must be greater than 0, got -5"),
        (["--set", "prestress=abc"], "prestress must be a valid number, got 'abc'"),
        (["--set", "colour=red"], "unknown spec key 'colour'"),
        (["--set", "prestress"], "--set takes KEY=VALUE"),
        (["--family", "nope"], "unknown morphology family 'nope'"),
        (["--physics", "v2"], "unknown physics variant 'v2'; known: v1, v0"),
        (["--bars", "4", "--set", "prestress=350", "--set", "passive_stiffness=300"], "past their own length"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(
    args: list[str], needle: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    code = run_cli(["generate", "--out", str(out), *args], monkeypatch)
    err = capsys.readouterr().err
    assert code != 0
    assert err.count("\n") == 1 and err.startswith("error: ") and needle in err, err
    assert "Traceback" not in err
    assert not out.exists()


def test_unwritable_out_is_refused(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    code = run_cli(["generate", "--out", str(blocker / "sub")], monkeypatch)
    err = capsys.readouterr().err
    assert code != 0 and err.startswith("error: --out must be a directory") and err.count("\n") == 1
    assert blocker.read_text() == "not a directory"
    # /proc refuses new files even for root: the write probe catches it before any work is done.
    code = run_cli(["generate", "--out", "/proc/tbench-out"], monkeypatch)
    err = capsys.readouterr().err
    assert code != 0 and err.startswith("error: --out /proc/tbench-out is not writable") and err.count("\n") == 1


def test_infeasible_geometry_is_a_spec_error(monkeypatch: pytest.MonkeyPatch, capsys, tmp_path: Path) -> None:
    code = run_cli(
        ["generate", "--bars", "12", "--set", "lateral_width=1.37", "--out", str(tmp_path / "o")], monkeypatch
    )
    err = capsys.readouterr().err
    assert code != 0 and "lateral_width" in err and err.count("\n") == 1


def test_spec_overrides_and_precedence() -> None:
    assert load_spec().bars == 3
    assert load_spec(overrides={"bars": 8}).prestress == 315.0  # by_bars table
    assert load_spec(overrides={"bars": 8}, physics="v0").prestress == 400.0  # the variant's by_bars table
    assert load_spec(physics="v0").servo_filter_tau == 0.1 and load_spec().servo_filter_tau == 1.0
    with pytest.raises(SpecError, match="unknown physics variant 'v2'; known: v1, v0"):
        load_spec(physics="v2")
    assert load_spec(overrides={"bars": "8", "prestress": "350"}).prestress == 350.0  # the call wins
    assert load_spec(overrides={"friction": "0.8,0.01,0.0001"}).friction == (0.8, 0.01, 0.0001)
    assert parse_overrides(["a=1", " b = 2 "]) == {"a": "1", "b": "2"}
    with pytest.raises(SpecError, match="active_length_min must be < active_length_max"):
        load_spec(overrides={"active_length_min": 0.9})
    with pytest.raises(SpecError, match=r"bars must be a valid integer, got 2\.5"):
        load_spec(overrides={"bars": 2.5})


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"rod_mass": True}, "rod_mass must be a valid number, got True"),  # a TOML bool is no number
        ({"bars": "true"}, "bars must be a valid integer, got True"),
        ({"prestress": "inf"}, "prestress must be a finite number, got inf"),
        ({"substeps": "2.0"}, "substeps must be a valid integer, got 2.0"),
        ({"friction": "0.8,0.01"}, "friction[2] is missing"),
        ({"friction": "0.8,-1,0"}, "friction[1] must be greater than or equal to 0, got -1"),
        ({"servo_gain": "0"}, "servo_gain must be greater than 0, got 0"),
        ({"prestres": "100"}, "unknown spec key 'prestres' (did you mean 'prestress'?); known keys: bars, rod_length"),
    ],
)
def test_a_bad_spec_value_is_one_line_naming_the_field(overrides: dict[str, str], message: str) -> None:
    with pytest.raises(SpecError) as err:
        load_spec(overrides=overrides)
    assert str(err.value).startswith(message) and "\n" not in str(err.value)


def test_a_graph_spec_and_a_replaced_spec_are_checked_like_the_toml() -> None:
    spec = load_spec()
    raw = dataclasses.asdict(spec)
    with pytest.raises(SpecError, match=r"^g\.json: its spec prestress must be a valid number, got '1'$"):
        spec_from_dict({**raw, "prestress": "1"}, "g.json")  # JSON keeps types: no text for numbers
    assert spec_from_dict({**raw, "friction": list(spec.friction)}, "g.json") == spec
    with pytest.raises(SpecError, match=r"^timestep must be greater than 0, got -0\.001$"):
        spec.replace(timestep=-0.001)


def test_help_on_every_command(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    assert run_cli(["--help"], monkeypatch) == 0
    assert "generate" in capsys.readouterr().out
    assert run_cli(["generate", "--help"], monkeypatch) == 0
    assert "--bars" in capsys.readouterr().out


def _commands(command, path: str = "tbench"):
    yield path, command
    for name, sub in getattr(command, "commands", {}).items():
        yield from _commands(sub, f"{path} {name}")


def test_help_shows_every_word_of_its_docstring_and_options() -> None:
    """Rich markup eats what looks like a tag ("[prism.v0]"): no help text may lose any character to it,
    and a command's help is its docstring with each paragraph on one line (rich wraps it to the terminal)."""
    import inspect

    import typer
    from rich.text import Text

    commands = dict(_commands(typer.main.get_command(app)))
    assert {"tbench generate", "tbench hw eval", "tbench plot curves"} <= set(commands)
    for path, command in commands.items():
        shown = Text.from_markup(command.help or "").plain
        doc = inspect.getdoc(command.callback) if command.callback else None
        if doc and not hasattr(command, "commands"):  # groups (hw, plot) take help= from their Typer
            assert shown == "\n\n".join(" ".join(p.split()) for p in doc.split("\n\n")), path
        for param in command.params:
            text = getattr(param, "help", None) or ""
            assert Text.from_markup(text).plain == text, f"{path} {param.name}: {text!r}"
    assert "its [prism.v0] table" in commands["tbench generate"].help.replace("\\[", "[")


def test_bench_env_prints_ratio_json(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    import json

    assert run_cli(["bench-env", "--bars", "3", "--steps", "5", "--rounds", "1", "--json"], monkeypatch) == 0
    rows = json.loads(capsys.readouterr().out)
    assert {r["obs_mode"] for r in rows} == {"flat", "graph"}
    assert all(r["raw_steps_per_s"] > 0 and r["env_steps_per_s"] > 0 for r in rows)
    assert run_cli(["bench-env", "--env", "tbench/Nope-v0"], monkeypatch) == 2
    assert capsys.readouterr().err.startswith("error: --env must be one of")


def test_bench_prints_every_figure(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    """Every side of `tbench bench` runs (a warm-up just past the first update, 2 timed steps)."""
    import json

    from tensegrity_bench.bench import training

    monkeypatch.setattr(training, "WARMUP_STEPS", 257)
    monkeypatch.setattr(training, "INFERENCE_SAMPLES", 20)
    assert run_cli(["bench", "--steps", "2", "--threads", "1", "--json"], monkeypatch) == 0
    out = json.loads(capsys.readouterr().out)
    keys = ("gsac2_steps_per_s", "gsac2_unfused_steps_per_s", "gsac2_naive_steps_per_s", "msac_steps_per_s")
    keys += ("msac_hand_update_ms", "msac_autograd_update_ms", "gsac2_hand_update_ms", "gsac2_autograd_update_ms")
    keys += ("gsac2_matmul_floor_bf16_ms", "gsac2_matmul_in_update_ms", "gsac2_matmul_floor_numpy_ms")
    ratios = ("gsac2_vs_sb3_sac", "msac_vs_sb3_sac", "gsac2_vs_unfused", "gsac2_update_vs_floor")
    ratios += ("msac_vs_autograd", "gsac2_vs_autograd", "gsac2_floor_fp32_vs_bf16", "gsac2_matmul_in_update_vs_floor")
    assert all(out[k] > 0 for k in (*keys, *ratios, "sb3_sac_steps_per_s", "inference_p50_us", "inference_onnx_p50_us"))
    assert out["gsac2_update_matmuls"] > 0 and 0.5 < out["gsac2_update_matmul_gflop"] < 1.2  # 0.84 at paper sizes
    assert out["inference_matmuls"] == 8 and out["inference_matmul_floor_us"] > 0 and out["inference_vs_floor"] > 0
    assert out["inference_native_p50_us"] > 0 and out["inference_native_max_abs_diff"] < 1e-5
    assert 0 < out["env_step_ms"] < 1e3 / out["gsac2_steps_per_s"]  # timed inside the G-SAC-2 loop
    at_floor = 1e3 / (out["env_step_ms"] + out["gsac2_matmul_floor_ms"]) / out["sb3_sac_steps_per_s"]
    assert out["gsac2_vs_sb3_sac_at_floor"] == pytest.approx(at_floor)
    assert out["gsac2_vs_sb3_sac_at_floor_bf16"] > 0
    at_floor = 1e3 / (out["env_step_ms"] + out["gsac2_matmul_floor_numpy_ms"]) / out["sb3_sac_steps_per_s"]
    assert out["gsac2_vs_sb3_sac_at_floor_numpy"] == pytest.approx(at_floor)
    floor_ratio = out["gsac2_matmul_floor_ms"] / out["gsac2_matmul_floor_numpy_ms"]
    assert out["gsac2_floor_torch_vs_numpy"] == pytest.approx(floor_ratio)
    assert out["torch_blas"] and out["numpy_blas"]
    assert out["msac_compiled_steps_per_s"] > 0  # a C++ compiler is here, as CI's set-up makes sure
    compiled = out["msac_compiled_steps_per_s"]
    assert out["msac_compiled_vs_msac"] == pytest.approx(compiled / out["msac_steps_per_s"])
    g_compiled = out["gsac2_compiled_steps_per_s"]
    assert g_compiled > 0 and out["gsac2_compiled_vs_gsac2"] == pytest.approx(g_compiled / out["gsac2_steps_per_s"])
    assert out["gsac2_compiled_vs_sb3_sac"] == pytest.approx(g_compiled / out["sb3_sac_steps_per_s"])
    on_floor = out["gsac2_compiled_update_ms"] / out["gsac2_matmul_floor_ms"]
    assert out["gsac2_compiled_update_vs_floor"] == pytest.approx(on_floor)
    onednn = ("gsac2_onednn_steps_per_s", "gsac2_onednn_vs_sb3_sac", "gsac2_onednn_vs_gsac2")
    onednn += ("gsac2_matmul_floor_onednn_ms", "gsac2_floor_blas_vs_onednn", "gsac2_vs_sb3_sac_at_floor_onednn")
    if training._onednn_here():  # an AVX-512 CPU: the seventh side and the floor on oneDNN
        assert all(out[k] > 0 for k in onednn)
        assert out["gsac2_onednn_vs_gsac2"] == pytest.approx(out["gsac2_onednn_steps_per_s"] / out["gsac2_steps_per_s"])
        floor_ratio = out["gsac2_matmul_floor_ms"] / out["gsac2_matmul_floor_onednn_ms"]
        assert out["gsac2_floor_blas_vs_onednn"] == pytest.approx(floor_ratio)
    else:
        assert all(out[k] is None for k in onednn)
    monkeypatch.setattr(training, "measure", lambda *args: out)  # the table shows the same figures
    assert run_cli(["bench"], monkeypatch) == 0
    table = capsys.readouterr().out
    assert f"{out['gsac2_vs_sb3_sac_at_floor']:.2f}x" in table and f"{out['inference_p50_us']:.0f} us" in table
    assert f"{out['msac_compiled_vs_msac']:.2f}x eager M-SAC" in table
    assert f"{out['gsac2_compiled_vs_gsac2']:.2f}x eager G-SAC-2" in table
    assert f"{out['gsac2_compiled_update_ms']:.2f} ms; other bits" in table
    if out["gsac2_onednn_vs_gsac2"] is not None:
        assert f"{out['gsac2_onednn_vs_gsac2']:.2f}x on the BLAS" in table
    absent = dict(out, msac_compiled_steps_per_s=None, msac_compiled_vs_sb3_sac=None, msac_compiled_vs_msac=None)
    absent.update(gsac2_compiled_steps_per_s=None, gsac2_compiled_vs_sb3_sac=None, gsac2_compiled_vs_gsac2=None)
    absent.update(gsac2_compiled_update_ms=None, gsac2_compiled_update_vs_floor=None)
    absent.update(dict.fromkeys(onednn))
    monkeypatch.setattr(training, "measure", lambda *args: absent)
    assert run_cli(["bench"], monkeypatch) == 0
    table = capsys.readouterr().out
    assert table.count("not here (CPU, C++ compiler)") == 3 and "not here (needs AVX-512)" in table
    assert out["machine"]["cores"] >= 1 and out["machine"]["cpu"] and out["device"] == "cpu"
    assert run_cli(["bench", "--steps", "0"], monkeypatch) == 2
    assert "--steps and --threads must be >= 1" in capsys.readouterr().err
    assert run_cli(["bench", "--device", "tpu"], monkeypatch) == 2
    assert "--device must be cpu, cuda or cuda:N, got 'tpu'" in capsys.readouterr().err


def test_bench_eval_prints_a_ratio(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    import json

    args = ["bench-eval", "--episodes", "2", "--steps", "5", "--workers", "0", "--json"]
    assert run_cli(args, monkeypatch) == 0
    row = json.loads(capsys.readouterr().out)
    assert row["control_steps"] == 7 * 2 * 5 and 0 < row["ratio"] < 5
    assert row["same_episodes"] is True  # the bound replays the eval's own episodes, bit for bit
    assert run_cli(["bench-eval", "--suite", "trajectory"], monkeypatch) == 2


def test_progress_prints_plain_lines_off_a_terminal(monkeypatch: pytest.MonkeyPatch) -> None:
    """A redirected bar draws nothing until it ends; the plain lines say how far a long run is."""
    import io

    from rich.console import Console

    from tensegrity_bench.cli import progress

    monkeypatch.setattr(progress, "LINE_EVERY_S", 0.0)
    out = io.StringIO()
    with progress.progress_bar(Console(file=out, force_terminal=False), auto_refresh=False) as bar:
        job = bar.add_task("nominal: env steps", total=1000)
        bar.update(job, advance=250)
        bar.advance(job, 250)
    lines = [line for line in out.getvalue().splitlines() if line.startswith("nominal: env steps:")]
    assert lines[:2] == [
        "nominal: env steps: 250 / 1,000 (25 %), 0 s elapsed",
        "nominal: env steps: 500 / 1,000 (50 %), 0 s elapsed",
    ]


def _documented_commands() -> list[tuple[str, str, bool]]:
    """Every ``tbench ...`` in the READMEs: (file, command, whole) -- code-block lines are whole commands,
    inline code spans may only name a subcommand or an option (`tbench train --task`)."""
    import re

    found = []
    for name in ("README.md", "results/README.md", "results/v0/README.md"):
        text = (ROOT / name).read_text()
        for block in re.findall(r"^```[a-z]*\n(.*?)^```", text, re.S | re.M):
            lines = [line.split("  #")[0].strip() for line in block.splitlines() if line.startswith("tbench ")]
            found += [(name, line, True) for line in lines]
        found += [(name, " ".join(span.split()), False) for span in re.findall(r"`(tbench [^`]+)`", text)]
    return found


try:  # typer vendors click from 0.2x on; older ones use click itself
    from typer._click.exceptions import UsageError
except ImportError:  # pragma: no cover
    from click.exceptions import UsageError


def _parse(line: str, whole: bool = True) -> None:
    """Parse a command line against the CLI as click does before running it (raises UsageError)."""
    import shlex

    import typer.main

    # Prose marks optional parts as [--opt VALUE]: parse them as given.
    words = [w for w in shlex.split(line.replace("[", "").replace("]", "")) if w != "..."]  # "..." = and so on
    command, rest = typer.main.get_command(app), words[1:]
    while hasattr(command, "commands") and rest and rest[0] in command.commands:
        command = command.commands[rest.pop(0)]
    if hasattr(command, "commands"):  # a group alone (`tbench plot`): prose may name it
        assert not whole and not rest, f"`{line}` names no subcommand"
        return
    with contextlib.suppress(typer.Exit):  # --help and the like
        command.make_context(command.name, rest)


def test_every_documented_command_parses_against_the_cli() -> None:
    """The READMEs' commands use subcommands and options that exist (a docs check: none drifts)."""
    commands = _documented_commands()
    assert len(commands) > 60
    for name, line, whole in commands:
        try:
            try:
                _parse(line, whole)
            except UsageError as err:  # prose may name an option or a subcommand alone: they must exist
                message = err.format_message()
                if whole or not ("requires an argument" in message or message.startswith("Missing")):
                    raise
                if "requires an argument" in message:
                    _parse(f"{line} VALUE", whole)
        except UsageError as err:
            raise AssertionError(f"{name}: `{line}`: {err.format_message()}") from None
    with pytest.raises(UsageError, match="No such option"):
        _parse("tbench train --algo m-sac --no-such-option")
    with pytest.raises(UsageError, match="valid integer"):
        _parse("tbench train --algo m-sac --steps many")
