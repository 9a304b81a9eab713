"""Sim-vs-real: a hardware trial set beside simulated episodes of the same policy (paper Fig. 9),
and what in the trial's step log explains a gap.

The simulated side runs the hardware trial's policy and task in ``TensegrityEnv`` for the same
number of control steps from random resting poses; both sides report forward speed, yaw rate and
CoM drift, and the figure overlays the CoM paths, each rotated into its start frame (x forward).
A trial is one episode from one start: the report first says whether it lies inside the range of
the simulated episodes (from random starts) at all.

With the step log (``tbench hw eval`` writes it beside the results) the report measures what the
simulation does not have: commands the safety filter held back (clamp and slew limit: the share of
steps and the mean gap between commanded and sent lengths), control ticks without a complete MoCap
frame, the ticks' lateness and missed deadlines, and the fault that ended the trial. With the
robot's config it also simulates the policy *through the same safety filter*: if that simulation
stands still as the robot did, the filter, not the physics, explains the gap.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from tensegrity_bench.envs.perturbations import Perturbation
from tensegrity_bench.envs.robot import Robot
from tensegrity_bench.envs.tensegrity_env import TensegrityEnv
from tensegrity_bench.evaluation.results import Results
from tensegrity_bench.hardware.config import RobotConfig
from tensegrity_bench.hardware.safety import CommandFilter
from tensegrity_bench.policy import Policy

LIMITED_M = 1e-3  # m: a sent length this far from the commanded one was held back by the filter
FIGURES = ("forward_speed_m_s", "yaw_rate_deg_s", "com_drift_m")


def _start_frame(path: np.ndarray, yaw: float) -> np.ndarray:
    c, s = math.cos(-yaw), math.sin(-yaw)
    rel = path - path[0]
    return rel @ np.array([[c, s], [-s, c]])


def _figures(path: np.ndarray, seconds: float, yaw0: float, yaw1: float) -> dict[str, float]:
    rel = _start_frame(path, yaw0)
    return {
        "forward_speed_m_s": float(rel[-1, 0] / seconds),
        "yaw_rate_deg_s": float(math.degrees(yaw1 - yaw0) / seconds),
        "com_drift_m": float(np.linalg.norm(path[-1] - path[0])),
    }


class SafetyFilter(Perturbation):
    """The hardware's command filter (clamp, slew limit) between the policy and the simulated motors."""

    def __init__(self, config: RobotConfig, dt: float) -> None:
        self.filter = CommandFilter(config.length_min, config.length_max, config.slew_m_per_s, dt)

    def reset(self, robot: Robot, rng: np.random.Generator) -> None:
        self.filter.last = None

    def actuate(self, lengths: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        return self.filter(lengths)


def simulate(
    policy: Policy,
    env: TensegrityEnv,
    steps: int,
    episodes: int,
    seed: int = 0,
    on_episode: Callable[[int], None] | None = None,
) -> list[dict[str, Any]]:
    """Simulated episodes of ``policy`` in ``env`` lasting ``steps`` control steps (``on_episode(k)`` after each)."""
    out = []
    policy.bind(env)
    seconds = steps * env.robot.control_dt
    for k in range(episodes):
        obs, info = env.reset(seed=seed + k)
        yaw0, path = info["yaw"], [info["com_xy"]]
        for _ in range(steps):
            obs, _, terminated, _, info = env.step(policy.act_one(obs))
            path.append(info["com_xy"])
            if terminated:
                break
        p = np.asarray(path)
        out.append({"path": _start_frame(p, yaw0), **_figures(p, seconds, yaw0, info["yaw"])})
        if on_episode is not None:
            on_episode(k + 1)
    return out


def read_log(path: Path, dt: float, n_caps: int) -> dict[str, Any]:
    """What the trial's step log says the simulation does not have (see module docstring)."""
    lines = [json.loads(x) for x in path.read_text().splitlines() if x.strip()]
    if not lines:
        raise ValueError(f"step log {path} is empty")
    sent = [x for x in lines if x.get("sent_length") is not None]
    gaps = [
        float(np.max(np.abs(np.asarray(x["cmd_length"], dtype=float) - np.asarray(x["sent_length"], dtype=float))))
        for x in sent
        if None not in x["cmd_length"]
    ]
    late = np.array([float(x.get("late_ms", 0.0)) for x in lines])
    return {
        "steps": len(lines),
        "limited_share": float(np.mean([g > LIMITED_M for g in gaps])) if gaps else 0.0,
        "mean_gap_m": float(np.mean(gaps)) if gaps else 0.0,
        "mocap_missing_share": float(np.mean([len(x.get("mocap") or {}) < n_caps for x in lines])),
        "late_ms_p50": float(np.percentile(late, 50)),
        "late_ms_p95": float(np.percentile(late, 95)),
        "missed_deadlines": int(np.sum(late > 1000 * dt)),
        "fault": next((x["fault"] for x in lines if x.get("fault")), None),
    }


def explain(log: dict[str, Any] | None, numbers: dict[str, dict[str, Any]], dt: float) -> list[str]:
    """Plain sentences attributing the sim/real gap to what the log and the filtered simulation show."""
    low, high = numbers["simulation_range"]["com_drift_m"]
    drift = numbers["hardware"]["com_drift_m"]
    where = "inside" if low <= drift <= high else "outside"
    lines = [
        f"the trial's CoM drift {drift:.2f} m is {where} the simulated episodes' range [{low:.2f}, {high:.2f}] m"
        + (": one trial from one start, within what simulation does from random starts" if where == "inside" else "")
    ]
    if log is None:
        return [*lines, "no step log: run `tbench hw report --log PATH` with the trial's log to attribute the gap"]
    if log["limited_share"] > 0.2:
        lines.append(
            f"the safety filter held back the commands on {100 * log['limited_share']:.0f} % of steps "
            f"(mean gap {log['mean_gap_m']:.3f} m between commanded and sent lengths): the robot could not follow "
            "the policy, the unfiltered simulation could"
        )
    filtered = numbers.get("simulation_filtered")
    if filtered is not None:
        free, hw = numbers["simulation"], numbers["hardware"]
        gap, left = abs(free["com_drift_m"] - hw["com_drift_m"]), abs(filtered["com_drift_m"] - hw["com_drift_m"])
        closes = left <= 0.5 * gap  # the filter explains the gap when simulating through it closes at least half
        lines.append(
            f"simulated through the same filter the policy moves {filtered['com_drift_m']:.2f} m "
            f"(unfiltered {free['com_drift_m']:.2f} m, hardware {hw['com_drift_m']:.2f} m): "
            + ("the filter explains most of the gap" if closes else "the filter does not explain the gap")
        )
    if log["mocap_missing_share"] > 0.05:
        lines.append(
            f"{100 * log['mocap_missing_share']:.0f} % of control ticks had no complete MoCap frame "
            "(the policy saw held positions and stale velocities)"
        )
    if log["missed_deadlines"] or log["late_ms_p95"] > 0.25 * 1000 * dt:
        lines.append(
            f"ticks came late (p95 {log['late_ms_p95']:.1f} ms of a {1000 * dt:.0f} ms period, "
            f"{log['missed_deadlines']} missed deadlines): actions reached the motors later than in simulation"
        )
    if log["fault"]:
        lines.append(f"the trial ended on a fault: {log['fault']}")
    if len(lines) == 1:
        lines.append("the log shows no filtering, dropped frames or latency that would explain a gap")
    return lines


def report(
    hw_results: Results,
    figure: Path,
    episodes: int = 5,
    log: Path | None = None,
    config: RobotConfig | None = None,
    on_progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Compare a hardware trial with simulation; writes ``figure`` (PNG) and returns the numbers and the reasons.

    ``on_progress(line)`` hears of every simulated episode (a report of a long trial takes minutes).
    """

    def progress(side: str) -> Callable[[int], None] | None:
        if on_progress is None:
            return None
        return lambda k: on_progress(f"simulated {side} episode {k}/{episodes} ({steps} steps)")

    from matplotlib.figure import Figure

    cell = hw_results.cells[0]
    policy = Policy(hw_results.policy.path, native=hw_results.provenance.get("policy_runtime") == "native")
    kwargs: dict[str, Any] = {
        "task": cell.task,
        "bars": policy.meta.bars,
        "obs_mode": policy.meta.obs_mode,
        "version": cell.version,
    }
    env = TensegrityEnv(**kwargs)
    dt = env.robot.control_dt
    steps = max(cell.steps, 1)
    seconds = steps * dt
    hw_path = np.asarray(cell.path)
    assert cell.yaw_start is not None and cell.yaw_end is not None
    numbers: dict[str, Any] = {"hardware": _figures(hw_path, seconds, cell.yaw_start, cell.yaw_end)}
    sim = simulate(policy, env, steps, episodes, on_episode=progress("unfiltered"))
    env.close()
    numbers["simulation"] = {k: float(np.mean([s[k] for s in sim])) for k in FIGURES}
    numbers["simulation_range"] = {k: (float(min(s[k] for s in sim)), float(max(s[k] for s in sim))) for k in FIGURES}
    if config is not None:
        filtered_env = TensegrityEnv(**kwargs, perturbations=[SafetyFilter(config, dt)])
        filtered = simulate(policy, filtered_env, steps, episodes, on_episode=progress("filtered"))
        filtered_env.close()
        numbers["simulation_filtered"] = {k: float(np.mean([s[k] for s in filtered])) for k in FIGURES}
    log_numbers = read_log(log, dt, 2 * cell.bars) if log is not None else None
    fig = Figure(figsize=(5, 4), dpi=100)
    ax = fig.subplots()
    for k, s in enumerate(sim):
        ax.plot(s["path"][:, 0], s["path"][:, 1], color="#2050d6", alpha=0.5, label="simulation" if k == 0 else None)
    rel = _start_frame(hw_path, cell.yaw_start)
    ax.plot(rel[:, 0], rel[:, 1], color="#d62020", linewidth=2, label="twin" if hw_results.twin else "hardware")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title(f"{cell.task}: CoM paths over {seconds:.0f} s")
    ax.legend()
    figure.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(figure, metadata={"Software": None})
    return {
        **numbers,
        "log": log_numbers,
        "reasons": explain(log_numbers, numbers, dt),
        "episodes": episodes,
        "figure": str(figure),
    }
