"""Load a generated morphology (MJCF + graph) by bar count, generating and caching it on first use.

Canonical models are regenerated from the family spec, so a user-built N works exactly like 3, 4
and 5. Generation settles every resting pose (seconds of simulation), so the result is cached on
disk under ``$TBENCH_CACHE`` (default ``~/.cache/tensegrity_bench``), keyed by a hash of the spec
and of the generator's source.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tensegrity_bench.generator.build import generate, write_morphology
from tensegrity_bench.generator.spec import PHYSICS, PrismSpec, load_spec


@dataclass(frozen=True)
class LoadedMorphology:
    """MJCF text, graph dict and spec of one morphology."""

    spec: PrismSpec
    xml: str
    graph: dict[str, Any]


def cache_dir() -> Path:
    """Where generated morphologies are cached."""
    return Path(os.environ.get("TBENCH_CACHE", Path.home() / ".cache" / "tensegrity_bench"))


@functools.cache
def _generator_digest() -> str:
    """Hash of the generator's source: any change to it invalidates every cached model."""
    digest = hashlib.sha256()
    for path in sorted((Path(__file__).parent / "generator").glob("*.py")):
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _key(spec: PrismSpec) -> str:
    text = json.dumps({"spec": dataclasses.asdict(spec), "generator": _generator_digest()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@functools.cache
def load_morphology(
    bars: int, overrides: tuple[tuple[str, Any], ...] = (), physics: str = PHYSICS[0]
) -> LoadedMorphology:
    """The morphology for ``bars`` rods (``physics`` variant defaults plus ``overrides``), cached or generated."""
    spec = load_spec("prism", {**dict(overrides), "bars": bars}, physics=physics)
    folder = cache_dir() / f"prism{bars}-{_key(spec)}"
    xml_path, graph_path = folder / f"prism{bars}.xml", folder / f"prism{bars}.graph.json"
    if not (xml_path.is_file() and graph_path.is_file()):
        try:
            write_morphology(generate(spec), folder, preview=False)
        except OSError:  # read-only home: use it from memory
            morph = generate(spec)
            return LoadedMorphology(spec, morph.xml, morph.graph)
    return LoadedMorphology(spec, xml_path.read_text(), json.loads(graph_path.read_text()))
