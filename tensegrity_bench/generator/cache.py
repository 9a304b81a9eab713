"""Load a morphology (MJCF + graph): a user's file pair, a committed model, or one generated and cached.

* ``load_morphology_file("my_models/prism5.xml")``: the MJCF and the ``prism5.graph.json`` beside
  it, as ``tbench generate`` writes them (the graph carries the spec it was built from).
* ``load_morphology(bars, overrides, physics)``: the family defaults; without overrides, the
  committed ``morphologies/[v0/]prismN`` files when they exist (a test holds them equal to the
  generator's output), else generated from the spec. Generation settles every resting pose
  (seconds of simulation), so its result is cached on disk under ``$TBENCH_CACHE`` (default
  ``~/.cache/tensegrity_bench``), keyed by a hash of the spec and of the generator's source.

Every loaded morphology has a ``digest`` (SHA-256 of its MJCF text and graph JSON) that envs,
policies and results cells record.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tensegrity_bench.generator.build import generate, write_morphology
from tensegrity_bench.generator.spec import PHYSICS, PrismSpec, SpecError, load_spec, spec_from_dict


class MorphologyError(ValueError):
    """A morphology file pair that cannot be used (one-line message)."""


@dataclass(frozen=True)
class LoadedMorphology:
    """MJCF text, graph dict and spec of one morphology, and where it came from."""

    spec: PrismSpec
    xml: str
    graph: dict[str, Any]
    source: str = field(default="", compare=False)  # the MJCF path as given, a committed model's, or "generated"

    @functools.cached_property
    def digest(self) -> str:
        """SHA-256 of the MJCF text and the graph (canonical JSON): the morphology's identity."""
        graph = json.dumps(self.graph, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(self.xml.encode() + b"\0" + graph.encode()).hexdigest()


def cache_dir() -> Path:
    """Where generated morphologies are cached."""
    return Path(os.environ.get("TBENCH_CACHE", Path.home() / ".cache" / "tensegrity_bench"))


def committed_dir(physics: str = PHYSICS[0]) -> Path:
    """The folder of the committed canonical models: packaged copy first, else the source checkout."""
    package = Path(__file__).resolve().parents[1]  # tensegrity_bench/
    packaged = package / "_morphologies"
    base = packaged if packaged.is_dir() else package.parent / "morphologies"
    return base if physics == PHYSICS[0] else base / physics


@functools.cache
def _generator_digest() -> str:
    """Hash of the generator's source (this loader aside): any change to it invalidates every cached model."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        if path.name != Path(__file__).name:
            digest.update(path.read_bytes())
    return digest.hexdigest()


def _key(spec: PrismSpec) -> str:
    text = json.dumps({"spec": dataclasses.asdict(spec), "generator": _generator_digest()}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def graph_path_of(xml_path: Path) -> Path:
    """``prism5.xml`` -> ``prism5.graph.json`` beside it."""
    return xml_path.with_name(f"{xml_path.stem}.graph.json")


def _load_file(xml_path: Path) -> LoadedMorphology:
    """The file pair, parsed once per version of the files (an edited file is read again)."""
    graph_path = graph_path_of(xml_path)
    stamp = tuple((p.stat().st_mtime_ns, p.stat().st_size) if p.is_file() else None for p in (xml_path, graph_path))
    return _parse_file(xml_path, stamp)


@functools.lru_cache(maxsize=64)
def _parse_file(xml_path: Path, stamp: tuple[Any, ...]) -> LoadedMorphology:
    graph_path = graph_path_of(xml_path)
    if not xml_path.is_file():
        raise MorphologyError(f"morphology {xml_path}: no such file (expected an MJCF from `tbench generate`)")
    if not graph_path.is_file():
        raise MorphologyError(f"morphology {xml_path}: no {graph_path.name} beside it (`tbench generate` writes both)")
    try:
        graph = json.loads(graph_path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        raise MorphologyError(f"morphology {graph_path}: not valid JSON") from None
    if not isinstance(graph, dict) or not isinstance(graph.get("spec"), dict):
        raise MorphologyError(f"morphology {graph_path}: no spec in the graph; regenerate it with `tbench generate`")
    try:
        spec = spec_from_dict(graph["spec"], str(graph_path))
    except SpecError as err:
        raise MorphologyError(str(err)) from None
    if graph.get("bars") != spec.bars:
        raise MorphologyError(f"morphology {graph_path}: bars {graph.get('bars')!r} disagrees with its spec")
    return LoadedMorphology(spec, xml_path.read_text(), graph, str(xml_path))


def load_morphology_file(path: str | os.PathLike[str]) -> LoadedMorphology:
    """A morphology from its MJCF file and the graph JSON beside it.

    Raises:
        MorphologyError: a file is missing or not one ``tbench generate`` writes.
    """
    return dataclasses.replace(_load_file(Path(path).resolve()), source=str(path))


@functools.cache
def load_morphology(
    bars: int, overrides: tuple[tuple[str, Any], ...] = (), physics: str = PHYSICS[0]
) -> LoadedMorphology:
    """The morphology for ``bars`` rods (``physics`` variant defaults plus ``overrides``)."""
    spec = load_spec("prism", {**dict(overrides), "bars": bars}, physics=physics)
    committed = committed_dir(physics) / f"prism{bars}.xml"
    if not overrides and committed.is_file() and graph_path_of(committed).is_file():
        loaded = _load_file(committed)
        if loaded.spec == spec:  # a spec edited since the files were committed regenerates instead
            where = "morphologies" if physics == PHYSICS[0] else f"morphologies/{physics}"
            return dataclasses.replace(loaded, source=f"{where}/prism{bars}.xml")
    folder = cache_dir() / f"prism{bars}-{_key(spec)}"
    xml_path, graph_path = folder / f"prism{bars}.xml", folder / f"prism{bars}.graph.json"
    if not (xml_path.is_file() and graph_path.is_file()):
        try:
            write_morphology(generate(spec), folder, preview=False)
        except OSError:  # read-only home: use it from memory
            morph = generate(spec)
            return LoadedMorphology(spec, morph.xml, morph.graph, "generated")
    return LoadedMorphology(spec, xml_path.read_text(), json.loads(graph_path.read_text()), "generated")
