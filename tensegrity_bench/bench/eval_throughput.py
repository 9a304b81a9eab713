"""Evaluation throughput against the raw MuJoCo bound for the same episodes.

The bound is what bare MuJoCo does for *the same episodes*: the eval is run once in-process with
every robot's physics recorded (its state when the episode's first control step begins, then each
control step's commands and the model fields a perturbation may edit), and those episodes (settling
included) are replayed with the same ``mj_step2`` / ``mj_step`` / ``mj_step1`` calls and nothing
else, split over the same number of processes running at once (two processes on two cores do not
run twice as fast as one). The replay's final joint positions are compared with the eval's, bit for
bit. The eval side is ``evaluate`` end to end (worker start-up, resets, observations, batched policy
calls, metrics) on the same cells.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from tensegrity_bench._mujoco import mujoco
from tensegrity_bench.envs.robot import Robot, TorqueSpeedLimit
from tensegrity_bench.evaluation.evaluate import evaluate
from tensegrity_bench.evaluation.suites import get_suite
from tensegrity_bench.policy import Policy, PolicyMeta, save_policy

_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


@dataclass(frozen=True)
class EvalThroughput:
    """Control steps per second of both sides."""

    suite: str
    workers: int
    control_steps: int
    eval_steps_per_s: float
    raw_bound_steps_per_s: float
    same_episodes: bool  # every replayed episode ended in the eval's final joint positions, bit for bit

    @property
    def ratio(self) -> float:
        return self.eval_steps_per_s / self.raw_bound_steps_per_s


@dataclass
class _Episode:
    """One robot episode's physics: enough to replay it with bare MuJoCo calls."""

    bars: int
    xml: str  # the model it ran on (v0 and v1 models differ)
    substeps: int  # physics steps per control step
    state: np.ndarray  # mjSTATE_INTEGRATION before the first control step (settling included)
    ctrl: list[np.ndarray] = field(default_factory=list)
    stiffness: list[np.ndarray] = field(default_factory=list)
    gravity: list[np.ndarray] = field(default_factory=list)
    final_qpos: np.ndarray | None = None


class _Recorder:
    """Records every robot episode stepped while it observes (a :class:`Robot` observer)."""

    def __init__(self) -> None:
        self.episodes: list[_Episode] = []
        self._current: dict[int, _Episode] = {}

    def on_reset(self, robot: Robot) -> None:
        self._current.pop(id(robot), None)  # the next control step, settling included, starts an episode

    def before_step(self, robot: Robot, lengths: np.ndarray) -> None:
        episode = self._current.get(id(robot))
        if episode is None:
            state = np.empty(mujoco.mj_stateSize(robot.model, _STATE))
            mujoco.mj_getState(robot.model, robot.data, state, _STATE)
            episode = self._current[id(robot)] = _Episode(robot.bars, robot.morph.xml, robot.substeps, state)
            self.episodes.append(episode)
        episode.ctrl.append(np.array(lengths, dtype=float))
        episode.stiffness.append(robot.model.tendon_stiffness.copy())
        episode.gravity.append(robot.model.opt.gravity.copy())

    def after_step(self, robot: Robot) -> None:
        self._current[id(robot)].final_qpos = robot.data.qpos.copy()


@contextlib.contextmanager
def _recording() -> Iterator[list[_Episode]]:
    """Record every ``Robot`` episode stepped inside the block (through ``Robot.observed``)."""
    recorder = _Recorder()
    with Robot.observed(recorder):
        yield recorder.episodes


def _replay(episodes: list[_Episode]) -> tuple[float, bool]:
    """Seconds to replay ``episodes`` with bare MuJoCo calls, and whether each ends where the eval did.

    A model with the motors' torque-speed limit (v1) gets its per-substep force-limit update too:
    it is part of the physics, not of the env.
    """
    models = {xml: mujoco.MjModel.from_xml_string(xml) for xml in {e.xml for e in episodes}}
    datas = {xml: mujoco.MjData(model) for xml, model in models.items()}
    plans = []  # everything but the stepping is prepared before the clock starts
    for e in episodes:
        stiffness, gravity = np.array(e.stiffness), np.array(e.gravity)
        varying = bool((stiffness != stiffness[0]).any() or (gravity != gravity[0]).any())
        plans.append((e, np.array(e.ctrl), stiffness, gravity, varying))
    same = True
    elapsed = 0.0
    for e, ctrl, stiffness, gravity, varying in plans:
        model, data = models[e.xml], datas[e.xml]
        substeps = e.substeps
        limit = TorqueSpeedLimit.of(model)
        model.tendon_stiffness[:], model.opt.gravity[:] = stiffness[0], gravity[0]
        start = time.perf_counter()
        mujoco.mj_setState(model, data, e.state, _STATE)
        mujoco.mj_step1(model, data)
        for k in range(len(ctrl)):
            if varying:
                model.tendon_stiffness[:], model.opt.gravity[:] = stiffness[k], gravity[k]
            data.ctrl[:] = ctrl[k]
            if limit is not None:
                limit.step(model, data, substeps)
                continue
            mujoco.mj_step2(model, data)
            if substeps > 1:
                mujoco.mj_step(model, data, substeps - 1)
            mujoco.mj_step1(model, data)
        elapsed += time.perf_counter() - start
        if limit is not None:
            limit.release(model)
        same = same and e.final_qpos is not None and np.array_equal(data.qpos, e.final_qpos)
    return elapsed, same


def _raw_bound(episodes: list[_Episode], control_steps: int, processes: int) -> tuple[float, bool]:
    """Control steps/s of replaying all ``episodes`` on ``processes`` processes at once."""
    shares = [episodes[k::processes] for k in range(processes)]
    with mp.get_context("spawn").Pool(processes) as pool:
        results = pool.map(_replay, shares)
    return control_steps / max(seconds for seconds, _ in results), all(same for _, same in results)


def measure(suite_name: str = "nominal", episodes: int = 32, steps: int = 250, workers: int = 1) -> EvalThroughput:
    """Time ``evaluate`` on a suite (each cell cut to ``episodes`` x ``steps``) against the raw bound."""
    suite = get_suite(suite_name)
    suite = replace(suite, cells=tuple(replace(c, episodes=episodes, steps=steps) for c in suite.cells))
    torch.manual_seed(0)
    module = torch.nn.Sequential(torch.nn.Linear(38, 64), torch.nn.Tanh(), torch.nn.Linear(64, 6), torch.nn.Tanh())
    torch.set_num_threads(1)
    control_steps = sum(c.episodes * c.steps for c in suite.cells)
    with tempfile.TemporaryDirectory() as tmp:  # the workers load the policy file from here
        path = save_policy(module, Path(tmp) / "bench.pt", PolicyMeta("flat", "tracking", 3, "bench", "bench"))
        policies = {task: Policy(path) for task in suite.tasks()}
        with _recording() as recorded:  # in-process: the results, hence the episodes, do not depend on workers
            evaluate(suite, policies, workers=0)
        raw, same = _raw_bound(recorded, control_steps, workers + 1)
        start = time.perf_counter()
        evaluate(suite, policies, workers=workers)
        elapsed = time.perf_counter() - start
    return EvalThroughput(suite.name, workers, control_steps, control_steps / elapsed, raw, same)
