"""Which library runs the SAC update's fp32 matrix products on the CPU: torch's BLAS or oneDNN.

torch's CPU wheel runs fp32 products on its BLAS (MKL). On the AMD EPYC measured (Zen 5) MKL took a
generic code path, slower than its ISA allows, where oneDNN, also in the wheel, picks its kernels by
ISA (AVX-512 brgemm) and ran the G-SAC update's products 1.25-1.9x faster. With ``"onednn"`` torch
routes the products there: torch's ``torch.backends.mkldnn.matmul.fp32_precision = "bf16"``, which
lets oneDNN round operands to bf16 where it has such kernels (AMX) and, on CPUs without them, runs
its fp32 kernels (fp32 operands, fp32 accumulation). :func:`check` refuses the CPUs where torch does
not route there (no AVX-512) and those where oneDNN would round (a product's error measured against
float64), so the products stay fp32: other kernels, so other last bits than the BLAS, the learning
the same (a learning check: ``baselines/v1/learning_check.py``).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Literal

import torch

Matmul = Literal["blas", "onednn"]
MATMULS: tuple[Matmul, ...] = ("blas", "onednn")
_PRECISION = {"blas": "none", "onednn": "bf16"}  # torch's fp32_precision setting for oneDNN's products
_PROBE = 64  # a product this large is routed to oneDNN (torch sends smaller ones to the BLAS)
_FP32_ERROR = 1e-5  # relative error of an fp32 product of 64 terms; bf16 operands give ~1e-3


@contextmanager
def products(matmul: Matmul) -> Iterator[None]:
    """Run the fp32 matrix products inside on ``matmul``'s library; the previous setting is restored after."""
    backend = torch.backends.mkldnn.matmul  # type: ignore[attr-defined]  # torch >= 2.9, not in its stubs
    previous = backend.fp32_precision
    backend.fp32_precision = _PRECISION[matmul]
    try:
        yield
    finally:
        backend.fp32_precision = previous


def check(matmul: str, device: str) -> Matmul:
    """``matmul`` if it runs fp32 products here, in fp32; else ValueError (one line)."""
    if matmul == "blas":
        return "blas"
    if matmul != "onednn":
        raise ValueError(f"expected one of {', '.join(MATMULS)}, got {matmul!r}")
    if torch.device(device).type != "cpu":
        raise ValueError(f"onednn runs the CPU's products, got device {device}")
    if not _routed():
        raise ValueError("torch sends fp32 products to oneDNN on AVX-512 CPUs only; this one runs them on its BLAS")
    error = _probe_error()
    if error > _FP32_ERROR:
        raise ValueError(
            f"oneDNN rounds fp32 products to bf16 on this CPU (relative error {error:.1e}, fp32's is below"
            f" {_FP32_ERROR:.0e}); train with blas"
        )
    return "onednn"


def _routed() -> bool:
    """Whether torch sends fp32 products to oneDNN here with the setting on: its own test of the CPU."""
    return bool(torch.backends.mkldnn.is_available() and torch.ops.mkldnn._is_mkldnn_bf16_supported())


def _probe_error() -> float:
    """The largest relative error of one routed product, against float64 (its own seed: no global state)."""
    gen = torch.Generator().manual_seed(0)
    a, b = (torch.rand(_PROBE, _PROBE, generator=gen) + 0.5 for _ in range(2))  # no cancellation: relative error
    with products("onednn"):
        out = a @ b
    exact = a.double() @ b.double()
    return float(((out.double() - exact).abs() / exact).max())
