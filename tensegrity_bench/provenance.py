"""Where a figure came from: the machine, the OS and the library versions, recorded in every results file.

Results reproduce statistically across machines and bit for bit only on the same machine and
library versions (a policy's forward pass rounds differently on another CPU's matmul kernels, and
the dynamics are chaotic), so every results file says which machine and versions made it.
"""

from __future__ import annotations

import hashlib
import os
import platform
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

# ISA extensions a policy's matmuls (and so the last bits of its actions) depend on.
FLAGS_OF_INTEREST = ("avx2", "fma", "avx512f", "avx512_vnni", "avx512_bf16", "amx_tile", "amx_bf16")
PACKAGES = ("tensegrity-bench", "mujoco", "torch", "numpy", "scipy", "gymnasium", "stable-baselines3")


def machine() -> dict[str, object]:
    """CPU model, logical cores, and the ISA extensions it has (Linux: /proc/cpuinfo)."""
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
    return {"cpu": model, "cores": os.cpu_count(), "isa": [f for f in FLAGS_OF_INTEREST if f in flags]}


def _version(package: str) -> str | None:
    try:
        return version(package)
    except PackageNotFoundError:
        return None


def provenance() -> dict[str, object]:
    """The machine, OS, Python and package versions of this process."""
    return {
        "machine": machine(),
        "os": platform.platform(),
        "python": platform.python_version(),
        "packages": {name: _version(name) for name in PACKAGES},
    }


def sha256_of(path: Path) -> str:
    """Hex SHA-256 of a file (policy files, morphologies)."""
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()
