"""Option parsing shared by the option dataclasses of the fabrication package.

Each ``from_dict`` checks keys and values with these helpers and raises a one-line
InputError naming the config key and what would be accepted.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from pipeline.errors import InputError
from pipeline.options import check_keys


def enum(section: str, key: str, value: Any, allowed: tuple) -> Any:
    if value not in allowed:
        raise InputError(f"{section}.{key}: {value!r} is not accepted; expected one of {', '.join(map(str, allowed))}")
    return value


def number(section: str, key: str, value: Any, minimum: float | None = None, exclusive: bool = False,
           maximum: float | None = None, integer: bool = False) -> float | int:
    """Check a config number; returns it as float (or int)."""
    ok = isinstance(value, (int, np.integer)) if integer else isinstance(value, (int, float, np.number))
    if isinstance(value, bool) or not ok or not np.isfinite(value):
        raise InputError(f"{section}.{key}: {value!r} is not accepted; expected {'an integer' if integer else 'a number'}")
    if minimum is not None and (value <= minimum if exclusive else value < minimum):
        raise InputError(f"{section}.{key}: {value!r} is not accepted; expected a value {'>' if exclusive else '>='} {minimum}")
    if maximum is not None and value > maximum:
        raise InputError(f"{section}.{key}: {value!r} is not accepted; expected a value <= {maximum}")
    return int(value) if integer else float(value)


def boolean(section: str, key: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise InputError(f"{section}.{key}: {value!r} is not accepted; expected true or false")
    return bool(value)


def vector(section: str, key: str, value: Any, length: int, positive: bool = False) -> tuple[float, ...]:
    """A list of ``length`` finite numbers (all > 0 when ``positive``)."""
    if not isinstance(value, (list, tuple)) or len(value) != length:
        raise InputError(f"{section}.{key}: {value!r} is not accepted; expected a list of {length} numbers")
    return tuple(number(section, f"{key}[{k}]", v, 0 if positive else None, exclusive=positive)
                 for k, v in enumerate(value))
