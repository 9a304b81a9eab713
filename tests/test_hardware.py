"""Hardware adapter on python-can's virtual bus: codec, mapping, safety, watchdog, signals, twin loop, config."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import can
import numpy as np
import pytest
import torch

from tensegrity_bench.generator.cache import load_morphology
from tensegrity_bench.hardware.bus import MotorBus
from tensegrity_bench.hardware.codec import MITCodec, MITRanges, float_to_uint, uint_to_float
from tensegrity_bench.hardware.config import HardwareConfigError, load_config
from tensegrity_bench.hardware.mocap import MocapSource, UdpMocap, pack_frame, send_frame, unpack_frame
from tensegrity_bench.hardware.run import free_udp_port, hw_eval
from tensegrity_bench.hardware.safety import CommandFilter, Watchdog
from tensegrity_bench.policy import PolicyMeta, save_policy

from .test_cli import run_cli

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "robot.toml"
ACTUATORS = list(load_morphology(3).graph["actuators"])


def test_codec_round_trip_at_the_range_limits() -> None:
    codec, r = MITCodec(), MITRanges()
    for p, v, kp, kd, t in [
        (r.p_max, r.v_max, r.kp_max, r.kd_max, r.t_max),
        (-r.p_max, -r.v_max, 0.0, 0.0, -r.t_max),
        (0.3, -1.0, 20.0, 1.0, 0.5),
    ]:
        msg = codec.command(7, p, v, kp, kd, t)
        assert len(msg.data) == 8 and msg.arbitration_id == 7 and not msg.is_extended_id
        back = codec.decode_command(msg)
        steps = (2 * r.p_max / 65535, 2 * r.v_max / 4095, r.kp_max / 4095, r.kd_max / 4095, 2 * r.t_max / 4095)
        assert all(abs(a - b) <= s / 2 + 1e-12 for a, b, s in zip(back, (p, v, kp, kd, t), steps, strict=True))
    assert codec.decode_command(codec.command(1, 99.0, 0, 0, 0, 0))[0] == pytest.approx(r.p_max)  # clamped
    state = codec.decode(codec.reply(5, -r.p_max, r.v_max, 3.0))
    assert (
        state.motor_id == 5 and state.position == pytest.approx(-r.p_max) and state.velocity == pytest.approx(r.v_max)
    )
    assert state.torque == pytest.approx(3.0, abs=2 * r.t_max / 4095)
    assert bytes(codec.enter(3).data).hex() == "fffffffffffffffc"
    assert bytes(codec.exit(3).data).hex() == "fffffffffffffffd"
    assert bytes(codec.zero(3).data).hex() == "fffffffffffffffe"
    assert uint_to_float(float_to_uint(0.0, -1, 1, 12), -1, 1, 12) == pytest.approx(0.0, abs=1e-3)


def test_length_angle_mapping_both_ways() -> None:
    motor = load_config(EXAMPLE, ACTUATORS).motors[0]
    assert motor.angle_of(motor.l_zero) == 0.0
    assert motor.angle_of(motor.l_zero - 0.3) == pytest.approx(0.3 / motor.spool_radius)  # shorter: positive
    for length in (0.1, 0.45, 0.8):
        assert motor.length_of(motor.angle_of(length)) == pytest.approx(length)
    from dataclasses import replace

    rotor = replace(motor, rotor_angle=True, direction=-1.0)
    assert rotor.angle_of(0.4) == pytest.approx(-10.0 * (0.45 - 0.4) / 0.03)
    assert rotor.length_of(rotor.angle_of(0.7)) == pytest.approx(0.7)


def test_clamp_and_slew_limit() -> None:
    f = CommandFilter(0.1, 0.8, slew_m_per_s=0.5, dt=0.02)
    assert np.allclose(f(np.array([0.0, 0.9, 0.5])), [0.1, 0.8, 0.5])
    assert np.allclose(f(np.array([0.8, 0.1, 0.5])), [0.11, 0.79, 0.5])  # at most 0.01 m per 20 ms step


def test_watchdog_trips_on_stale_mocap_and_can_errors_and_stays_tripped() -> None:
    dog = Watchdog(stale_s=0.1)
    assert dog.check(10.0, 9.95, None) is None
    assert "MoCap stale" in dog.check(10.2, 10.0, None)
    assert "MoCap stale" in dog.check(10.3, 10.29, None)  # latched
    assert "CAN error: bus-off" in Watchdog(0.1).check(1.0, 1.0, "bus-off")
    assert "no frame yet" in Watchdog(0.1).check(1.0, None, None)


def test_motor_bus_on_the_virtual_bus_logs_and_holds() -> None:
    config = load_config(EXAMPLE, ACTUATORS)
    channel = f"tbench-test-{time.monotonic_ns()}"
    tx, rx = can.Bus(interface="virtual", channel=channel), can.Bus(interface="virtual", channel=channel)
    motors = MotorBus(config, tx, ACTUATORS)
    motors.enable()
    motors.command(np.full(6, 0.45))
    motors.hold()
    got = [rx.recv(timeout=1) for _ in range(18)]
    assert [bytes(m.data).hex() for m in got[:6]] == ["fffffffffffffffc"] * 6
    codec = MITCodec(config.ranges)
    assert codec.decode_command(got[6])[0] == pytest.approx(0.0, abs=1e-3)  # l_zero -> angle 0
    assert bytes(got[12].data) == bytes(got[6].data)  # hold repeats the last command
    sent, _ = motors.take_log()
    assert len(sent) == 18 and sent[0] == {"id": "0x001", "data": "fffffffffffffffc"}
    tx.shutdown()
    rx.shutdown()


def test_mocap_frames_round_trip_over_udp() -> None:
    markers = {10: np.array([0.1, 0.2, 0.3]), 11: np.array([-1.0, 0.0, 2.5])}
    stamp, back = unpack_frame(pack_frame(12.5, markers))
    assert stamp == 12.5 and all(np.allclose(back[k], v, atol=1e-6) for k, v in markers.items())
    assert unpack_frame(b"junk") is None
    port = free_udp_port()
    source = UdpMocap(port)
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        send_frame(s, ("127.0.0.1", port), 1.0, markers)
        send_frame(s, ("127.0.0.1", port), 2.0, {10: np.zeros(3)})
    time.sleep(0.05)
    assert source.latest()[0] == 2.0 and source.received is not None
    source.close()


def _policy(tmp: Path, obs_mode: str = "flat") -> Path:
    if obs_mode == "flat":
        module = torch.nn.Sequential(torch.nn.Linear(38, 6), torch.nn.Tanh())
    else:
        from tensegrity_bench.baselines.networks import GraphActor
        from tensegrity_bench.baselines.sac import ExportedGraphPolicy

        module = ExportedGraphPolicy(GraphActor(2))
    algo = "g-sac-2" if obs_mode == "graph" else "test"
    return save_policy(module, tmp / f"{obs_mode}.pt", PolicyMeta(obs_mode, "tracking", 3, algo, obs_mode))


@pytest.mark.parametrize("obs_mode", ["flat", "graph"])
def test_full_hw_eval_loop_against_the_twin(tmp_path: Path, obs_mode: str) -> None:
    log = tmp_path / "log.jsonl"
    results = hw_eval(_policy(tmp_path, obs_mode), EXAMPLE, "tracking", 2.0, twin=True, log_path=log)
    assert results.hardware and results.suite == "hardware" and results.timing is not None
    timing, cell = results.timing, results.cells[0]
    assert timing["steps"] == 100 and not cell.flagged
    assert timing["jitter_ms_p50"] < 5.0 and timing["missed_deadlines"] <= 5
    m = {k: v.mean for k, v in cell.metrics.items()}
    assert 2.0 < m["final_distance"] < 4.0 and m["speed_m_s"] < 1.0  # on the ground, near its start 3 m from the target
    lines = [json.loads(x) for x in log.read_text().splitlines()]
    assert len(lines) == 100 and lines[0]["can_tx"][0]["data"] == "fffffffffffffffc"
    assert all(len(x["mocap"]) == 6 for x in lines) and all(x["fault"] is None for x in lines)
    assert any(x["can_rx"] for x in lines)  # the twin answered
    assert results.provenance["policy_runtime"] == "torchscript"


def test_hw_eval_acts_through_the_native_runtime_when_asked(tmp_path: Path) -> None:
    results = hw_eval(_policy(tmp_path, "graph"), EXAMPLE, "tracking", 1.0, twin=True, log_path=tmp_path / "log.jsonl",
                      native=True)  # fmt: skip
    assert results.provenance["policy_runtime"] == "native"
    assert results.timing is not None and results.timing["steps"] == 50 and not results.cells[0].flagged


def test_stale_mocap_stops_the_trial_in_the_safe_state(tmp_path: Path, monkeypatch) -> None:
    from tensegrity_bench.hardware import twin as twin_module

    monkeypatch.setattr(twin_module, "MOCAP_HZ", 1.0)  # frames 1 s apart: older than stale_s = 0.1 s
    log = tmp_path / "log.jsonl"
    results = hw_eval(_policy(tmp_path), EXAMPLE, "tracking", 3.0, twin=True, log_path=log)
    flags = results.cells[0].flagged[0]["flags"]
    assert "MoCap stale" in flags[0] and results.timing is not None and results.timing["steps"] < 150
    last = json.loads(log.read_text().splitlines()[-1])
    assert last["sent_length"] is None and last["fault"].startswith("MoCap stale")
    assert last["can_tx"], "the safe state (hold) was commanded"


def test_a_signal_ends_the_trial_with_motors_safe(tmp_path: Path) -> None:
    stop = threading.Event()
    threading.Timer(0.6, stop.set).start()
    log = tmp_path / "log.jsonl"
    results = hw_eval(_policy(tmp_path), EXAMPLE, "tracking", 5.0, twin=True, log_path=log, stop=stop)
    assert results.cells[0].flagged[0]["flags"] == ["stopped by signal"]
    assert results.timing is not None and results.timing["steps"] < 100


def _bad(tmp: Path, old: str, new: str) -> Path:
    path = tmp / "robot.toml"
    text = EXAMPLE.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))
    return path


@pytest.mark.parametrize(
    ("old", "new", "needle"),
    [
        ('interface = "socketcan"', 'interface = "carrier-pigeon"', "can.interface 'carrier-pigeon' is unknown"),
        ('cable = "motor_1_5"', 'cable = "motor_9_9"', "no motor for cable motor_1_5"),
        ("id = 6", "id = 5", "motor id 5 is used by more than one motor"),
        ('"15" = 5', '"15" = 4', "no marker for end cap 5"),
        ("id = 1\n", "id = 4096\n", "motor[0].id must be less than or equal to 2047, got 4096"),
        ('on_fault = "hold"', 'on_fault = "panic"', "safety.on_fault must be 'hold' or 'disable'"),
        ("[safety]", "[saftey]", "saftey is not a robot.toml key (did you mean 'safety'?)"),
        ("slew_m_per_s =", "slew_m_per_sec =", "safety.slew_m_per_sec is not a robot.toml key (did you mean 'slew_m"),
        ("kd = 1.0\n", "kdd = 1.0\n", "].kdd is not a robot.toml key (did you mean 'kd'?)"),  # in a list
        ("[log]", "[telemetry]", "telemetry is not a robot.toml key (examples/robot.toml has them all)"),
        ("length_max = 0.8", "length_max = inf", "safety.length_max must be a finite number, got inf"),
        ("kp = 20.0", "kp = 5000.0", "motor[0].kp = 5000.0 exceeds codec.kp_max = 500.0"),
        ("kp = 20.0", "kp = nan", "motor[0].kp must be a finite number, got nan"),
        ("bars = 3 ", 'bars = "three" ', "robot.bars must be a valid integer, got 'three'"),
    ],
)
def test_bad_config_is_one_clear_error_before_anything_is_sent(
    tmp_path: Path, old: str, new: str, needle: str, monkeypatch, capsys
) -> None:
    path = _bad(tmp_path, old, new)
    with pytest.raises(HardwareConfigError):
        load_config(path, ACTUATORS)
    out = tmp_path / "res.json"
    code = run_cli(
        ["hw", "eval", str(_policy(tmp_path)), "--config", str(path), "--twin", "--out", str(out)], monkeypatch
    )
    err = capsys.readouterr().err
    assert code == 2 and needle in err and err.count("\n") == 1, err
    assert not out.exists()


def test_hw_cli_eval_zero_report_and_hardware_board(tmp_path: Path, monkeypatch, capsys) -> None:
    out = tmp_path / "hw.json"
    args = [
        "hw",
        "eval",
        str(_policy(tmp_path)),
        "--config",
        str(EXAMPLE),
        "--twin",
        "--duration",
        "1",
        "--out",
        str(out),
    ]
    monkeypatch.chdir(tmp_path)
    assert run_cli(args, monkeypatch) == 0
    assert json.loads(out.read_text())["hardware"] is True
    assert (tmp_path / "hw.log.jsonl").is_file() and not (tmp_path / "hw-log.jsonl").exists()  # beside the results
    capsys.readouterr()
    assert run_cli(args, monkeypatch) == 2  # the trial's results are kept
    assert "exists (results are never replaced silently)" in capsys.readouterr().err
    assert run_cli(["hw", "zero", "--config", str(EXAMPLE), "--dry-run"], monkeypatch) == 0
    assert "fffffffffffffffe" in capsys.readouterr().out
    figure = tmp_path / "svr.png"
    assert run_cli(["hw", "report", str(out), "--out", str(figure), "--episodes", "1"], monkeypatch) == 0
    printed = capsys.readouterr().out
    assert figure.read_bytes()[:4] == b"\x89PNG" and "forward_speed_m_s" in printed and "yaw_rate_deg_s" in printed
    root = tmp_path / "boards"
    assert run_cli(["submit", str(out), "--name", "twin-trial", "--root", str(root)], monkeypatch) == 2
    assert "digital-twin run" in capsys.readouterr().err and not root.exists()
    robot = json.loads(out.read_text()) | {"twin": False}  # the same trial as if run on the robot
    (tmp_path / "robot.json").write_text(json.dumps(robot))
    assert run_cli(["submit", str(tmp_path / "robot.json"), "--name", "trial", "--root", str(root)], monkeypatch) == 0
    assert (root / "hardware.csv").read_text().count("trial") >= 4
    assert run_cli(["eval", str(tmp_path / "flat.pt"), "--suite", "hardware"], monkeypatch) == 2
    assert "tbench hw eval" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        (None, "does not exist"),
        ('{"cells": [', "not a complete results JSON"),
        ("[1, 2]", "not a tbench results file"),
        ('{"hardware": true, "cells": []}', "is not a valid results file: suite is missing"),
        ('{"suite": "nominal", "cells": [{"task": "tracking"}]}', "is not a valid results file"),
        ("a simulated suite's results", "not a `tbench hw eval` result"),
    ],
)
def test_hw_report_refuses_bad_results_in_one_line(tmp_path: Path, monkeypatch, capsys, content, needle) -> None:
    results = tmp_path / "hw.json"
    if content == "a simulated suite's results":
        content = next((ROOT / "results").glob("nominal-*.json")).read_text()
    if content is not None:
        results.write_text(content)
    figure = tmp_path / "svr.png"
    assert run_cli(["hw", "report", str(results), "--out", str(figure)], monkeypatch) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1, err
    assert not figure.exists()


def test_a_can_error_trips_the_watchdog_and_ends_in_the_safe_state(tmp_path: Path, monkeypatch) -> None:
    from can.interfaces.virtual import VirtualBus

    real_send = VirtualBus.send
    start = time.monotonic()

    def flaky(self, msg, timeout=None):  # the adapter's command frames fail after 0.5 s; the twin's replies pass
        if msg.arbitration_id != 0 and time.monotonic() - start > 0.5:
            raise can.CanOperationError("Transmit buffer full")
        return real_send(self, msg, timeout)

    monkeypatch.setattr(VirtualBus, "send", flaky)
    log = tmp_path / "log.jsonl"
    results = hw_eval(_policy(tmp_path), EXAMPLE, "tracking", 3.0, twin=True, log_path=log)
    flags = results.cells[0].flagged[0]["flags"]
    assert flags[0].startswith("CAN error: Transmit buffer full")
    assert results.timing is not None and results.timing["steps"] < 150
    last = json.loads(log.read_text().splitlines()[-1])
    assert last["sent_length"] is None and last["fault"].startswith("CAN error")


def test_sigterm_ends_the_trial_with_motors_safe(tmp_path: Path) -> None:
    import os
    import signal

    def mine(signum: int, frame: object) -> None:  # the caller's own handler, which the trial must put back
        raise AssertionError("the trial's handler should have caught this SIGTERM")

    previous = signal.signal(signal.SIGTERM, mine)
    try:
        threading.Timer(0.6, os.kill, (os.getpid(), signal.SIGTERM)).start()
        log = tmp_path / "log.jsonl"
        results = hw_eval(_policy(tmp_path), EXAMPLE, "tracking", 5.0, twin=True, log_path=log)
        assert results.cells[0].flagged[0]["flags"] == ["stopped by signal"]
        assert signal.getsignal(signal.SIGTERM) is mine  # the previous handler is back
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_dry_run_sends_nothing_but_logs_frames(tmp_path: Path) -> None:
    config = load_config(EXAMPLE, ACTUATORS)
    channel = f"tbench-dry-{time.monotonic_ns()}"
    tx, rx = can.Bus(interface="virtual", channel=channel), can.Bus(interface="virtual", channel=channel)
    motors = MotorBus(config, tx, ACTUATORS, dry_run=True)
    motors.enable()
    motors.command(np.full(6, 0.5))
    assert rx.recv(timeout=0.1) is None
    assert len(motors.take_log()[0]) == 12
    tx.shutdown()
    rx.shutdown()


def test_a_silent_motor_trips_the_watchdog(tmp_path: Path) -> None:
    """Commands on a bus where nobody answers: the watchdog names the silent motors; answers clear it."""
    config = load_config(EXAMPLE, ACTUATORS)
    channel = f"tbench-silent-{time.monotonic_ns()}"
    tx, rx = can.Bus(interface="virtual", channel=channel), can.Bus(interface="virtual", channel=channel)
    motors = MotorBus(config, tx, ACTUATORS)
    assert motors.silent(time.monotonic(), 0.1) == []  # nothing commanded yet
    motors.command(np.full(6, 0.5))
    start = time.monotonic()
    motors.poll()
    assert motors.silent(start, 0.1) == []  # within the timeout
    assert motors.silent(start + 0.2, 0.1) == ACTUATORS  # nobody answered
    codec = MITCodec(config.ranges)
    for m in config.motors[:5]:  # all but one answer
        rx.send(codec.reply(m.can_id, 0.0, 0.0, 0.0))
    time.sleep(0.01)
    motors.poll()
    last = next(m.cable for m in config.motors[5:])
    motors.first_command = time.monotonic() - 1.0  # as if commanded a second ago
    assert motors.silent(time.monotonic(), 0.5) == [last]
    reason = Watchdog(0.1).check(1.0, 1.0, None, [last])
    assert reason is not None and f"motor of {last} silent" in reason
    tx.shutdown()
    rx.shutdown()


def test_a_trial_on_a_virtual_bus_is_marked_a_twin(tmp_path: Path) -> None:
    """Whatever answers on a virtual bus is not a robot: such results never count as hardware trials."""
    from tensegrity_bench.hardware.twin import DigitalTwin

    channel, port = f"tbench-vt-{time.monotonic_ns()}", free_udp_port()
    text = EXAMPLE.read_text().replace('interface = "socketcan"', 'interface = "virtual"')
    text = text.replace('channel = "can0"', f'channel = "{channel}"').replace("port = 9870 ", f"port = {port} ")
    path = tmp_path / "robot.toml"
    path.write_text(text)
    twin = DigitalTwin(load_config(path, ACTUATORS), channel=channel, mocap_port=port)  # `tbench hw sim-robot`
    twin.start()
    try:
        results = hw_eval(_policy(tmp_path), path, "tracking", 0.5, twin=False, log_path=tmp_path / "log.jsonl")
    finally:
        twin.stop()
    assert results.twin is True and not results.cells[0].flagged  # it answered, but it is no robot


def test_a_bus_that_cannot_open_is_one_error_line(tmp_path: Path, monkeypatch, capsys) -> None:
    config = _bad(tmp_path, 'channel = "can0"', 'channel = "tbench-missing0"')
    out = tmp_path / "res.json"
    code = run_cli(
        [
            "hw",
            "eval",
            str(_policy(tmp_path)),
            "--config",
            str(config),
            "--duration",
            "1",
            "--out",
            str(out),
            "--log",
            str(tmp_path / "log.jsonl"),
        ],
        monkeypatch,
    )
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: cannot open CAN bus socketcan:tbench-missing0") and err.count("\n") == 1
    assert not out.exists() and not (tmp_path / "log.jsonl").exists()


class _ReplayMocap(MocapSource):
    """A recorded stream of end caps, one frame per read (reset reads one, every step one)."""

    def __init__(self, frames: list[np.ndarray], markers: dict[int, int]) -> None:
        self.frames, self.markers = list(frames), markers

    def latest(self):
        caps = self.frames.pop(0)
        self.received = time.monotonic()
        return self.received, {m: caps[c] for m, c in self.markers.items()}


class _ReplayMotors(MotorBus):
    """A dry-run bus whose motors report the recorded cable lengths, one set per step."""

    def __init__(self, config, lengths: list[np.ndarray]) -> None:
        super().__init__(config, None, ACTUATORS, dry_run=True)
        self.lengths = list(lengths)

    def measured_lengths(self) -> np.ndarray:
        return self.lengths.pop(0)


@pytest.mark.parametrize("task", ["tracking", "turn-ccw"])
def test_the_hardware_env_rewards_and_info_equal_the_sims_on_one_state_stream(task: str) -> None:
    """One env step for both: the sim's caps and cable lengths replayed as MoCap and motor replies."""
    from dataclasses import replace

    from tensegrity_bench.envs.tensegrity_env import TensegrityEnv
    from tensegrity_bench.hardware.env import HardwareEnv

    # Standing still is judged on MoCap-estimated speeds on hardware (the sim has exact ones): not compared here.
    kwargs = {"stop_speed": -1.0} if task.startswith("turn") else {}
    sim = TensegrityEnv(task=task, **kwargs)
    actions = np.random.default_rng(4).uniform(-1, 1, (40, 6)).astype(np.float32)
    _, sim_start = sim.reset(seed=3, options={"offset": 0.3})
    frames, lengths, sim_steps = [sim.robot.caps().copy()], [], []
    for a in actions:
        _, reward, terminated, _, info = sim.step(a)
        frames.append(sim.robot.caps().copy())
        lengths.append(info["active_length"].copy())
        sim_steps.append((reward, terminated, info))
    # No clamping or slew limit between the policy and the motors: the sim has none either.
    config = replace(load_config(EXAMPLE, ACTUATORS), length_min=0.0, length_max=10.0, slew_m_per_s=1e6, stale_s=1.0)
    mocap, motors = _ReplayMocap(frames, config.markers), _ReplayMotors(config, lengths)
    hw = HardwareEnv(config, motors, mocap, task=task, **kwargs)
    _, hw_start = hw.reset(seed=3, options={"offset": 0.3})

    def same(a: dict, b: dict) -> None:
        assert a.keys() == b.keys()
        for key in a:
            assert np.allclose(a[key], b[key], rtol=0, atol=1e-9), key

    same(sim_start, hw_start)
    for a, (reward, terminated, info) in zip(actions, sim_steps, strict=True):
        _, hw_reward, hw_terminated, _, hw_info = hw.step(a)
        assert hw_reward == pytest.approx(reward, abs=1e-9)
        assert hw_terminated == terminated
        same(
            {k: v for k, v in info.items() if k != "termination"},
            {k: v for k, v in hw_info.items() if k != "termination"},
        )
        if terminated:
            break
    assert not mocap.frames or terminated
    assert any(abs(r) > 1e-3 for r, _, _ in sim_steps)  # the stream moved: the comparison has teeth


def test_hw_report_attributes_a_standstill_to_the_slew_limit(tmp_path: Path, monkeypatch, capsys) -> None:
    """The example config's 0.5 m/s slew limit holds a reference policy back on the twin; the report says so."""
    policy = ROOT / "baselines" / "v1" / "runs" / "m-sac-tracking-3bar-s0-300k" / "policy.pt"
    out = tmp_path / "hw.json"
    args = ["hw", "eval", str(policy), "--config", str(EXAMPLE), "--twin", "--duration", "2", "--out", str(out)]
    assert run_cli(args, monkeypatch) == 0
    capsys.readouterr()
    figure = tmp_path / "svr.png"
    report = ["hw", "report", str(out), "--out", str(figure), "--episodes", "1", "--config", str(EXAMPLE)]
    assert run_cli(report, monkeypatch) == 0
    printed = capsys.readouterr().out
    assert "simulation filtered" in printed and "safety filter held back the commands" in printed, printed
    from tensegrity_bench.hardware.report import read_log

    log = read_log(tmp_path / "hw.log.jsonl", 0.02, 6)
    assert log["steps"] == 100 and log["limited_share"] > 0.2 and log["fault"] is None
    assert run_cli(["hw", "report", str(out), "--log", str(tmp_path / "nope.jsonl")], monkeypatch) == 2
    assert "--log" in capsys.readouterr().err
    before = figure.read_bytes()
    assert run_cli(report, monkeypatch) == 2  # the figure is there: never replaced silently
    assert "figures are never replaced silently" in capsys.readouterr().err and figure.read_bytes() == before


def test_a_tripped_watchdog_refuses_the_next_reset() -> None:
    """After a fault the robot needs looking at: the env will not re-enable the motors on reset."""
    from dataclasses import replace

    from tensegrity_bench.hardware.env import HardwareEnv

    config = replace(load_config(EXAMPLE, ACTUATORS), stale_s=0.05)
    frame = np.array([node["rest_position"] for node in load_morphology(3).graph["nodes"]])
    mocap = _ReplayMocap([frame] * 3, config.markers)
    hw = HardwareEnv(config, _ReplayMotors(config, [np.full(6, 0.5)] * 3), mocap, task="tracking")
    hw.reset(seed=0)
    time.sleep(0.1)  # the last frame is now older than stale_s
    _, reward, terminated, _, info = hw.step(np.zeros(6, dtype=np.float32))
    assert terminated and reward == 0.0 and info["failure"].startswith("MoCap stale")
    with pytest.raises(RuntimeError, match="watchdog tripped"):
        hw.reset(seed=1)
