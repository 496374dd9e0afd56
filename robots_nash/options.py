"""Options objects: frozen dataclasses whose fields a call may also give by name.

``Simulation(..., options=RunOptions(record_every=10))`` and ``Simulation(..., record_every=10)``
mean the same; :func:`with_fields` does the merge for every options class (``RunOptions``,
``SceneOptions``, ``VideoOptions``) and names an unknown field in the error.
"""
from __future__ import annotations

from dataclasses import fields
from typing import TypeVar

from .errors import ParameterError

__all__ = ["with_fields"]

T = TypeVar("T")


def with_fields(cls: type[T], options: T | None, extra: dict, what: str) -> T:
    """``options`` (default ``cls()``) with the fields in ``extra`` replaced.

    Raises
    ------
    ParameterError
        Naming the first unknown field, and listing the ``what`` options there are.
    """
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(extra) - names)
    if unknown:
        raise ParameterError(unknown[0], f"one of the {what} options {sorted(names)}", extra[unknown[0]])
    base = options if options is not None else cls()
    return cls(**{**{n: getattr(base, n) for n in names}, **extra})
