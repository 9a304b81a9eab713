"""Plugins: a user package's task, perturbation and suite reach every tbench command without editing this repo.

Each case runs tbench in a fresh interpreter, so the registrations stay out of this test process.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tensegrity_bench.policy import Policy

ROOT = Path(__file__).resolve().parents[1]
NOMINAL = ROOT / "baselines" / "v0" / "policies" / "nominal-commands.pt"

PLUGIN = '''
from tensegrity_bench.envs import register_task
from tensegrity_bench.envs.tasks import TurnCCW
from tensegrity_bench.evaluation.suites import Cell, Suite, register_suite
from tensegrity_bench.perturbations import Perturbation, register_perturbation


@register_task("spin")
class Spin(TurnCCW):
    """turn-ccw under a name of its own."""

    name = "spin"


class Heavy(Perturbation):
    def __init__(self, level):
        self.scale = level

    def reset(self, robot, rng):
        robot.model.opt.gravity[:] = robot.nominal_gravity * self.scale


@register_perturbation("heavy", levels=(1.5,), unit="x gravity")
def heavy(level):
    """Gravity scaled by the level."""
    return Heavy(level)


@register_suite("spin-demo")
def spin_demo():
    return Suite("spin-demo", 1, (Cell("spin", 3, "heavy", 1.5, episodes=2, steps=20),), "a plugin's suite")
'''


def _python(code: str, args: list[str], cwd: Path, **env: str) -> subprocess.CompletedProcess[str]:
    """``python -c CODE ARGS`` in a fresh interpreter, with no plugins or paths but ``env``'s."""
    environ = {k: v for k, v in os.environ.items() if k not in ("TBENCH_PLUGINS", "PYTHONPATH")} | env
    return subprocess.run(
        [sys.executable, "-c", code, *args], cwd=cwd, env=environ, capture_output=True, text=True, timeout=300
    )


def _tbench(args: list[str], cwd: Path, **env: str) -> subprocess.CompletedProcess[str]:
    code = "import sys; from tensegrity_bench.cli import main; sys.argv[0] = 'tbench'; main()"
    return _python(code, args, cwd, **env)


def _install(site: Path) -> None:
    """A minimal installed distribution with a tensegrity_bench.plugins entry point."""
    site.mkdir()
    (site / "spin_plugin.py").write_text(PLUGIN)
    dist = site / "spin_plugin-0.1.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: spin-plugin\nVersion: 0.1\n")
    (dist / "entry_points.txt").write_text("[tensegrity_bench.plugins]\nspin = spin_plugin\n")


def test_an_installed_plugin_reaches_info_train_and_eval(tmp_path: Path) -> None:
    site = tmp_path / "site"
    _install(site)
    info = _tbench(["info"], tmp_path, PYTHONPATH=str(site))
    assert info.returncode == 0, info.stderr
    for needle in ("spin", "heavy", "spin-demo", "spin_plugin", "loaded"):
        assert needle in info.stdout
    out = tmp_path / "r.json"  # eval: the default worker process builds the plugin's envs too
    run = _tbench(
        ["eval", str(NOMINAL), "--suite", "spin-demo", "--any-task", "--out", str(out)], tmp_path, PYTHONPATH=str(site)
    )
    assert run.returncode == 0, run.stderr
    cell = json.loads(out.read_text())["cells"][0]
    assert (cell["task"], cell["perturbation"], cell["level"], cell["episodes"]) == ("spin", "heavy", 1.5, 2)
    assert set(cell["metrics"]) >= {"yaw_rate_deg_s", "com_drift", "return"}  # a Turning subclass: its metrics
    args = ["train", "--algo", "m-sac", "--task", "spin", "--steps", "300", "--threads", "1"]
    args += ["--out", str(tmp_path / "t")]
    train = _tbench(args, tmp_path, PYTHONPATH=str(site))
    assert train.returncode == 0, train.stderr
    assert Policy(tmp_path / "t" / "policy.pt").meta.task == "spin"
    bare = _tbench(["train", "--task", "spin", "--out", str(tmp_path / "no")], tmp_path)  # without the plugin
    assert bare.returncode == 2
    assert "--task must be a registered task" in bare.stderr
    assert not (tmp_path / "no").exists()


def test_tbench_plugins_names_a_file_and_a_broken_plugin_is_one_warning(tmp_path: Path) -> None:
    (tmp_path / "spin_file.py").write_text(PLUGIN)
    (tmp_path / "broken.py").write_text("raise ImportError('needs a package that is not installed')\n")
    info = _tbench(["info"], tmp_path, TBENCH_PLUGINS="spin_file.py, broken.py")
    assert info.returncode == 0, info.stderr
    assert "spin-demo" in info.stdout
    assert "broken.py" in info.stdout
    assert "failed" in info.stdout
    assert info.stderr.strip().splitlines() == [
        "tensegrity_bench plugin 'broken.py' (broken.py) failed to import: "
        "ImportError: needs a package that is not installed"
    ]


PROBE_CHECK = """
import math
import numpy as np
from tensegrity_bench.envs import make

for probe, task in (("turn-ccw-deg", "turn-ccw"), ("turn-cw-deg", "turn-cw")):
    a, b = make(probe, bars=3).unwrapped, make(task, 0, bars=3).unwrapped  # the probe is a v0 task
    a.reset(seed=1)
    b.reset(seed=1)
    for action in np.random.default_rng(0).uniform(-1, 1, (30, 6)).astype(np.float32):
        yaw = b._yaw
        _, ra, _, _, ia = a.step(action)
        _, rb, _, _, ib = b.step(action)
        assert np.array_equal(ia["com_xy"], ib["com_xy"])  # the same physics and episode
        turned = b.task.direction * (ib["yaw"] - yaw)
        assert math.isclose(ia["reward_task"], ib["reward_task"] + (math.degrees(1.0) - 1.0) * turned, abs_tol=1e-9)
        assert ia["reward_ctrl"] == ib["reward_ctrl"]
print("ok")
"""


def test_the_turn_probe_scales_only_the_yaw_term(tmp_path: Path) -> None:
    run = _python(PROBE_CHECK, [], tmp_path, TBENCH_PLUGINS=str(ROOT / "baselines" / "v0" / "turn_probe.py"))
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "ok"


def test_import_is_light_and_side_effect_free() -> None:
    """`import tensegrity_bench` and the results readers import neither MuJoCo, torch nor matplotlib."""
    code = (
        "import os, sys; before = dict(os.environ); mask = os.umask(0o022); os.umask(mask)\n"
        "import tensegrity_bench, tensegrity_bench.leaderboard, tensegrity_bench.evaluation.results\n"
        "heavy = [m for m in ('mujoco', 'torch', 'matplotlib', 'numba') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "assert 'tensegrity_bench.plugins' not in sys.modules, 'plugins load on first registry lookup'\n"
        "assert dict(os.environ) == before and os.umask(mask) == mask, 'no import-time side effects'\n"
        "from tensegrity_bench.envs import TASKS\n"
        "assert 'tracking' in TASKS and 'tensegrity_bench.plugins' in sys.modules\n"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "TBENCH_PLUGINS")}
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=False)
    assert result.returncode == 0, result.stderr


def test_registries_share_one_unknown_name_error() -> None:
    from tensegrity_bench.envs import TASKS
    from tensegrity_bench.evaluation.suites import SUITES
    from tensegrity_bench.hardware.codec import CODECS
    from tensegrity_bench.perturbations import PERTURBATIONS

    for registry, kind in ((TASKS, "task"), (SUITES, "suite"), (CODECS, "codec"), (PERTURBATIONS, "perturbation")):
        with pytest.raises(ValueError, match=rf"^unknown {kind} 'nope'; known: "):
            registry.get_or_raise("nope")
    with pytest.raises(ValueError, match="already registered"):
        CODECS.add("mit", object)
