"""The run-directory layout that training writes and export / transfer read (one place)::

RUN/config.json          learner config, task id, demonstrations (path + checksum), package version
RUN/progress.csv         one row per epoch (docs/learner.md explains each column)
RUN/tb/                  TensorBoard events
RUN/checkpoints/latest.json   -> name of the newest complete checkpoint folder
RUN/checkpoints/epoch_NNNN/   model.pt (torch state dicts), replay.npz, state.json
RUN/cost_net.pt, RUN/cost_net.json    final constraint network (weights, constructor, normaliser)
RUN/cost_critic.pt               final Q_c (separate-critics variants), for the filter's long horizon
RUN/final_eval.json              final deterministic evaluation
RUN/evidence/epoch_NNNNN.npz     each epoch's evaluation episodes and counterfactual branches, with their
                                 return in excess of the demonstrator's (constraint recovery's input)
RUN/feasibility_net.pt, RUN/feasibility_net.json   the recovered constraint (recovery = "counterfactual")
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from icl_gym import atomic
from icl_gym.atomic import (  # re-exported: the run folder writes through them
    remove_stale_temps,
    save_npz_atomic,
    save_torch_atomic,
    write_json_atomic,
)

__all__ = ["RunDir", "RunDirError", "box_from_record", "box_record", "read_json", "remove_stale_temps", "save_npz_atomic", "save_torch_atomic",
           "write_json_atomic"]


class RunDirError(ValueError):
    """A run directory is missing files, holds a corrupt checkpoint, or belongs to another configuration."""


def box_record(space: Any) -> dict[str, Any]:
    """A Box space as JSON (infinite bounds as null): the run records its spaces, so export needs no env."""
    import numpy as np

    def conv(x: Any) -> list:
        return [None if not np.isfinite(v) else float(v) for v in np.asarray(x, dtype=np.float64).ravel()]

    return {"low": conv(space.low), "high": conv(space.high), "shape": list(space.shape), "dtype": str(space.dtype)}


def box_from_record(record: dict[str, Any]) -> Any:
    """The Box space :func:`box_record` wrote."""
    import numpy as np
    from gymnasium.spaces import Box

    dtype = np.dtype(record["dtype"])

    def arr(x: list, fill: float) -> np.ndarray:  # in the space's own dtype (the recorded floats came from it)
        return np.array([fill if v is None else v for v in x], dtype=np.float64).reshape(record["shape"]).astype(dtype)

    return Box(arr(record["low"], -np.inf), arr(record["high"], np.inf), dtype=dtype)


def read_json(path: Path) -> Any:
    """A run folder's JSON file; missing or corrupt raises :class:`RunDirError`."""
    return atomic.read_json(path, RunDirError, "run file")


CHECKPOINT_FILES = frozenset({"model.pt", "replay.npz", "state.json"})


class RunDir:
    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    def is_own_checkpoint(self, folder: Path) -> bool:
        """A checkpoint folder this project wrote (only its three files): the only kind it ever deletes."""
        return folder.is_dir() and {p.name for p in folder.iterdir()} <= CHECKPOINT_FILES

    config = property(lambda self: self.root / "config.json")
    progress = property(lambda self: self.root / "progress.csv")
    tb = property(lambda self: self.root / "tb")
    checkpoints = property(lambda self: self.root / "checkpoints")
    cost_net = property(lambda self: self.root / "cost_net.pt")
    cost_net_meta = property(lambda self: self.root / "cost_net.json")
    cost_critic = property(lambda self: self.root / "cost_critic.pt")
    final_eval = property(lambda self: self.root / "final_eval.json")
    evidence = property(lambda self: self.root / "evidence")
    feasibility_net = property(lambda self: self.root / "feasibility_net.pt")
    feasibility_meta = property(lambda self: self.root / "feasibility_net.json")

    def latest_checkpoint(self) -> Path | None:
        pointer = self.checkpoints / "latest.json"
        if not pointer.exists():
            return None
        name = read_json(pointer)["name"]
        path = self.checkpoints / name
        if not path.is_dir():
            raise RunDirError(f"{pointer} names {name!r}, which does not exist")
        return path
