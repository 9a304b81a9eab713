"""The one exception type the CLI reports as a single ``error: ...`` line, and input checks it uses."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


class UserError(Exception):
    """A bad input from the user: the message says what was expected. Nothing has been written."""


def check_new_file(path: Path, overwrite: bool, kind: str, option: str = "--out") -> None:
    """Refuse to replace an existing ``path`` unless ``overwrite`` (what a user made is never lost)."""
    if path.exists() and not overwrite:
        raise UserError(f"{path} exists ({kind} are never replaced silently): give {option} FILE, or --overwrite")


def check_writable_dir(directory: Path, option: str) -> None:
    """Refuse a directory we could not write into before doing any work, creating nothing.

    The nearest existing ancestor must be a directory that accepts a new file.
    """
    probe = directory
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise UserError(f"{option} must be a directory, but {probe} is a file")
    try:
        fd, tmp = tempfile.mkstemp(dir=probe, prefix=".tbench-write-test-")
        os.close(fd)
        os.unlink(tmp)
    except OSError as err:
        raise UserError(f"{option} {directory} is not writable ({err.strerror})") from None
