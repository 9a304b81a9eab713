"""A SAC run's checkpoint packed small enough for git: its actions instead of its replay buffer.

A run longer than a working session has to outlive its machine, but its checkpoint does not fit in
git: ``checkpoint/replay.npz`` holds every transition (~340 bytes a step at 3 bars, ~100 MB at
300k steps). Most of that is observations, which the env recomputes from the actions. :func:`pack`
keeps ``state.pt`` (networks, optimizers, RNG states), the actions (24 bytes a step at 3 bars), the
curve and snapshots, and a SHA-256 of the replay; :func:`unpack` steps a fresh env through those
actions, episode by episode with the training loop's seeds, and writes the replay buffer back.

The actions lie in chunks, ``actions/START-END.npz`` (steps START to END - 1), that never change
once written: packing a run again over its older pack keeps the older chunks and adds one for the
steps since, so git stores each action once however often a run is carried. A buffer smaller than
the run (a ring that has dropped its oldest steps) is rebuilt by replaying every chunk from step 0;
it packs as long as the older pack ends inside what the buffer still holds.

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
FORMAT = 2  # 1 held the actions in one actions.npz
CHUNKS = "actions"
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


def _chunk_name(start: int, end: int) -> str:
    return f"{start:08d}-{end:08d}.npz"


def _read_chunk(path: Path) -> np.ndarray:
    with np.load(path) as data:
        return data["actions"]


def _chunks(dest: Path, meta: dict[str, Any]) -> list[tuple[int, int]]:
    """The pack's chunks, checked to cover steps 0 to its step without a gap and to be on disk."""
    chunks = [(int(a), int(b)) for a, b in meta.get("chunks", [])]
    ends = [0] + [b for _, b in chunks]
    if [a for a, _ in chunks] != ends[:-1] or ends[-1] != meta["step"] or any(a >= b for a, b in chunks):
        raise rundir.RunDirError(f"{dest}: its chunks {chunks} do not cover steps 0 to {meta['step']} in order")
    missing = [_chunk_name(a, b) for a, b in chunks if not (dest / CHUNKS / _chunk_name(a, b)).is_file()]
    if missing:
        raise rundir.RunDirError(f"{dest}: chunk {CHUNKS}/{missing[0]} is missing")
    return chunks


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
    replay agree. ``dest`` may be an earlier pack of the same run, never anything else: its chunks
    are kept (checked against the buffer where it still holds their steps) and one chunk is added
    for the steps since; the folder is replaced whole, atomically.

    Raises:
        rundir.RunDirError: not a SAC run, no checkpoint, a ``dest`` that holds something other than
            a pack of this run, or steps that neither the buffer nor the older pack hold.
    """
    from tensegrity_bench.baselines.sac import SACConfig, replay_capacity

    config = rundir.read_config(run)
    if config["algo"] not in SAC_ALGOS:
        raise rundir.RunDirError(f"{run} is a {config['algo']} run; only SAC runs (g-sac, m-sac) can be packed")
    if not (run / "checkpoint" / "state.pt").is_file():
        raise rundir.RunDirError(f"{run} has no checkpoint to pack yet (one is written every --checkpoint-minutes)")
    old: dict[str, Any] | None = None
    if dest.exists():
        old = read_pack(dest) if (dest / MARKER).is_file() else None
        if old is None or old.get("run") != run.name:
            raise rundir.RunDirError(f"{dest} exists and is not a pack of {run.name}: choose another folder")
    capacity = replay_capacity(rundir.config_from_json(run, config, SACConfig))
    staging = dest.with_name(f".{dest.name}.tmp")
    try:  # a refused or failed pack leaves nothing behind
        step, pos, arrays = _copy_checkpoint(run, staging, capacity)
        held = len(arrays["rewards"])
        # the actions of steps step - held .. step - 1, in step order (ring rows from the oldest on)
        first = step - held
        actions = arrays["actions"][np.arange(first, step) % capacity] if held == capacity else arrays["actions"]
        chunks = _kept_chunks(dest, old, actions, first) if old is not None else []
        (staging / CHUNKS).mkdir()
        for a, b in chunks:
            shutil.copy2(dest / CHUNKS / _chunk_name(a, b), staging / CHUNKS / _chunk_name(a, b))
        done = chunks[-1][1] if chunks else 0
        if done < step:
            np.savez_compressed(staging / CHUNKS / _chunk_name(done, step), actions=actions[done - first :])
            chunks.append((done, step))
        meta = {
            "format": FORMAT,
            "run": run.name,
            "algo": config["algo"],
            "step": step,
            "pos": pos,
            "chunks": [list(c) for c in chunks],
            "replay_sha256": _digest(arrays),
            "packed_on": provenance(),
        }
        _copy_run_files(run, staging)
        (staging / "checkpoint" / "state.pt").rename(staging / "state.pt")
        shutil.rmtree(staging / "checkpoint")
        (staging / MARKER).write_text(json.dumps(meta, indent=1) + "\n")
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    rundir.replace_dir(staging, dest)
    return meta


def _copy_checkpoint(run: Path, staging: Path, capacity: int) -> tuple[int, int, dict[str, np.ndarray]]:
    """Copy ``run``'s checkpoint into ``staging/checkpoint`` until its state and replay agree: (step, pos, replay).

    A training run swaps in a new checkpoint every few minutes, so a copy may pair one checkpoint's
    state with another's replay; three tries, then :class:`rundir.RunDirError`.
    """
    held = step = pos = -1
    for _ in range(3):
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
        if held == min(step, capacity) and pos == step % capacity:
            return step, pos, arrays
    raise rundir.RunDirError(
        f"{run}: its replay buffer holds {held} steps up to row {pos}, which does not fit step {step} of a"
        f" {capacity}-step buffer (the checkpoint changed while it was copied, or is not this run's)"
    )


def _kept_chunks(dest: Path, old: dict[str, Any], actions: np.ndarray, first: int) -> list[tuple[int, int]]:
    """The older pack's chunks that a new pack keeps: all, if the buffer still holds the step they end at.

    Where the buffer also holds steps of those chunks, their actions must be the buffer's; a run that
    started over from step 0 (its buffer holding every step) replaces them all instead.
    """
    chunks = _chunks(dest, old)
    last = first + len(actions)
    if old["step"] > last:
        raise rundir.RunDirError(f"{dest} is at step {old['step']}, past the run's checkpoint at step {last}")
    same = True
    for a, b in chunks:
        lo = max(a, first)
        if lo < b:
            same = same and np.array_equal(
                _read_chunk(dest / CHUNKS / _chunk_name(a, b))[lo - a :], actions[lo - first : b - first]
            )
    if same and old["step"] >= first:
        return chunks
    if first == 0:
        return []  # every step is in the buffer: pack it afresh
    raise rundir.RunDirError(
        f"{dest}: its actions end at step {old['step']} and the buffer holds steps {first} to {last - 1}"
        + (" but differs from them" if not same else ": pack at least once every buffer's length of steps")
    )


def read_pack(dest: Path) -> dict[str, Any]:
    """packed.json of a pack folder (one-line error if it is not one)."""
    path = dest / MARKER
    if not path.is_file():
        raise rundir.RunDirError(f"{dest} is not a packed checkpoint (no {MARKER})")
    meta = json.loads(path.read_text())
    if meta.get("format") != FORMAT:
        raise rundir.RunDirError(
            f"{dest}: packed checkpoint format {meta.get('format')!r}, expected {FORMAT} (actions in {CHUNKS}/ chunks)"
        )
    return meta


def rebuild_replay(
    config: Any, actions: np.ndarray, on_progress: Callable[[int], None] | None = None
) -> tuple[ReplayBuffer, int]:
    """The replay buffer a SAC run with ``config`` filled by taking ``actions``; and its episode count.

    Steps a fresh training env exactly as :func:`tensegrity_bench.baselines.sac.train` does: every
    episode reset with that loop's seed, a new episode after each termination or truncation, into a
    buffer of the run's capacity (a ring that keeps the newest steps when the run is longer).
    """
    from tensegrity_bench.baselines.sac import episode_seed, replay_capacity
    from tensegrity_bench.envs import make

    env = make(config.task, config.version, bars=config.bars, morphology=config.morphology, **config.task_kwargs)
    buffer = ReplayBuffer.for_env(replay_capacity(config), env)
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
    chunks = _chunks(dest, meta)
    try:
        config = rundir.config_from_json(dest, json.loads((dest / rundir.MARKER).read_text()), SACConfig)
        actions = np.concatenate([_read_chunk(dest / CHUNKS / _chunk_name(a, b)) for a, b in chunks])
        state = torch.load(dest / "state.pt", weights_only=False, map_location="cpu")
        packed_episodes = int(state["episode"])
    except (OSError, ValueError, KeyError, RuntimeError, zipfile.BadZipFile, pickle.UnpicklingError) as err:
        raise rundir.RunDirError(f"{dest}: cannot read the pack ({type(err).__name__}: {err})") from None
    if len(actions) != meta["step"]:
        raise rundir.RunDirError(f"{dest}: its chunks hold {len(actions)} steps, {MARKER} says {meta['step']}")
    buffer, episodes = rebuild_replay(config, actions, on_progress)
    if buffer.pos != meta["pos"]:
        raise rundir.RunDirError(
            f"{dest}: the rebuilt buffer ends at row {buffer.pos}, the packed one at {meta['pos']}"
        )
    arrays = {name: getattr(buffer, name)[: buffer.size] for name in REPLAY_FIELDS}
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
