"""A SAC run's checkpoint packed small enough for git: its actions instead of its replay buffer.

A run longer than a working session has to outlive its machine, but its checkpoint does not fit in
git: ``checkpoint/replay.npz`` holds every transition (~340 bytes a step at 3 bars, ~100 MB at
300k steps). Most of that is observations, which the env recomputes from the actions. :func:`pack`
keeps ``state.pt`` (networks, optimizers, RNG states), the actions (24 bytes a step at 3 bars), the
curve and snapshots, and a SHA-256 of the replay; :func:`unpack` steps a fresh env through those
actions, episode by episode with the training loop's seeds, and writes the replay buffer back.

On the machine and library versions that trained the run, the rebuilt buffer has the same bytes
(the digest says so) and the resumed run equals one trained straight through. Elsewhere the env's
last bits may differ; the rebuilt transitions are still the env's own for those actions, so the
run goes on statistically, not bit for bit. ``carried.json`` in the run records each carry: the
machines on both sides and whether the buffer came back identical.
"""

from __future__ import annotations

import hashlib
import json
import pickle
import shutil
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from tensegrity_bench.baselines import rundir
from tensegrity_bench.baselines.replay import ReplayBuffer
from tensegrity_bench.provenance import provenance

MARKER = "packed.json"
HISTORY = "carried.json"  # one record per carry, kept in the run and in every later pack
FORMAT = 1
SAC_ALGOS = ("g-sac", "m-sac")
REPLAY_FIELDS = ("obs", "next_obs", "actions", "rewards", "terminated")


def _digest(arrays: dict[str, np.ndarray]) -> str:
    digest = hashlib.sha256()
    for name in REPLAY_FIELDS:
        digest.update(np.ascontiguousarray(arrays[name], dtype=np.float32).tobytes())
    return digest.hexdigest()


def _history(folder: Path) -> list[dict[str, Any]]:
    path = folder / HISTORY
    return json.loads(path.read_text()) if path.is_file() else []


def _copy_run_files(src: Path, dst: Path) -> None:
    """config.json, curve.csv, snapshots/ and the carry history: what a pack and a run share."""
    for name in (rundir.MARKER, "curve.csv", HISTORY):
        if (src / name).is_file():
            shutil.copy2(src / name, dst / name)
    if (src / "snapshots").is_dir():
        shutil.copytree(src / "snapshots", dst / "snapshots")


def pack(run: Path, dest: Path) -> dict[str, Any]:
    """Write ``run``'s checkpoint to the folder ``dest`` without its observations; returns packed.json.

    ``run`` may be training meanwhile: its checkpoint is copied first and used only if its state and
    replay agree. ``dest`` may be an earlier pack of the same run (replaced whole, atomically), never
    anything else.

    Raises:
        rundir.RunDirError: not a SAC run, no checkpoint, a buffer that has dropped early steps, or a
            ``dest`` that holds something other than a pack of this run.
    """
    config = rundir.read_config(run)
    if config["algo"] not in SAC_ALGOS:
        raise rundir.RunDirError(f"{run} is a {config['algo']} run; only SAC runs (g-sac, m-sac) can be packed")
    if not (run / "checkpoint" / "state.pt").is_file():
        raise rundir.RunDirError(f"{run} has no checkpoint to pack yet (one is written every --checkpoint-minutes)")
    if dest.exists():
        old = dest / MARKER
        if not old.is_file() or json.loads(old.read_text()).get("run") != run.name:
            raise rundir.RunDirError(f"{dest} exists and is not a pack of {run.name}: choose another folder")
    staging = dest.with_name(f".{dest.name}.tmp")
    held = step = -1
    for _ in range(3):  # a training run swaps in a new checkpoint every few minutes: copy until both files agree
        if staging.exists():
            shutil.rmtree(staging)
        staging.mkdir(parents=True)
        try:
            shutil.copytree(run / "checkpoint", staging / "checkpoint")
            step = int(torch.load(staging / "checkpoint" / "state.pt", weights_only=False, map_location="cpu")["step"])
            with np.load(staging / "checkpoint" / "replay.npz") as data:
                arrays = {name: data[name] for name in REPLAY_FIELDS}
                pos = int(data["pos"])
        except (OSError, KeyError, ValueError):
            continue
        held = len(arrays["rewards"])
        if held == step:
            break
    else:
        shutil.rmtree(staging)
        raise rundir.RunDirError(
            f"{run}: its replay buffer holds {held} of {step} steps (a buffer smaller than the run drops its"
            " oldest, or the checkpoint changed while it was copied), so its actions cannot rebuild it"
        )
    meta = {
        "format": FORMAT,
        "run": run.name,
        "algo": config["algo"],
        "step": step,
        "pos": pos,
        "replay_sha256": _digest(arrays),
        "packed_on": provenance(),
    }
    _copy_run_files(run, staging)
    (staging / "checkpoint" / "state.pt").rename(staging / "state.pt")
    shutil.rmtree(staging / "checkpoint")
    np.savez_compressed(staging / "actions.npz", actions=arrays["actions"])
    (staging / MARKER).write_text(json.dumps(meta, indent=1) + "\n")
    rundir.replace_dir(staging, dest)
    return meta


def read_pack(dest: Path) -> dict[str, Any]:
    """packed.json of a pack folder (one-line error if it is not one)."""
    path = dest / MARKER
    if not path.is_file():
        raise rundir.RunDirError(f"{dest} is not a packed checkpoint (no {MARKER})")
    meta = json.loads(path.read_text())
    if meta.get("format") != FORMAT:
        raise rundir.RunDirError(f"{dest}: packed checkpoint format {meta.get('format')!r}, expected {FORMAT}")
    return meta


def rebuild_replay(
    config: Any, actions: np.ndarray, on_progress: Callable[[int], None] | None = None
) -> tuple[ReplayBuffer, int]:
    """The replay buffer a SAC run with ``config`` filled by taking ``actions``; and its episode count.

    Steps a fresh training env exactly as :func:`tensegrity_bench.baselines.sac.train` does: every
    episode reset with that loop's seed, a new episode after each termination or truncation.
    """
    from tensegrity_bench.baselines.sac import episode_seed
    from tensegrity_bench.envs import make

    env = make(config.task, config.version, bars=config.bars, morphology=config.morphology, **config.task_kwargs)
    buffer = ReplayBuffer.for_env(len(actions), env)
    episode = 0
    obs, _ = env.reset(seed=episode_seed(config.seed, episode))
    for i, action in enumerate(actions):
        next_obs, reward, terminated, truncated, _ = env.step(action)
        buffer.add(obs, action, float(reward), next_obs, terminated)
        obs = next_obs
        if terminated or truncated:
            episode += 1
            obs, _ = env.reset(seed=episode_seed(config.seed, episode))
        if on_progress is not None and (i + 1) % 1000 == 0:
            on_progress(i + 1)
    env.close()
    return buffer, episode


def unpack(dest: Path, run: Path, on_progress: Callable[[int], None] | None = None) -> dict[str, Any]:
    """Rebuild the run directory ``run`` (with its checkpoint) from the pack ``dest``; returns the carry record.

    ``run`` must not exist or be empty; it appears whole at the end (built beside it first).

    Raises:
        rundir.RunDirError: ``dest`` is not a readable pack, or ``run`` is not new or empty.
    """
    from tensegrity_bench.baselines.sac import SACConfig

    meta = read_pack(dest)
    if run.exists() and (not run.is_dir() or any(run.iterdir())):
        raise rundir.RunDirError(f"{run} exists and is not empty; unpack into a new folder")
    try:
        config = rundir.config_from_json(dest, json.loads((dest / rundir.MARKER).read_text()), SACConfig)
        with np.load(dest / "actions.npz") as data:
            actions = data["actions"]
        state = torch.load(dest / "state.pt", weights_only=False, map_location="cpu")
        packed_episodes = int(state["episode"])
    except (OSError, ValueError, KeyError, RuntimeError, zipfile.BadZipFile, pickle.UnpicklingError) as err:
        raise rundir.RunDirError(f"{dest}: cannot read the pack ({type(err).__name__}: {err})") from None
    if len(actions) != meta["step"]:
        raise rundir.RunDirError(f"{dest}: actions.npz holds {len(actions)} steps, packed.json says {meta['step']}")
    buffer, episodes = rebuild_replay(config, actions, on_progress)
    buffer.pos = meta["pos"]
    arrays = {name: getattr(buffer, name) for name in REPLAY_FIELDS}
    record = {
        "step": meta["step"],
        "bit_identical": _digest(arrays) == meta["replay_sha256"],
        "episodes": episodes,
        "packed_episodes": packed_episodes,
        "packed_on": meta["packed_on"],
        "unpacked_on": provenance(),
    }
    staging = run.with_name(f".{run.name}.tmp")
    if staging.exists():
        shutil.rmtree(staging)
    (staging / "checkpoint").mkdir(parents=True)
    _copy_run_files(dest, staging)
    shutil.copy2(dest / "state.pt", staging / "checkpoint" / "state.pt")
    buffer.save(staging / "checkpoint" / "replay.npz")
    (staging / HISTORY).write_text(json.dumps([*_history(dest), record], indent=1) + "\n")
    if run.exists():
        run.rmdir()
    staging.rename(run)
    return record
