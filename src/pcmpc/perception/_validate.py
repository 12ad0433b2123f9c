"""Small validators shared by the perception configs and inputs (messages name the field)."""

from __future__ import annotations

import math
from typing import Any

from .._checks import choice, finite_float, int_at_least, points_2d, positive_float, real_array

__all__ = ["real", "real_array", "finite_float", "positive_float", "int_at_least", "choice", "stamp", "points_2d",
           "fraction"]


def fraction(name: str, value: Any) -> float:
    """A float in the open interval (0, 1)."""
    out = finite_float(name, value)
    if not 0.0 < out < 1.0:
        raise ValueError(f"{name} must be in (0, 1), got {value!r}")
    return out


def real(name: str, value: Any) -> float:
    """A finite float; strings are refused (float("1") would accept them silently)."""
    if isinstance(value, (str, bytes)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    return finite_float(name, value)


def stamp(name: str, value: Any) -> float:
    """A time stamp in seconds: a finite number."""
    if isinstance(value, str):
        raise ValueError(f"{name} must be a number of seconds, got {value!r}")
    out = finite_float(name, value)
    if math.isnan(out):  # pragma: no cover - finite_float refuses NaN already
        raise ValueError(f"{name} must not be NaN")
    return out
