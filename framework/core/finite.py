"""Finding NaN and infinite numbers in JSON-like data.

Python's ``json`` reads and writes ``NaN``, ``Infinity`` and ``-Infinity``, which are not JSON
(browsers and other readers refuse them), and a JSON Schema bound never catches NaN (every
comparison with it is false). Operator input, script parameters, the event log and the console
use these helpers to refuse such numbers or to send them as ``null``.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any

#: Where a value sits in nested dicts and lists: keys and indices.
JsonPath = tuple[str | int, ...]


def non_finite(value: Any, path: JsonPath = ()) -> Iterator[tuple[JsonPath, float]]:
    """``(path, number)`` of every NaN or infinite float in ``value`` (nested dicts, lists, tuples)."""
    if isinstance(value, float):
        if not math.isfinite(value):
            yield path, value
    elif isinstance(value, dict):
        for k, v in value.items():
            yield from non_finite(v, (*path, k))
    elif isinstance(value, list | tuple):
        for i, v in enumerate(value):
            yield from non_finite(v, (*path, i))


def has_non_finite(value: Any) -> bool:
    return next(non_finite(value), None) is not None


def finite_or_none(value: Any) -> tuple[Any, int]:
    """``value`` with every NaN or infinite float replaced by None (tuples become lists), and
    how many were replaced."""
    if isinstance(value, float):
        return (value, 0) if math.isfinite(value) else (None, 1)
    if isinstance(value, dict):
        out: dict[Any, Any] = {}
        n = 0
        for k, v in value.items():
            out[k], m = finite_or_none(v)
            n += m
        return out, n
    if isinstance(value, list | tuple):
        items = [finite_or_none(v) for v in value]
        return [v for v, _ in items], sum(m for _, m in items)
    return value, 0
