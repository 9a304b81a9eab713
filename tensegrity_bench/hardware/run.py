"""A hardware trial: policy -> HardwareEnv at 50 Hz -> results JSON in the eval format, marked hardware.

``twin=True`` runs the same loop against an in-process DigitalTwin on a private virtual CAN channel
and a loopback MoCap port. Ctrl-C and SIGTERM end the trial with the motors in the safe state.
"""

from __future__ import annotations

import datetime as dt
import os
import signal
import socket
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import can
import numpy as np

from tensegrity_bench import __version__
from tensegrity_bench.envs.observation import zero_observation
from tensegrity_bench.evaluation import metrics
from tensegrity_bench.evaluation.results import CellResult, PolicyRecord, Results, Summary
from tensegrity_bench.evaluation.suites import get_suite
from tensegrity_bench.generator.cache import load_morphology
from tensegrity_bench.hardware.bus import MotorBus, open_bus
from tensegrity_bench.hardware.config import RobotConfig, load_config
from tensegrity_bench.hardware.env import HardwareEnv, open_log
from tensegrity_bench.hardware.mocap import CsvMocap, MocapSource, UdpMocap
from tensegrity_bench.policy import Policy
from tensegrity_bench.provenance import provenance


def _first_line(err: Exception) -> str:
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@contextmanager
def stop_on_signals(stop: threading.Event) -> Iterator[None]:
    """SIGINT / SIGTERM set ``stop`` (the loop then puts the motors in the safe state)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    for s in old:
        signal.signal(s, lambda *_: stop.set())
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)


def hw_eval(
    policy_path: Path,
    config_path: Path,
    task: str,
    duration: float,
    twin: bool = False,
    dry_run: bool = False,
    log_path: Path | None = None,
    stop: threading.Event | None = None,
    native: bool = False,
) -> Results:
    """Run one trial and return its results record (see module docstring).

    ``native``: the policy in the native runtime (:mod:`tensegrity_bench.native_policy`); the
    results' provenance names the runtime that acted (``policy_runtime``).
    """
    policy = Policy(policy_path, native=native)
    probe = load_config(config_path)
    actuators = list(load_morphology(probe.bars).graph["actuators"])
    config = load_config(config_path, actuators)
    log_path = log_path or (Path(config.log) if config.log else None)
    if log_path is None:
        raise RuntimeError("no step log: give log_path (the config's [log] path is empty)")
    stop = stop or threading.Event()
    twin_obj = None
    channel, port = None, config.mocap_port
    if twin:
        from dataclasses import replace

        from tensegrity_bench.hardware.twin import DigitalTwin

        config = replace(config, interface="virtual", mocap_source="udp")
        channel, port = f"tbench-twin-{os.getpid()}-{id(stop)}", free_udp_port()
        twin_obj = DigitalTwin(config, channel=channel, mocap_port=port)
    try:
        bus = None if dry_run and not twin else open_bus(config, channel)
    except (can.CanError, OSError, ValueError) as err:
        if twin_obj is not None:
            twin_obj.stop()
        raise RuntimeError(f"cannot open CAN bus {config.interface}:{config.channel} ({_first_line(err)})") from None
    try:
        mocap: MocapSource = CsvMocap(Path(config.mocap_path)) if config.mocap_source == "csv" else UdpMocap(port)
    except OSError as err:
        if bus is not None:
            bus.shutdown()
        if twin_obj is not None:
            twin_obj.stop()
        raise RuntimeError(f"cannot open the MoCap source ({_first_line(err)})") from None
    log = open_log(log_path)
    motors = MotorBus(config, bus, actuators, dry_run=dry_run)
    env = HardwareEnv(config, motors, mocap, task=task, obs_mode=policy.meta.obs_mode, log=log)
    policy.bind(env)
    policy.act_one(zero_observation(env.observation_space))  # TorchScript's slow first call: not in the loop
    if twin_obj is not None:
        twin_obj.start()
    path, failure, stopped, steps = [], None, None, 0
    planned = round(duration / env.robot.control_dt)
    try:
        with stop_on_signals(stop):
            obs, info = env.reset(seed=0)
            start, yaw0 = info["com_xy"], info["yaw"]
            path.append(start)
            for _ in range(planned):
                if stop.is_set():
                    failure = "stopped by signal"
                    break
                obs, _, terminated, _, info = env.step(policy.act_one(obs))
                path.append(info["com_xy"])
                steps += 1
                if terminated:  # a fault, or the task's own stop (v1: success, standing still)
                    failure, stopped = info.get("failure"), info.get("termination")
                    break
    finally:
        env.close()
        log.close()
        mocap.close()
        if bus is not None:
            bus.shutdown()
        if twin_obj is not None:
            twin_obj.stop()
    return _results(
        policy,
        config,
        task,
        np.asarray(path),
        start,
        yaw0,
        info.get("yaw", yaw0),
        info.get("target_xy"),
        steps,
        planned if stopped else steps,
        env,
        failure,
        twin,
    )


def _results(
    policy: Policy,
    config: RobotConfig,
    task: str,
    path: np.ndarray,
    start: np.ndarray,
    yaw0: float,
    yaw1: float,
    target: np.ndarray | None,
    steps: int,
    window: int,
    env: HardwareEnv,
    failure: str | None,
    twin: bool,
) -> Results:
    # As in simulation, a task's own stop ends the motion, not the scoring window.
    seconds = max(window, 1) * env.robot.control_dt
    values = metrics.primitive_metrics(env.task, path, start, target, yaw0, yaw1, seconds)
    values["speed_m_s"] = float(np.linalg.norm(path[-1] - path[0]) / seconds)
    late = np.asarray(env.robot.timing) * 1000 if env.robot.timing else np.zeros(1)
    summaries = {k: Summary(float(v), float(v), float(v)) for k, v in values.items()}
    cell = CellResult(
        key=f"{task}/{config.bars}bar/none",
        task=task,
        bars=config.bars,
        perturbation="none",
        episodes=1,
        steps=steps,
        metrics=summaries,
        version=env.version,
        morphology={"source": env.robot.morphology.source, "sha256": env.robot.morphology.digest},
        flagged=[] if failure is None else [{"seed": 0, "flags": [failure]}],
        path=np.round(path, 4).tolist(),
        yaw_start=yaw0,
        yaw_end=yaw1,
    )
    timing = {
        "steps": steps,
        "jitter_ms_p50": float(np.percentile(late, 50)),
        "jitter_ms_p95": float(np.percentile(late, 95)),
        "jitter_ms_max": float(late.max()),
        "missed_deadlines": env.robot.missed,
    }
    return Results(
        suite="hardware", suite_version=get_suite("hardware").version,
        # A virtual bus reaches no robot: whatever answered on it (sim-robot) is a twin.
        hardware=True, twin=twin or config.interface == "virtual",
        tbench_version=__version__, created=dt.datetime.now(dt.UTC).isoformat(timespec="seconds"),
        provenance={**provenance(), "policy_runtime": policy.runtime}, policy=PolicyRecord.of(policy),
        timing=timing, cells=[cell],
    )  # fmt: skip
