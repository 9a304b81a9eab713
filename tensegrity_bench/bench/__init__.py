"""Benchmarks: env overhead, evaluation throughput and training speed, each against a baseline run beside it."""

from __future__ import annotations

from tensegrity_bench.provenance import machine

__all__ = ["machine"]
