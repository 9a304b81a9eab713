"""Atomic file writes: every file tbench writes for a user lands whole or not at all.

Results, leaderboards, policy files, morphologies, curves and videos are written to a temporary
file beside their target and renamed over it, so a reader (or a crash) sees the old file or the
new one, never half of one.
"""

from __future__ import annotations

import contextlib
import functools
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path


@functools.cache
def _umask() -> int:
    """The process umask (mkstemp creates 0600 files; a plain open() would honour the umask)."""
    try:  # Linux states it without changing it
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except OSError:
        pass
    mask = os.umask(0)  # elsewhere: read by setting it, and put it straight back
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str], suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary path beside ``path`` for the caller to write; it replaces ``path`` on success.

    On any exception the temporary file is removed and ``path`` is left as it was. ``suffix`` lets
    writers that choose a format by extension (imageio) see the right one.
    """
    target = Path(path)
    fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=suffix)
    os.close(fd)
    try:
        yield Path(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
