"""One registry type for tasks, perturbations, suites and motor codecs.

A :class:`Registry` is a ``dict`` (name -> entry) with three additions:

* plugins (:mod:`tensegrity_bench.plugins`) are imported on the first lookup of any registry, not
  when ``tensegrity_bench`` is imported, so their ``register_*`` calls land before anyone reads;
* each entry may carry tags (``registry.tags(name)``), metadata that code reads instead of
  spelling it again (an algorithm's aliases, see :mod:`tensegrity_bench.algos`);
* :meth:`Registry.get_or_raise` gives the one "unknown X; known: ..." error of every registry.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, TypeVar

T = TypeVar("T")

_plugins_state = {"loaded": False, "loading": False}


def ensure_plugins() -> None:
    """Import the plugins once per process (re-entrant: a plugin may read a registry while it loads)."""
    if _plugins_state["loaded"] or _plugins_state["loading"]:
        return
    _plugins_state["loading"] = True
    try:
        from tensegrity_bench.plugins import load_plugins

        load_plugins()
    finally:
        _plugins_state["loading"] = False
        _plugins_state["loaded"] = True


class Registry(dict[str, T]):
    """Named entries of one kind (``kind`` names it in errors), plugins loaded on first lookup."""

    def __init__(self, kind: str) -> None:
        super().__init__()
        self.kind = kind
        self._tags: dict[str, dict[str, Any]] = {}

    def add(self, name: str, entry: T, **tags: Any) -> T:
        """Register ``entry`` under ``name`` (refusing a second one) with its tags."""
        if dict.__contains__(self, name):
            raise ValueError(f"{self.kind} {name!r} is already registered")
        dict.__setitem__(self, name, entry)
        self._tags[name] = dict(tags)
        return entry

    def tag(self, name: str, **tags: Any) -> None:
        """Add or update tags of a registered (or being registered) name."""
        self._tags.setdefault(name, {}).update(tags)

    def get_or_raise(self, name: str) -> T:
        """The entry of ``name``, or ValueError("unknown <kind> 'x'; known: a, b")."""
        ensure_plugins()
        if not dict.__contains__(self, name):
            raise ValueError(f"unknown {self.kind} {name!r}; known: {', '.join(sorted(dict.__iter__(self)))}")
        return dict.__getitem__(self, name)

    def tags(self, name: str) -> dict[str, Any]:
        """The tags ``name`` was registered with (empty for none)."""
        self.get_or_raise(name)
        return dict(self._tags.get(name, {}))

    # Every read loads the plugins first.
    def __contains__(self, name: object) -> bool:
        ensure_plugins()
        return dict.__contains__(self, name)

    def __getitem__(self, name: str) -> T:
        ensure_plugins()
        return dict.__getitem__(self, name)

    def __iter__(self) -> Iterator[str]:
        ensure_plugins()
        return dict.__iter__(self)

    def __len__(self) -> int:
        ensure_plugins()
        return dict.__len__(self)

    def get(self, name: str, default: Any = None) -> Any:
        ensure_plugins()
        return dict.get(self, name, default)

    def keys(self) -> Any:
        ensure_plugins()
        return dict.keys(self)

    def values(self) -> Any:
        ensure_plugins()
        return dict.values(self)

    def items(self) -> Any:
        ensure_plugins()
        return dict.items(self)
