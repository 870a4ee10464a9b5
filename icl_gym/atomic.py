"""Atomic file writes (one place): write to ``.NAME.<random>.tmp`` beside the target, then rename over it; and
the JSON / torch / npz writers built on it, and the JSON and TOML readers with typed errors. The bottom layer:
every part of the package writes and reads its files through here.

A process killed mid-write leaves the target as it was and, at worst, a ``.NAME.<pid>-*.tmp`` file, which
:func:`remove_stale_temps` (called on the next start of a run, and by every write to the same name) deletes once
the process that wrote it is gone: two processes may write the same file at once (the shards of a sweep writing
its spec and summary), and a live writer's temp file is not stale.
"""

from __future__ import annotations

import json
import os
import re
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def write_atomic(path: str | Path, write: Callable[[Path], Any], mode: int | None = None) -> Path:
    """Call ``write(temp path)`` for a temp file beside ``path``, then rename it to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    for leftover in path.parent.glob(f".{path.name}.*.tmp"):
        _remove_if_stale(leftover)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.{os.getpid()}-", suffix=".tmp")
    os.close(fd)
    try:
        write(Path(tmp))
        if mode is not None:
            os.chmod(tmp, mode)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def remove_stale_temps(folder: Path) -> None:
    """Delete the temp files :func:`write_atomic` leaves when killed (``.NAME.<pid>-*.tmp`` of a process that
    is gone; one without a process id, from an older version, counts as stale)."""
    if folder.is_dir():
        for f in folder.glob(".*.tmp"):
            if f.is_file():
                _remove_if_stale(f)


_TEMP_PID = re.compile(r"\.(\d+)-\w+\.tmp$")  # .NAME.<pid>-<mkstemp's random letters>.tmp


def _remove_if_stale(tmp: Path) -> None:
    """Unlink ``tmp`` unless the process whose id its name carries is still running (it may be writing it)."""
    match = _TEMP_PID.search(tmp.name)
    if match is not None and _process_alive(int(match.group(1))):
        return
    tmp.unlink(missing_ok=True)


def _process_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):  # another user's process (alive), or not a process id at all
        return True
    return True


def _text(path: str | Path, error: type[Exception], what: str) -> str:
    p = Path(path)
    if not p.is_file():
        raise error(f"{what} not found: {p}")
    return p.read_text()


def read_toml(path: str | Path, error: type[Exception], what: str = "file") -> dict[str, Any]:
    """Parse a TOML file; a missing file or invalid TOML raises ``error`` naming the file (``what`` names
    the kind of file in the not-found message)."""
    try:
        return tomllib.loads(_text(path, error, what))
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{path}: not valid TOML: {exc}") from exc


def read_json(path: str | Path, error: type[Exception], what: str = "file") -> Any:
    """Parse a JSON file; a missing file or corrupt JSON raises ``error`` naming the file."""
    try:
        return json.loads(_text(path, error, what))
    except json.JSONDecodeError as exc:
        raise error(f"{path}: corrupt JSON ({exc})") from exc


def write_json_atomic(path: Path, payload: Any) -> None:
    text = json.dumps(payload, indent=2, sort_keys=True, default=_jsonable)
    write_atomic(path, lambda tmp: tmp.write_text(text))


def save_torch_atomic(obj: Any, path: Path) -> None:
    """``torch.save`` through :func:`icl_gym.atomic.write_atomic`: a kill mid-save leaves no truncated file."""
    import torch as th

    write_atomic(path, lambda tmp: th.save(obj, tmp))


def save_npz_atomic(path: Path, **arrays: Any) -> None:
    write_atomic(path, lambda tmp: _savez(tmp, arrays))


def _savez(tmp: Path, arrays: dict[str, Any]) -> None:
    """``np.savez`` into exactly ``tmp`` (given a name, numpy would append ``.npz``)."""
    import numpy as np

    with open(tmp, "wb") as fh:
        np.savez(fh, **arrays)


def _jsonable(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")
