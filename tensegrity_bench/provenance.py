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
# /proc/cpuinfo's fields that identify a CPU's generation beyond its marketing name: (label, key).
ID_FIELDS_X86 = (("family", "cpu family"), ("model", "model"), ("stepping", "stepping"))
ID_FIELDS_ARM = (("implementer", "CPU implementer"), ("part", "CPU part"), ("variant", "CPU variant"))
PACKAGES = ("tensegrity-bench", "mujoco", "torch", "numpy", "scipy", "gymnasium", "stable-baselines3")


def machine() -> dict[str, object]:
    """CPU model, logical cores, the ISA extensions it has and the CPU's family/model (Linux: /proc/cpuinfo).

    ``cpu_id`` (x86: vendor, family, model, stepping; Arm: implementer, part, variant) tells apart two
    generations sold under one name (an AMD EPYC Zen 2 and Zen 3 both read "AMD EPYC"); it is None
    where /proc/cpuinfo is absent.
    """
    cpuinfo = Path("/proc/cpuinfo")
    text = cpuinfo.read_text() if cpuinfo.is_file() else ""
    parsed = parse_cpuinfo(text, platform.processor() or platform.machine())
    return {"cpu": parsed["cpu"], "cores": os.cpu_count(), "isa": parsed["isa"], "cpu_id": parsed["cpu_id"]}


def cpu_label(machine_record: dict[str, object]) -> str:
    """A record's CPU name with its id in brackets where it has one ("unknown" where it names none)."""
    name = str(machine_record.get("cpu") or "unknown")
    return f"{name} ({machine_record['cpu_id']})" if machine_record.get("cpu_id") else name


def parse_cpuinfo(text: str, default_model: str = "") -> dict[str, object]:
    """``cpu``, ``isa`` and ``cpu_id`` of the first processor that /proc/cpuinfo's ``text`` lists."""
    fields: dict[str, str] = {}
    for line in text.splitlines():
        if not line.strip():
            if fields:
                break  # the first processor's block ends
            continue
        key, _, value = line.partition(":")
        fields.setdefault(key.strip(), value.strip())
    names = ID_FIELDS_X86 if "vendor_id" in fields else ID_FIELDS_ARM
    parts = [fields.get("vendor_id")] + [f"{name} {fields[key]}" for name, key in names if key in fields]
    flags = set(fields.get("flags", "").split())
    return {
        "cpu": fields.get("model name") or default_model,
        "isa": [f for f in FLAGS_OF_INTEREST if f in flags],
        "cpu_id": " ".join(p for p in parts if p) or None,
    }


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
