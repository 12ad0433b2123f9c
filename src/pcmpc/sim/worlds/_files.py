"""File reading shared by the YAML-based world loaders."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from .types import WorldFileError


def existing_file(path: str | Path) -> Path:
    """``path`` as a Path; WorldFileError "no such file" when it is not a file."""
    p = Path(path)
    if not p.is_file():
        raise WorldFileError(p, "no such file")
    return p


def read_yaml_mapping(p: Path) -> dict[str, Any]:
    """The top-level mapping of a YAML file; WorldFileError when unreadable, invalid or not a mapping."""
    try:
        data = yaml.safe_load(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise WorldFileError(p, f"cannot read: {exc}") from None
    except yaml.YAMLError as exc:
        raise WorldFileError(p, f"invalid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise WorldFileError(p, f"top level must be a mapping, got {type(data).__name__}")
    return data
