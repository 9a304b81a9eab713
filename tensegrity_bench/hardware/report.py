"""Sim-vs-real: a hardware trial set beside simulated episodes of the same policy (paper Fig. 9).

The simulated side runs the hardware trial's policy and task in ``TensegrityEnv`` for the same
duration from random resting poses; both sides report forward speed, yaw rate and CoM drift, and
the figure overlays the CoM paths, each rotated into its start frame (x forward).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from tensegrity_bench.envs.tensegrity_env import TensegrityEnv
from tensegrity_bench.evaluation.results import Results
from tensegrity_bench.policy import Policy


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


def simulate(policy: Policy, env: TensegrityEnv, steps: int, episodes: int, seed: int = 0) -> list[dict[str, Any]]:
    """Simulated episodes of ``policy`` in ``env`` lasting ``steps`` control steps."""
    out = []
    policy.bind(env)
    seconds = steps * env.robot.control_dt
    for k in range(episodes):
        obs, info = env.reset(seed=seed + k)
        yaw0, path = info["yaw"], [info["com_xy"]]
        for _ in range(steps):
            batch = {n: v[None] for n, v in obs.items()} if isinstance(obs, dict) else obs[None]
            obs, _, terminated, _, info = env.step(policy.act(batch)[0])
            path.append(info["com_xy"])
            if terminated:
                break
        p = np.asarray(path)
        out.append({"path": _start_frame(p, yaw0), **_figures(p, seconds, yaw0, info["yaw"])})
    return out


def report(hw_results: Results, figure: Path, episodes: int = 5) -> dict[str, Any]:
    """Compare a hardware trial with simulation; writes ``figure`` (PNG) and returns the numbers."""
    from matplotlib.figure import Figure

    cell = hw_results.cells[0]
    policy = Policy(hw_results.policy.path)
    env = TensegrityEnv(task=cell.task, bars=policy.meta.bars, obs_mode=policy.meta.obs_mode, version=cell.version)
    steps = max(cell.steps, 1)
    seconds = steps * env.robot.control_dt
    hw_path = np.asarray(cell.path)
    assert cell.yaw_start is not None and cell.yaw_end is not None
    hw = _figures(hw_path, seconds, cell.yaw_start, cell.yaw_end)
    sim = simulate(policy, env, steps, episodes)
    env.close()
    sim_mean = {k: float(np.mean([s[k] for s in sim])) for k in ("forward_speed_m_s", "yaw_rate_deg_s", "com_drift_m")}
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
    return {"hardware": hw, "simulation": sim_mean, "episodes": episodes, "figure": str(figure)}
