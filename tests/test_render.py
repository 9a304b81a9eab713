"""Offscreen rendering, `tbench rollout` videos and `tbench view` without a display."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import imageio.v3 as iio
import numpy as np
import pytest

from .test_cli import run_cli

ROOT = Path(__file__).resolve().parents[1]


def test_rgb_array_render_from_the_tracking_camera() -> None:
    env = gym.make("tbench/TurnCCW-v0", bars=3, render_mode="rgb_array", width=160, height=120)
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
    assert frame.std() > 5, "a blank frame"
    env.close()


def test_rollout_writes_a_gif(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "clip.gif"
    args = ["rollout", "--out", str(out), "--seconds", "0.2", "--width", "96", "--height", "72", "--policy", "random"]
    assert run_cli(args, monkeypatch) == 0
    frames = iio.imread(out, index=None)
    assert frames.shape[0] == 6 and frames.shape[1:3] == (72, 96)
    assert [p.name for p in tmp_path.iterdir()] == ["clip.gif"], "no temporary file left behind"


def test_rollout_plays_a_trained_policy_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    policy = ROOT / "baselines" / "v1" / "runs" / "g-sac-2-turn-ccw-3bar-s0" / "policy.pt"  # a graph policy
    out = tmp_path / "ccw.gif"
    args = ["rollout", "--task", "turn-ccw", "--policy", str(policy), "--seconds", "0.2", "--out", str(out)]
    assert run_cli([*args, "--width", "96", "--height", "72"], monkeypatch) == 0
    assert iio.imread(out, index=None).shape[0] == 6


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--task", "walk"], "--task must be one of"),
        (["--bars", "2"], "--bars must be a whole number"),
        (["--policy", "best"], "--policy must be"),
        (["--out", "clip.avi"], "--out must end in .gif or .mp4"),
        (["--out", "/nonexistent/dir/clip.gif"], "does not exist"),
        (["--seconds", "0"], "--seconds must be in"),
    ],
)
def test_rollout_bad_input(args: list[str], needle: str, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    assert run_cli(["rollout", *args], monkeypatch) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and needle in err and err.count("\n") == 1


def test_view_without_display_says_so(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert run_cli(["view", "prism5"], monkeypatch) == 2
    assert "no display found" in capsys.readouterr().err
    assert run_cli(["view", "prism99"], monkeypatch) == 2
    assert "MODEL must be prismN" in capsys.readouterr().err
