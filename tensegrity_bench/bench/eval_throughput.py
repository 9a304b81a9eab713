"""Evaluation throughput against the raw MuJoCo bound for the same episodes.

The bound is what bare ``mujoco.mj_step`` does for the same control steps (20 physics steps each) on
the same models in the same number of processes running at once (the main process steps a share
too), measured, not assumed: two processes on two cores do not run twice as fast as one. The eval
side is ``evaluate`` end to end (worker start-up, resets, observations, batched policy calls,
metrics) on the same cells.
"""

from __future__ import annotations

import multiprocessing as mp
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np
import torch

from tensegrity_bench.evaluation.evaluate import evaluate
from tensegrity_bench.evaluation.suites import Suite, get_suite
from tensegrity_bench.morphology import load_morphology
from tensegrity_bench.policy import Policy, PolicyMeta, save_policy


@dataclass(frozen=True)
class EvalThroughput:
    """Control steps per second of both sides."""

    suite: str
    workers: int
    control_steps: int
    eval_steps_per_s: float
    raw_bound_steps_per_s: float

    @property
    def ratio(self) -> float:
        return self.eval_steps_per_s / self.raw_bound_steps_per_s


def _raw_rate(xml_and_substeps: list[tuple[str, int, float]], seconds: float) -> float:
    """Bare mj_step control steps/s of one process over the models, weighted by their share."""
    time_per_step = 0.0
    for xml, substeps, share in xml_and_substeps:
        model = mujoco.MjModel.from_xml_string(xml)
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
        rng = np.random.default_rng(0)
        n, start = 0, time.perf_counter()
        while time.perf_counter() - start < seconds * share:
            data.ctrl[:] = rng.uniform(0.1, 0.8, model.nu)
            mujoco.mj_step(model, data, substeps)
            n += 1
        time_per_step += share * (time.perf_counter() - start) / max(n, 1)
    return 1.0 / time_per_step


def _raw_bound(suite: Suite, processes: int, seconds: float = 3.0) -> float:
    """Sum of the raw rates of ``processes`` processes stepping at the same time."""
    total = sum(c.episodes * c.steps for c in suite.cells)
    models = []
    for bars in sorted({c.bars for c in suite.cells}):
        share = sum(c.episodes * c.steps for c in suite.cells if c.bars == bars) / total
        morph = load_morphology(bars)
        models.append((morph.xml, morph.spec.substeps, share))
    with mp.get_context("spawn").Pool(processes) as pool:
        return float(sum(pool.starmap(_raw_rate, [(models, seconds)] * processes)))


def measure(suite_name: str = "nominal", episodes: int = 32, steps: int = 250, workers: int = 1) -> EvalThroughput:
    """Time ``evaluate`` on a suite (each cell cut to ``episodes`` x ``steps``) against the raw bound."""
    suite = get_suite(suite_name)
    suite = replace(suite, cells=tuple(replace(c, episodes=episodes, steps=steps) for c in suite.cells))
    torch.manual_seed(0)
    module = torch.nn.Sequential(torch.nn.Linear(38, 64), torch.nn.Tanh(), torch.nn.Linear(64, 6), torch.nn.Tanh())
    torch.set_num_threads(1)
    raw = _raw_bound(suite, workers + 1)
    control_steps = sum(c.episodes * c.steps for c in suite.cells)
    with tempfile.TemporaryDirectory() as tmp:  # the workers load the policy file from here
        path = save_policy(module, Path(tmp) / "bench.pt", PolicyMeta("flat", "tracking", 3, "bench", "bench"))
        policy = Policy(path)
        start = time.perf_counter()
        evaluate(suite, {task: policy for task in suite.tasks()}, workers=workers)
        elapsed = time.perf_counter() - start
    return EvalThroughput(suite.name, workers, control_steps, control_steps / elapsed, raw)
