"""The inputs of a run, as MCAP metadata: command line, versions, git commit, task file.

MCAP metadata records are maps of strings to strings. Nested values (lists, dicts) are
flattened into dotted keys (``arms.right.position_error_m.max``) so that Foxglove and Rerun
show them as readable rows; the key ``json`` holds the same content as one JSON document,
which is what fondue reads back (:func:`fondue_cli.logs.facts.decode_metadata`).
"""

from __future__ import annotations

import importlib.metadata
import json
import os
import shlex
import subprocess
import sys
from pathlib import Path

from fondue_cli.version import __version__

#: Distributions whose versions every log records (the ones that change what a run does).
DEPENDENCIES = ("numpy", "scipy", "clarabel", "pin", "example-robot-data", "pybullet",
                "foxglove-sdk", "mcap", "mcap-ros2-support", "rerun-sdk")


def versions() -> dict[str, str]:
    """``{"fondue": ..., "python": ..., dist: version}``; missing ones are left out."""
    out = {"fondue": __version__, "python": sys.version.split()[0]}
    for dist in DEPENDENCIES:
        try:
            out[dist] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            pass
    return out


def git_commit(start: str | os.PathLike | None = None) -> str | None:
    """The commit of the fondue checkout (with ``+dirty`` if it has changes), else None."""
    here = Path(start) if start else Path(__file__).resolve().parent
    try:
        sha = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=2)
        if sha.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=2)
        return sha.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def command_line() -> str:
    """The command that is running, as a shell would quote it."""
    prog = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "python"
    return shlex.join([prog, *sys.argv[1:]])


def flatten(value: object, prefix: str = "") -> dict[str, str]:
    """Nested dicts/lists -> ``{"a.b.0": "text"}``; scalars become their JSON text."""
    out: dict[str, str] = {}
    if isinstance(value, dict):
        for k, v in value.items():
            out.update(flatten(v, f"{prefix}.{k}" if prefix else str(k)))
    elif isinstance(value, (list, tuple)):
        if not value:
            out[prefix] = "[]"
        for i, v in enumerate(value):
            out.update(flatten(v, f"{prefix}.{i}" if prefix else str(i)))
    elif isinstance(value, str):
        out[prefix] = value
    else:
        out[prefix] = json.dumps(value)
    return out


def record(value: dict) -> dict[str, str]:
    """A metadata record for ``value``: flattened rows plus ``json`` (the exact content)."""
    rows = flatten(value)
    rows["json"] = json.dumps(value, allow_nan=False, default=_jsonable)
    return rows


def _jsonable(v: object) -> object:
    try:
        import numpy as np  # lazy: `fondue log` reads and repairs logs without numpy (~0.15 s)

        if isinstance(v, np.generic):
            return v.item()
        if isinstance(v, np.ndarray):
            return v.tolist()
    except ImportError:  # pragma: no cover
        pass
    raise TypeError(f"not JSON serialisable: {type(v).__name__}")
