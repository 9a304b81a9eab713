"""A training run's directory: config.json, curve.csv, checkpoints, policy.pt; shared by every algorithm.

Layout of ``DIR``:
    config.json      the full config (algorithm, task, bars, seed, hyper-parameters, tbench version)
    curve.csv        one row per finished episode (step, wall_time_s, episodic_return, ...) and per eval
    checkpoint/      the latest checkpoint (written to a temporary folder, then renamed into place)
    policy.pt        the exported policy file (see tensegrity_bench.policy)
    .lock            held (flock) by the ``tbench train`` that trains the run, with its pid
"""

from __future__ import annotations

import contextlib
import csv
import json
import os
import shutil
from collections.abc import Iterator
from dataclasses import asdict
from pathlib import Path
from typing import Annotated, Any

from pydantic import Field, ValidationError

from tensegrity_bench.atomic import atomic_path
from tensegrity_bench.generator.spec import MAX_BARS, MIN_BARS
from tensegrity_bench.validation import problem, strict_dataclass

# Field types of the training configs beside pydantic's PositiveInt & co.: config.json is read back
# through them (config_from_json).
Bars = Annotated[int, Field(ge=MIN_BARS, le=MAX_BARS)]
Layers = Annotated[int, Field(ge=1, le=3)]
Fraction = Annotated[float, Field(ge=0, le=1)]

CURVE_FIELDS = (
    "step",
    "wall_time_s",
    "episodic_return",
    "episode_length",
    "eval_return",
    "sps",
    "loss_q",
    "loss_pi",
    "alpha",
)
MARKER = "config.json"


class RunDirError(ValueError):
    """A run directory that cannot be used (one-line message)."""


def write_config(run: Path, config: Any) -> None:
    """Create ``run`` and write config.json (refuses a directory that already holds a run)."""
    if (run / MARKER).exists():
        raise RunDirError(f"{run} already holds a run; use --resume {run} to continue it or choose another --out")
    run.mkdir(parents=True, exist_ok=True)
    rewrite_config(run, config)


def rewrite_config(run: Path, config: Any) -> None:
    """Write ``run``'s config.json atomically (also for a resumed run given a new budget)."""
    with atomic_path(run / MARKER) as tmp:
        tmp.write_text(json.dumps(asdict(config), indent=1, sort_keys=True) + "\n")


def read_config(run: Path) -> dict[str, Any]:
    """config.json of an existing run, checked to be one of ours."""
    if not run.is_dir():
        raise RunDirError(f"--resume {run}: no such directory")
    path = run / MARKER
    if not path.is_file():
        raise RunDirError(f"--resume {run}: not a tbench run directory (no config.json)")
    try:
        config = json.loads(path.read_text())
    except json.JSONDecodeError:
        raise RunDirError(f"--resume {run}: config.json is not valid JSON") from None
    if not isinstance(config, dict) or "algo" not in config:
        raise RunDirError(f"--resume {run}: config.json is not a tbench training config")
    return config


def config_from_json(run: Path, raw: dict[str, Any], cls: Any) -> Any:
    """The ``cls`` config that config.json holds, every value checked against its field's type and range.

    Keys the config class does not know (written by other versions) are ignored.
    """
    try:
        return strict_dataclass(cls, raw)
    except ValidationError as err:
        raise RunDirError(f"--resume {run}: config.json {problem(err)}") from None


def checkpoint_step(run: Path) -> int:
    """The env step of ``run``'s checkpoint (one-line error if it is missing or unreadable)."""
    import torch

    path = run / "checkpoint" / "state.pt"
    if not path.is_file():
        raise RunDirError(f"--resume {run}: no checkpoint yet; start it again with --out")
    try:
        return int(torch.load(path, weights_only=False, map_location="cpu")["step"])
    except Exception as err:  # a truncated or foreign file: pickle, zip and key errors alike
        raise RunDirError(f"--resume {run}: checkpoint/state.pt is unreadable ({type(err).__name__})") from None


LOCK = ".lock"


@contextlib.contextmanager
def locked(run: Path) -> Iterator[None]:
    """Hold ``run``'s lock while it trains: a second process that asks for it (``tbench train
    --resume`` of the same run) gets a one-line error naming the holder's pid, before it writes
    anything. The lock is the kernel's (flock), so it goes with its process, however that ends; the
    file stays (with the last holder's pid) and is harmless. Where flock is missing (not POSIX) it
    does nothing."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    with (run / LOCK).open("a+") as fh:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "?"
            raise RunDirError(
                f"{run} is being trained by another process (pid {holder}); wait for it to end or stop it"
            ) from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}\n")
        fh.flush()
        yield


class Curve:
    """Appends rows to curve.csv; on resume, drops rows newer than the checkpoint first."""

    def __init__(self, run: Path, resume_step: int | None = None) -> None:
        self.path = run / "curve.csv"
        rows: list[dict[str, str]] = []
        if resume_step is not None and self.path.exists():
            with self.path.open(newline="") as fh:
                rows = [r for r in csv.DictReader(fh) if int(r["step"]) <= resume_step]
        self._rewrite(rows)

    def _rewrite(self, rows: list[dict[str, str]]) -> None:
        with atomic_path(self.path) as tmp, tmp.open("w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=CURVE_FIELDS)
            writer.writeheader()
            writer.writerows(rows)

    def append(self, **row: Any) -> None:
        with self.path.open("a", newline="") as fh:
            csv.DictWriter(fh, fieldnames=CURVE_FIELDS).writerow({k: row.get(k, "") for k in CURVE_FIELDS})


class TensorBoard:
    """TensorBoard event files of a run (``folder/<run name>``), or nothing when ``folder`` is None."""

    def __init__(self, folder: Path | None, name: str) -> None:
        self.writer: Any = None
        if folder is not None:
            from torch.utils.tensorboard import SummaryWriter

            self.writer = SummaryWriter(log_dir=str(folder / name))

    def scalar(self, tag: str, value: float, step: int) -> None:
        if self.writer is not None:
            self.writer.add_scalar(tag, value, step)

    def episode(self, step: int, ret: float, length: int, sps: float, losses: dict[str, float]) -> None:
        """One finished episode: return and length, steps/s, the latest losses and alpha."""
        self.scalar("rollout/episodic_return", ret, step)
        self.scalar("rollout/episode_length", length, step)
        self.scalar("time/steps_per_s", sps, step)
        for key, value in losses.items():
            self.scalar(f"train/{key}", value, step)

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


def snapshot_due(config: Any, step: int) -> bool:
    """Whether a run with ``config.snapshot_every`` writes a policy snapshot at ``step`` (not the final one)."""
    return bool(config.snapshot_every) and step % config.snapshot_every == 0 and step < config.steps


def snapshot_path(run: Path, step: int) -> Path:
    """``run/snapshots/policy-STEP.pt`` (the folder made on first use)."""
    (run / "snapshots").mkdir(exist_ok=True)
    return run / "snapshots" / f"policy-{step}.pt"


def new_staging(run: Path) -> Path:
    """An empty ``run/checkpoint.tmp`` to write the next checkpoint into."""
    staging = run / "checkpoint.tmp"
    if staging.exists():
        shutil.rmtree(staging)
    staging.mkdir()
    return staging


def commit_checkpoint(run: Path, staging: Path) -> None:
    """Replace ``run/checkpoint`` by the fully written ``staging`` folder (the old one stays until then)."""
    replace_dir(staging, run / "checkpoint")


def replace_dir(staging: Path, dest: Path) -> None:
    """Move the complete folder ``staging`` to ``dest``; an old ``dest`` (kept as ``DEST.old``) goes only after."""
    old = dest.with_name(f"{dest.name}.old")
    if old.exists():
        shutil.rmtree(old)
    if dest.exists():
        dest.rename(old)
    staging.rename(dest)
    if old.exists():
        shutil.rmtree(old)
