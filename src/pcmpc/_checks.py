"""Validation of values where they enter (configs, API calls, files): one implementation,
messages that name the field and the value."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

__all__ = ["finite_float", "positive_float", "real_array", "vector", "read_yaml"]


def finite_float(name: str, value: Any) -> float:
    """``value`` as a finite float; booleans and non-numbers are refused."""
    if isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    try:
        out = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return out


def positive_float(name: str, value: Any, *, allow_zero: bool = False) -> float:
    """A finite float > 0 (or >= 0 with allow_zero)."""
    out = finite_float(name, value)
    if out < 0 or (out == 0 and not allow_zero):
        raise ValueError(f"{name} must be {'>= 0' if allow_zero else '> 0'}, got {value!r}")
    return out


def real_array(name: str, value: Any) -> np.ndarray:
    """``value`` as a float64 array, refusing what would convert silently wrong: only
    integer and floating dtypes are accepted (NumPy would turn True into 1.0, drop an
    imaginary part, or parse the string "1" as 1.0). Finiteness is the caller's check."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be an array of real numbers, got {type(value).__name__}") from None
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name} must hold real numbers, got dtype {arr.dtype} ({type(value).__name__})")
    return arr.astype(float, copy=False)


def vector(name: str, value: Any, size: int) -> np.ndarray:
    """A finite float array of shape (size,) (a fresh copy)."""
    arr = real_array(name, value)
    if arr.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {arr.tolist()}")
    return arr.copy()


def read_yaml(path: str | Path, what: str) -> Any:
    """Parse a YAML file; ValueError "<path>: cannot read <what> (...)" or "<path>: not
    valid YAML (...)" instead of OSError / UnicodeDecodeError / YAMLError."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"{path}: cannot read {what} ({exc.strerror})") from None
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: cannot read {what} (not UTF-8 text: {exc.reason})") from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid YAML ({exc})") from None
