"""Where a training run's networks live: ``cpu`` (the default, what CI tests) or ``cuda[:N]``.

Env steps, the replay buffer and the policy files stay on the CPU whatever the device: a batch is
copied to the device per update, an action back per step, and the exported policy is a CPU copy.
"""

from __future__ import annotations

import torch


def check_device(name: str) -> str:
    """``name`` as torch spells it (``cpu``, ``cuda``, ``cuda:1``); ValueError (one line) if unusable here."""
    try:
        device = torch.device(name)
    except (RuntimeError, TypeError):
        raise ValueError(f"--device must be cpu, cuda or cuda:N, got {name!r}") from None
    if device.type not in ("cpu", "cuda"):
        raise ValueError(f"--device must be cpu, cuda or cuda:N, got {name!r}")
    if device.type == "cuda":
        if not torch.cuda.is_available():
            build = "a CPU-only build" if torch.version.cuda is None else f"built for CUDA {torch.version.cuda}"
            raise ValueError(f"--device {name}: no CUDA device here (torch {torch.__version__}, {build}); use cpu")
        if device.index is not None and device.index >= torch.cuda.device_count():
            raise ValueError(f"--device {name}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    return str(device)


def rng_state(device: str) -> list[torch.Tensor]:
    """The CUDA generators' states when ``device`` is a CUDA device (a checkpoint keeps them), else []."""
    return torch.cuda.get_rng_state_all() if torch.device(device).type == "cuda" else []


def set_rng_state(device: str, states: list[torch.Tensor]) -> None:
    """Restore what :func:`rng_state` returned (nothing to do on the CPU)."""
    if states and torch.device(device).type == "cuda":
        torch.cuda.set_rng_state_all(states)
