"""Benchmarks: env overhead, evaluation throughput and training speed, each against a baseline run beside it."""

from __future__ import annotations

import os
import platform
from pathlib import Path

# ISA extensions the GNN's matmul speed depends on (../shared/PERFORMANCE.md was measured with AMX).
_FLAGS_OF_INTEREST = ("avx2", "avx512f", "avx512_bf16", "amx_tile", "amx_bf16")


def machine() -> dict[str, object]:
    """What a figure was measured on: CPU model, logical cores, and the ISA extensions it has."""
    model, flags = platform.processor() or platform.machine(), set()
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        for line in cpuinfo.read_text().splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name":
                model = value.strip()
            elif key.strip() == "flags":
                flags = set(value.split())
                break
    return {"cpu": model, "cores": os.cpu_count(), "isa": [f for f in _FLAGS_OF_INTEREST if f in flags]}
