"""MuJoCo, imported after choosing an offscreen GL backend where there is no display.

Headless machines have no window system: MuJoCo's offscreen renderer uses EGL there unless the user
chose a backend (``MUJOCO_GL`` = osmesa, glfw, egl). MuJoCo reads the variable once, when it is first
imported, so every tbench module imports MuJoCo from here: ``from tensegrity_bench._mujoco import
mujoco``. Nothing happens until a module that simulates or renders is imported.
"""

from __future__ import annotations

import os

if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

import mujoco

__all__ = ["mujoco"]
