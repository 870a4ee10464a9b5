"""The run-directory layout that training writes and export / transfer read (one place)::

RUN/config.json          learner config, task id, demonstrations (path + checksum), package version
RUN/progress.csv         one row per epoch (docs/learner.md explains each column)
RUN/tb/                  TensorBoard events
RUN/checkpoints/latest.json   -> name of the newest complete checkpoint folder
RUN/checkpoints/epoch_NNNN/   model.pt (torch state dicts), replay.npz, state.json
RUN/cost_net.pt, RUN/cost_net.json    final constraint network (weights, constructor, normaliser)
RUN/cost_critic.pt               final Q_c (separate-critics variants), for the filter's long horizon
RUN/final_eval.json              final deterministic evaluation
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any


class RunDirError(ValueError):
    """A run directory is missing files, holds a corrupt checkpoint, or belongs to another configuration."""


def write_json_atomic(path: Path, payload: Any) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        json.dump(payload, fh, indent=2, sort_keys=True, default=_jsonable)
    os.replace(tmp, path)


def _jsonable(o: Any) -> Any:
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, tuple):
        return list(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def read_json(path: Path) -> Any:
    if not path.exists():
        raise RunDirError(f"missing file: {path}")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise RunDirError(f"{path}: corrupt JSON ({exc})") from exc


class RunDir:
    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    config = property(lambda self: self.root / "config.json")
    progress = property(lambda self: self.root / "progress.csv")
    tb = property(lambda self: self.root / "tb")
    checkpoints = property(lambda self: self.root / "checkpoints")
    cost_net = property(lambda self: self.root / "cost_net.pt")
    cost_net_meta = property(lambda self: self.root / "cost_net.json")
    cost_critic = property(lambda self: self.root / "cost_critic.pt")
    final_eval = property(lambda self: self.root / "final_eval.json")

    def latest_checkpoint(self) -> Path | None:
        pointer = self.checkpoints / "latest.json"
        if not pointer.exists():
            return None
        name = read_json(pointer)["name"]
        path = self.checkpoints / name
        if not path.is_dir():
            raise RunDirError(f"{pointer} names {name!r}, which does not exist")
        return path
