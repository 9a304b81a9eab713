"""``tbench view`` (MuJoCo's interactive viewer) and ``tbench rollout`` (a video of an episode)."""

from __future__ import annotations

import os
import re
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

from tensegrity_bench.atomic import atomic_path
from tensegrity_bench.cli.errors import UserError
from tensegrity_bench.envs import TASKS, make
from tensegrity_bench.generator.spec import MAX_BARS, MIN_BARS

VIDEO_FPS = 25  # every second control step of the 50 Hz env


def _bars_of(model: str) -> int:
    match = re.fullmatch(r"(?:prism)?(\d+)", model)
    bars = int(match.group(1)) if match else -1
    if not MIN_BARS <= bars <= MAX_BARS:
        raise UserError(f"MODEL must be prismN or N with N from {MIN_BARS} to {MAX_BARS}, got {model!r}")
    return bars


def view(model: Annotated[str, typer.Argument(help="prismN (or N), e.g. prism5.")] = "prism3") -> None:
    """Open MuJoCo's interactive viewer on a morphology at its home pose (needs a display)."""
    bars = _bars_of(model)
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        raise UserError("no display found (DISPLAY is unset): `tbench rollout` writes a video instead")
    import mujoco.viewer

    from tensegrity_bench._mujoco import mujoco
    from tensegrity_bench.generator.cache import load_morphology

    m = mujoco.MjModel.from_xml_string(load_morphology(bars).xml)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.viewer.launch(m, d)


def rollout(
    out: Annotated[
        Path, typer.Option("--out", "-o", help="Video file: .gif, or .mp4 (needs imageio-ffmpeg, the video extra).")
    ] = Path("rollout.gif"),
    task: Annotated[str, typer.Option(help="A registered task (`tbench info` lists them).")] = "tracking",
    bars: Annotated[int, typer.Option(help=f"Number of rods, {MIN_BARS}-{MAX_BARS}.")] = 3,
    policy: Annotated[
        str, typer.Option(help="'nominal' (hold the nominal lengths), 'random', or a policy file (.pt or .onnx).")
    ] = "nominal",
    seconds: Annotated[float, typer.Option(help="Episode length to record, s.")] = 4.0,
    seed: Annotated[int, typer.Option(help="Episode seed.")] = 0,
    width: Annotated[int, typer.Option(help="Frame width, px.")] = 480,
    height: Annotated[int, typer.Option(help="Frame height, px.")] = 360,
) -> None:
    """Record one episode from the tracking camera into a GIF or MP4 (a trained policy: --policy FILE)."""
    if task not in TASKS:
        raise UserError(f"--task must be one of {', '.join(TASKS)}, got {task!r}")
    if not MIN_BARS <= bars <= MAX_BARS:
        raise UserError(f"--bars must be a whole number from {MIN_BARS} to {MAX_BARS}, got {bars}")
    player = None
    if policy not in ("nominal", "random"):
        from tensegrity_bench.policy import Policy, PolicyError

        if not Path(policy).is_file():
            raise UserError(f"--policy must be 'nominal', 'random' or a policy file, got {policy!r}")
        try:
            player = Policy(policy)
        except PolicyError as err:
            raise UserError(str(err)) from None
    if not 0 < seconds <= 60:
        raise UserError(f"--seconds must be in (0, 60], got {seconds}")
    suffix = out.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise UserError(f"--out must end in .gif or .mp4, got {out.name!r}")
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise UserError(
                "MP4 needs imageio-ffmpeg: pip install 'tensegrity-bench[video]', or write a .gif"
            ) from None
    if not out.parent.is_dir():
        raise UserError(f"--out directory {out.parent} does not exist")

    import imageio.v3 as iio

    obs_mode = "flat" if player is None else player.meta.obs_mode
    env = make(task, bars=bars, obs_mode=obs_mode, render_mode="rgb_array", width=width, height=height)
    if player is not None:
        from tensegrity_bench.policy import PolicyError

        try:
            player.bind(env)
        except PolicyError as err:
            raise UserError(str(err)) from None
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    robot = env.unwrapped.robot  # type: ignore[attr-defined]
    nominal = robot.action_for_lengths(robot.nominal_length)
    frames: list[Any] = [env.render()]
    steps = round(seconds / robot.control_dt)
    for k in range(steps):
        if player is not None:
            action = player.act_one(obs)
        else:
            action = env.action_space.sample() if policy == "random" else nominal
        obs, _, terminated, truncated, _ = env.step(action)
        if k % 2 == 1:
            frames.append(env.render())
        if terminated or truncated:
            break
    env.close()
    with atomic_path(out, suffix=suffix) as tmp:
        if suffix == ".gif":
            iio.imwrite(tmp, np.stack(frames), duration=1000 / VIDEO_FPS, loop=0)
        else:
            iio.imwrite(tmp, np.stack(frames), fps=VIDEO_FPS, codec="libx264")
    typer.echo(f"wrote {out} ({len(frames)} frames, {len(frames) / VIDEO_FPS:.1f} s)")
