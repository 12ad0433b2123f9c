"""Validation of values where they enter (configs, API calls, files): one implementation,
messages that name the field and the value."""

from __future__ import annotations

import dataclasses
import enum
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

__all__ = ["finite_float", "positive_float", "int_at_least", "choice", "real_array", "vector", "bounded", "points_2d",
           "read_yaml", "to_plain", "dataclass_from_dict", "load_yaml_config", "save_yaml_config"]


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


def int_at_least(name: str, value: Any, low: int) -> int:
    """An integer >= low; integral floats (3.0) are accepted, booleans are not."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer, float)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if isinstance(value, float):
        if not value.is_integer():
            raise ValueError(f"{name} must be an integer, got {value!r}")
        value = int(value)
    if value < low:
        raise ValueError(f"{name} must be >= {low}, got {value!r}")
    return int(value)


def choice(name: str, value: Any, cls: type[enum.Enum]) -> Any:
    """``value`` as a member of the string enum ``cls``, or a ValueError listing the choices."""
    try:
        return cls(value)
    except ValueError:
        allowed = ", ".join(m.value for m in cls)
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}") from None


def to_plain(obj: Any) -> Any:
    """A dataclass tree as plain data (dicts, lists, floats, strings): the YAML schema."""
    if dataclasses.is_dataclass(obj):
        return {f.name: to_plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, tuple):
        return [to_plain(x) for x in obj]
    return obj


def dataclass_from_dict(cls: type, data: Any, where: str) -> Any:
    """cls(**data), refusing a non-mapping and unknown keys by name (missing keys take defaults)."""
    if not isinstance(data, dict):
        raise ValueError(f"{where} must be a mapping, got {data!r}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {unknown}; allowed: {sorted(names)}")
    return cls(**data)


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


def points_2d(name: str, value: Any, hint: str = "") -> np.ndarray:
    """A finite (P, 2) float64 C-contiguous array (P may be 0); (P, 3) keeps x, y. ``hint``
    is appended to the message about non-finite points (what the caller should do)."""
    arr = real_array(name, value)
    if arr.size == 0:
        return np.zeros((0, 2))
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise ValueError(f"{name} must have shape (P, 2) or (P, 3), got shape {arr.shape}")
    arr = arr[:, :2]
    if not np.all(np.isfinite(arr)):
        bad = int(np.count_nonzero(~np.isfinite(arr).all(axis=1)))
        raise ValueError(f"{name} has {bad} point(s) with NaN or inf coordinates{hint}")
    return np.ascontiguousarray(arr, dtype=float)


def load_yaml_config(path: str | Path, what: str, from_dict) -> Any:
    """``from_dict(data)`` of a YAML file (an empty file means all defaults); ValueError
    names the file on unreadable YAML or invalid values."""
    path = Path(path)
    data = read_yaml(path, what)
    try:
        return from_dict({} if data is None else data)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None


def save_yaml_config(config: Any, path: str | Path) -> None:
    """Write a config's ``to_dict()`` as YAML (round-trips through load_yaml_config)."""
    Path(path).write_text(yaml.safe_dump(config.to_dict(), sort_keys=False))


def bounded(name: str, arr: np.ndarray, limit: float, unit: str) -> np.ndarray:
    """``arr`` unchanged if every |entry| <= limit, else a ValueError naming ``name``: huge
    finite values (1e308) are units or estimator errors, and would overflow downstream."""
    if arr.size and float(np.max(np.abs(arr))) > limit:
        raise ValueError(f"{name} has an entry of magnitude {float(np.max(np.abs(arr))):.3g} {unit}, "
                         f"more than {limit:g} {unit}: a units or estimator error?")
    return arr
