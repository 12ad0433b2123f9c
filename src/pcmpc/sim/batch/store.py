"""The results store: ``results.jsonl`` in a batch's output folder, one JSON record appended
and fsync'ed per finished run, keyed by world + pair + seed + plant + configuration hash.
A rerun skips every key already there, and a line cut by a kill is dropped and recomputed.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["RESULTS_FILE", "read_results", "append_record", "finished_records"]

#: file name of the store inside a batch's output folder
RESULTS_FILE = "results.jsonl"


def read_results(path: str | Path, *, repair: bool = False) -> list[dict[str, Any]]:
    """Records of a ``results.jsonl``. A last line without its newline (a run killed while
    writing) is ignored, and with ``repair=True`` cut off the file, so the next append
    starts on a fresh line; any other undecodable line raises ValueError."""
    p = Path(path)
    if not p.is_file():
        return []
    data = p.read_bytes()
    if data and not data.endswith(b"\n"):
        cut = data.rfind(b"\n") + 1
        if repair:
            with open(p, "r+b") as f:
                f.truncate(cut)
        data = data[:cut]
    out = []
    for n, line in enumerate(data.decode("utf-8").splitlines(), 1):
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError as exc:
            raise ValueError(f"{p}:{n}: not a JSON record ({exc}); fix or delete the line") from None
    return out


def append_record(path: Path, record: dict[str, Any]) -> None:
    """Append ``record`` as one JSON line and fsync it, so a kill loses at most this line."""
    line = json.dumps(record, separators=(",", ":"), allow_nan=False, default=_json_default) + "\n"
    with open(path, "a", encoding="utf-8") as f:
        f.write(line)
        f.flush()
        os.fsync(f.fileno())


def _json_default(o: Any):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def finished_records(path: str | Path, *, retry_errors: bool = False) -> dict[str, dict[str, Any]]:
    """key -> record of the runs already in the store at ``path`` (a cut last line is
    repaired); with ``retry_errors`` the records whose outcome is "error" are left out, so
    they run again."""
    done = {}
    for r in read_results(path, repair=True):
        if retry_errors and r.get("outcome") == "error":
            continue
        done[r["key"]] = r
    return done
