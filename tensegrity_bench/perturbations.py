"""Old import path of :mod:`tensegrity_bench.envs.perturbations` (kept for one release)."""

from tensegrity_bench.envs.perturbations import (
    PERTURBATIONS,
    ActuationBias,
    DynamicStiffness,
    Family,
    ObservationNoise,
    Perturbation,
    Slope,
    Stiffness,
    make_perturbation,
    parse_perturbations,
    register_perturbation,
)

__all__ = [
    "PERTURBATIONS",
    "ActuationBias",
    "DynamicStiffness",
    "Family",
    "ObservationNoise",
    "Perturbation",
    "Slope",
    "Stiffness",
    "make_perturbation",
    "parse_perturbations",
    "register_perturbation",
]
