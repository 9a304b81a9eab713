"""tensegrity_bench: an open benchmark suite for tensegrity robot locomotion."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("tensegrity-bench")
except PackageNotFoundError:  # running from a source tree without an install
    __version__ = "0.0.0+source"

from tensegrity_bench import envs as _envs  # noqa: F401  (registers the gymnasium ids)

# User packages' registrations (tensegrity_bench.plugins) are imported on the first registry lookup.
