"""``tbench hw``: run policies on the physical robot (or its digital twin)."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from tensegrity_bench.cli.errors import UserError, check_new_file, check_writable_dir
from tensegrity_bench.evaluation.suites import PRIMITIVES

if TYPE_CHECKING:
    from tensegrity_bench.hardware.config import RobotConfig

app = typer.Typer(help="Hardware adapter: CAN motors, MoCap input, safety, a digital twin.", no_args_is_help=True)
TASKS = PRIMITIVES


def _config(path: Path) -> RobotConfig:
    from tensegrity_bench.generator.cache import load_morphology
    from tensegrity_bench.hardware.config import HardwareConfigError, load_config

    try:
        probe = load_config(path)
        return load_config(path, list(load_morphology(probe.bars).graph["actuators"]))
    except HardwareConfigError as err:
        raise UserError(str(err)) from None


@app.command("eval")
def hw_eval_cmd(
    policy: Annotated[Path, typer.Argument(help="Policy file (TorchScript + tbench.json).")],
    config: Annotated[Path, typer.Option(help="robot.toml (see examples/robot.toml).")] = Path("robot.toml"),
    task: Annotated[str, typer.Option(help=f"One of {', '.join(TASKS)}.")] = "tracking",
    duration: Annotated[float, typer.Option(help="Trial length, s.")] = 10.0,
    twin: Annotated[bool, typer.Option(help="Run against an in-process digital twin on a virtual bus.")] = False,
    dry_run: Annotated[bool, typer.Option(help="Send nothing on the bus (frames are still logged).")] = False,
    out: Annotated[Path | None, typer.Option(help="Results JSON (default results/hardware-<policy>.json).")] = None,
    log: Annotated[
        Path | None,
        typer.Option(help="JSON-lines step log (default: the config's log.path, else beside the results file)."),
    ] = None,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing results file.")] = False,
    native: Annotated[
        bool,
        typer.Option(
            help="Act through the native runtime (G-SAC and M-SAC files; no torch per step, float-rounding apart)."
        ),
    ] = False,
) -> None:
    """Run a policy at 50 Hz on the robot, with timing statistics; writes a results JSON marked hardware."""
    from tensegrity_bench.evaluation.results import write_results
    from tensegrity_bench.hardware.run import hw_eval
    from tensegrity_bench.policy import Policy, PolicyError

    if task not in TASKS:
        raise UserError(f"--task must be one of {', '.join(TASKS)}, got {task!r}")
    if not 0 < duration <= 3600:
        raise UserError(f"--duration must be in (0, 3600] s, got {duration}")
    robot = _config(config)
    try:
        name = Policy(policy, native=native).meta.name or policy.stem
    except PolicyError as err:
        raise UserError(str(err)) from None
    out = out or Path("results") / f"hardware-{name}{'-twin' if twin else ''}.json"
    check_new_file(out, overwrite, "results")
    check_writable_dir(out.parent, "--out")
    if log is None and not robot.log:  # hw_eval takes the config's [log] path where it names one
        log = out.with_name(out.stem + ".log.jsonl")
    try:
        results = hw_eval(policy, config, task, duration, twin=twin, dry_run=dry_run, log_path=log, native=native)
    except (PolicyError, RuntimeError) as err:
        raise UserError(str(err)) from None
    out.parent.mkdir(parents=True, exist_ok=True)
    write_results(results, out)
    t = results.timing or {}
    cell = results.cells[0]
    shown = ", ".join(f"{k} {v.floats()[0]:.3g}" for k, v in cell.metrics.items())
    typer.echo(
        f"{t['steps']} steps, jitter p50 {t['jitter_ms_p50']:.2f} ms p95 {t['jitter_ms_p95']:.2f} ms, "
        f"{t['missed_deadlines']} missed deadlines; {shown}"
    )
    if cell.flagged:
        typer.echo(f"ended early: {cell.flagged[0]['flags'][0]}")
    typer.echo(f"wrote {out}")


@app.command("zero")
def hw_zero_cmd(
    config: Annotated[Path, typer.Option(help="robot.toml.")] = Path("robot.toml"),
    dry_run: Annotated[bool, typer.Option(help="Send nothing.")] = False,
) -> None:
    """Set every driver's zero at its current position: do it with each cable at its config l_zero."""
    from tensegrity_bench.generator.cache import load_morphology
    from tensegrity_bench.hardware.bus import MotorBus, open_bus

    cfg = _config(config)
    bus = None if dry_run else open_bus(cfg)
    motors = MotorBus(cfg, bus, list(load_morphology(cfg.bars).graph["actuators"]), dry_run=dry_run)
    motors.zero()
    sent, _ = motors.take_log()
    if bus is not None:
        bus.shutdown()
    typer.echo(json.dumps(sent))


@app.command("sim-robot")
def hw_sim_robot_cmd(
    config: Annotated[Path, typer.Option(help="robot.toml (its can channel and mocap port are used).")] = Path(
        "robot.toml"
    ),
    seconds: Annotated[float, typer.Option(help="Run this long (0: until Ctrl-C).")] = 0.0,
) -> None:
    """A digital twin on the config's CAN bus and MoCap port: answers motor frames, streams MoCap at 100 Hz."""
    from tensegrity_bench.hardware.run import stop_on_signals
    from tensegrity_bench.hardware.twin import DigitalTwin

    cfg = _config(config)
    stop = threading.Event()
    with DigitalTwin(cfg) as twin, stop_on_signals(stop):
        typer.echo(f"twin on {cfg.interface}:{cfg.channel}, MoCap to udp://127.0.0.1:{cfg.mocap_port}")
        end = time.monotonic() + seconds if seconds > 0 else float("inf")
        while not stop.is_set() and time.monotonic() < end:
            time.sleep(0.05)
        typer.echo(f"answered {twin.frames_answered} motor frames")


@app.command("report")
def hw_report_cmd(
    results: Annotated[Path, typer.Argument(help="A results JSON from `tbench hw eval`.")],
    out: Annotated[Path, typer.Option(help="Figure (PNG).")] = Path("runs/figures/sim_vs_real.png"),
    episodes: Annotated[int, typer.Option(help="Simulated episodes to compare with.")] = 5,
    overwrite: Annotated[bool, typer.Option(help="Replace an existing figure.")] = False,
    log: Annotated[
        Path | None, typer.Option(help="The trial's step log (default: <results>.log.jsonl beside it, if there).")
    ] = None,
    config: Annotated[
        Path | None, typer.Option(help="The robot.toml of the trial: also simulate through its safety filter.")
    ] = None,
) -> None:
    """Set a hardware trial beside simulation of the same policy and say what in its log explains a gap."""
    from tensegrity_bench.evaluation.results import ResultsError, read_results
    from tensegrity_bench.hardware.report import report
    from tensegrity_bench.policy import PolicyError

    try:
        data = read_results(results)
    except ResultsError as err:
        raise UserError(str(err)) from None
    if not data.hardware or not data.cells or data.cells[0].yaw_start is None or data.cells[0].path is None:
        raise UserError(f"{results} is not a `tbench hw eval` result")
    if episodes < 1:
        raise UserError(f"--episodes must be >= 1, got {episodes}")
    beside = results.with_name(results.stem + ".log.jsonl")
    if log is None and beside.is_file():
        log = beside
    elif log is not None and not log.is_file():
        raise UserError(f"--log {log} does not exist")
    robot = _config(config) if config is not None else None
    check_new_file(out, overwrite, "figures")
    check_writable_dir(out.parent, "--out")
    try:
        numbers = report(data, out, episodes, log, robot, on_progress=lambda line: typer.echo(line, err=True))
    except (PolicyError, ValueError) as err:
        raise UserError(str(err)) from None
    sides = ["hardware", "simulation", *(["simulation_filtered"] if robot is not None else [])]
    typer.echo(f"{'':18s} " + " ".join(f"{side.replace('_', ' '):>22s}" for side in sides))
    for name in ("forward_speed_m_s", "yaw_rate_deg_s", "com_drift_m"):
        typer.echo(f"{name:18s} " + " ".join(f"{numbers[side][name]:22.4f}" for side in sides))
    for reason in numbers["reasons"]:
        typer.echo(f"- {reason}")
    typer.echo(f"wrote {out}")
