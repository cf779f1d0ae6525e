"""The one JSON protocol of jaxgran's results: `to_json` turns numbers,
arrays and nested containers into plain JSON values (numpy scalars and arrays
to Python ones, NaN and infinities to None, since JSON has neither), and
`Record` gives a dataclass result its `to_dict()` from its fields."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

__all__ = ["Record", "json_float", "to_json"]


def json_float(x):
    """`x` as a float for JSON, None for NaN or an infinity."""
    x = float(x)
    return x if math.isfinite(x) else None


def to_json(x):
    """`x` as plain JSON values (module doc). Objects with `as_dict()` (a pilot's
    report) or `to_dict()` give that; dataclasses their fields."""
    if hasattr(x, "to_dict") and not isinstance(x, type):
        return to_json(x.to_dict())
    if hasattr(x, "as_dict") and not isinstance(x, type):
        return to_json(x.as_dict())
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: to_json(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, dict):
        return {str(k): to_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_json(v) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return json_float(x)
    if isinstance(x, np.ndarray) or hasattr(x, "__array__"):
        return to_json(np.asarray(x).tolist()) if np.ndim(x) else to_json(np.asarray(x).item())
    return x


class Record:
    """A dataclass result's JSON form: `to_dict()` is its fields, as plain
    JSON values (`to_json`), without those listed in `_not_in_json` (set-ups
    and other objects that have their own files)."""

    _not_in_json: tuple = ()

    def to_dict(self) -> dict:
        return {f.name: to_json(getattr(self, f.name)) for f in dataclasses.fields(self)
                if f.name not in self._not_in_json}
