"""Old import path of :mod:`tensegrity_bench.generator.cache` (kept for one release)."""

from tensegrity_bench.generator.cache import (
    LoadedMorphology,
    MorphologyError,
    cache_dir,
    committed_dir,
    graph_path_of,
    load_morphology,
    load_morphology_file,
)

__all__ = [
    "LoadedMorphology",
    "MorphologyError",
    "cache_dir",
    "committed_dir",
    "graph_path_of",
    "load_morphology",
    "load_morphology_file",
]
