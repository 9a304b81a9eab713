"""One-line messages from pydantic, and strict validation of plain dataclasses read from files.

Every file the project reads back (robot.toml, a family TOML, a graph's spec, a run's config.json,
a results file) is checked by pydantic; a user sees the first problem only, as one line that names
the field, what it must be and what it got.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import typing
from collections.abc import Iterable
from typing import Any, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError, create_model

T = TypeVar("T")


def nearest(key: str, known: Iterable[str]) -> str:
    """``" (did you mean 'x'?)"`` for the closest of ``known`` to a mistyped ``key``, else ``""``."""
    close = difflib.get_close_matches(key, list(known), n=1, cutoff=0.6)
    return f" (did you mean {close[0]!r}?)" if close else ""


def _keys_at(model: type[BaseModel], loc: tuple[int | str, ...]) -> list[str]:
    """The field names of the (nested) model that ``loc`` points into; [] where it is no model."""
    current: Any = model
    for part in loc:
        if isinstance(part, int):  # an item of a list field
            args = typing.get_args(current)
            current = args[0] if args else None
            continue
        if not (isinstance(current, type) and issubclass(current, BaseModel)) or part not in current.model_fields:
            return []
        current = current.model_fields[part].annotation
    return list(current.model_fields) if isinstance(current, type) and issubclass(current, BaseModel) else []


def problem(
    err: ValidationError, unknown: str = "is not a known key", model: type[BaseModel] | None = None, where_all: str = ""
) -> str:
    """The first problem of ``err`` as ``"where must be what, got value"`` (or ``"where is missing"``).

    ``unknown`` is the phrase for a key the schema does not have; with the ``model`` that was
    validated, the nearest valid key is named too, else ``where_all`` (where to find them all). A
    check of the object as a whole (a ``__post_init__`` or model validator raising ValueError) comes
    back as its own message.
    """
    first = err.errors()[0]
    where = ".".join(f"[{p}]" if isinstance(p, int) else str(p) for p in first["loc"]).replace(".[", "[")
    if first["type"] == "extra_forbidden":
        loc = tuple(first["loc"])
        hint = nearest(str(loc[-1]), _keys_at(model, loc[:-1])) if model is not None else ""
        return f"{where} {unknown}{hint or where_all}"
    if first["type"] == "missing":
        return f"{where} is missing"
    what = first["msg"].removeprefix("Input should be ").removeprefix("Value error, ")
    if not where:
        return what
    return f"{where} must be {what}, got {first.get('input')!r}"


@functools.cache
def _strict_model(cls: Any) -> type[BaseModel]:
    hints = typing.get_type_hints(cls, include_extras=True)
    fields: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if f.default is not dataclasses.MISSING:
            fields[f.name] = (hints[f.name], f.default)
        elif f.default_factory is not dataclasses.MISSING:
            fields[f.name] = (hints[f.name], Field(default_factory=f.default_factory))
        else:
            fields[f.name] = (hints[f.name], ...)
    config = ConfigDict(strict=True, allow_inf_nan=False, extra="ignore")
    return create_model(cls.__name__, __config__=config, **fields)


def strict_dataclass(cls: type[T], raw: dict[str, Any]) -> T:
    """A ``cls`` instance from JSON-like ``raw``: strict types (no ``"5"`` for 5, no ``true`` for 1),
    finite numbers and the ``Annotated`` constraints of ``cls``'s fields; absent keys take their
    defaults and keys ``cls`` lacks (another version's) are ignored.

    Raises:
        pydantic.ValidationError: the first bad field; :func:`problem` words it.
    """
    values = _strict_model(typing.cast(Any, cls)).model_validate(raw)  # one model per class, cached
    return cls(**dict(values))
