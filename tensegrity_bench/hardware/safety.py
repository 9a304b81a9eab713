"""Safety: command clamping and slew limiting, and the watchdog that decides when to stop."""

from __future__ import annotations

import numpy as np


class CommandFilter:
    """Clamp lengths to [length_min, length_max] m and limit their change to slew m/s."""

    def __init__(self, length_min: float, length_max: float, slew_m_per_s: float, dt: float) -> None:
        self.low, self.high, self.step = length_min, length_max, slew_m_per_s * dt
        self.last: np.ndarray | None = None

    def __call__(self, lengths: np.ndarray) -> np.ndarray:
        out = np.clip(np.asarray(lengths, dtype=float), self.low, self.high)
        if self.last is not None:
            out = np.clip(out, self.last - self.step, self.last + self.step)
        self.last = out
        return out


class Watchdog:
    """Trips (and stays tripped) on stale MoCap or a CAN error; the reason is kept for the log."""

    def __init__(self, stale_s: float) -> None:
        self.stale_s = stale_s
        self.reason: str | None = None

    def check(
        self, now: float, mocap_time: float | None, can_error: str | None, silent: list[str] | None = None
    ) -> str | None:
        if self.reason is None:
            if can_error is not None:
                self.reason = f"CAN error: {can_error}"
            elif silent:
                self.reason = f"motor of {', '.join(silent)} silent (no CAN reply within the reply timeout)"
            elif mocap_time is None or now - mocap_time > self.stale_s:
                age = "no frame yet" if mocap_time is None else f"{(now - mocap_time) * 1000:.0f} ms old"
                self.reason = f"MoCap stale ({age}, limit {self.stale_s * 1000:.0f} ms)"
        return self.reason
