"""tensegrity_bench: an open benchmark suite for tensegrity robot locomotion."""

from __future__ import annotations

import os
from importlib.metadata import PackageNotFoundError, version

# Headless machines have no window system: let MuJoCo's offscreen renderer use EGL unless the user
# chose a backend (osmesa, glfw, egl). MuJoCo reads this once, when it is first imported.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

try:
    __version__ = version("tensegrity-bench")
except PackageNotFoundError:  # running from a source tree without an install
    __version__ = "0.0.0+source"

from tensegrity_bench import envs as _envs  # noqa: F401  (registers the gymnasium ids)
from tensegrity_bench.plugins import load_plugins as _load_plugins

_load_plugins()  # user packages' registrations (see tensegrity_bench.plugins), after ours
