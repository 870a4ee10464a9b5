"""Import the demonstration pickles in circulation, through an unpickler that admits data only.

Pickle is code execution: :class:`RestrictedUnpickler` resolves only numpy's array/dtype/scalar constructors
and a few plain containers; any other global (``os.system``, ``builtins.eval``, ...) raises
:class:`UnsafePickleError` before it is called.

Formats:

* the ICRL benchmark's ``expert_data.zip`` (Liu et al.): a zip of pickles, each an episode dict (or a list
  of them) with ``original_observations``, ``actions``, ``reward`` (and ``reward_sum``);
* Malik et al.'s rollout pickles: one dict with ``observations``, ``actions``, ``rewards``, ``lengths``
  (flat arrays split by ``lengths``, or lists of per-episode arrays).

Neither format stores s_{t+1} or the cost: ``next_observations`` are the following observations within an
episode (its last step is dropped when no final observation is stored), and the cost is recomputed from
``next_observations`` with the task's own constraint where it reads the observation (x position, zone);
otherwise the metadata says ``costs_recomputed = false`` and costs are 0.
"""

from __future__ import annotations

import io
import pickle
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from icl_gym.demos.dataset import DemoDataset, DemoError

_ALLOWED = {
    ("numpy.core.multiarray", "_reconstruct"),
    ("numpy._core.multiarray", "_reconstruct"),
    ("numpy.core.multiarray", "scalar"),
    ("numpy._core.multiarray", "scalar"),
    ("numpy", "ndarray"),
    ("numpy", "dtype"),
    ("numpy.core.numeric", "_frombuffer"),
    ("numpy._core.numeric", "_frombuffer"),
    ("builtins", "set"),
    ("builtins", "frozenset"),
    ("builtins", "complex"),
    ("collections", "OrderedDict"),
    ("_codecs", "encode"),
}


class UnsafePickleError(DemoError):
    """A pickle tried to load something other than plain containers and numpy arrays."""


MAX_ARRAY_BYTES = 2**31
"""Largest array a pickle may ask for (2 GiB): ``_reconstruct`` allocates the shape it is given before any data
arrives, so an 80-byte pickle could otherwise request 15 GiB."""


def _guarded_reconstruct(real: Any) -> Any:
    def reconstruct(subtype: Any, shape: Any, dtype: Any) -> Any:
        try:
            n = int(np.prod(np.asarray(shape, dtype=np.int64)))
            size = n * np.dtype(dtype).itemsize
        except (TypeError, ValueError, OverflowError):
            raise UnsafePickleError(f"array reconstruction with a malformed shape {shape!r}") from None
        if n < 0 or size > MAX_ARRAY_BYTES:
            raise UnsafePickleError(
                f"array of shape {shape!r} ({size / 2**30:.1f} GiB) requested; at most {MAX_ARRAY_BYTES / 2**30:.0f} "
                "GiB is admitted"
            )
        return real(subtype, shape, dtype)

    return reconstruct


def _guarded_frombuffer(real: Any) -> Any:
    def frombuffer(buf: Any, dtype: Any, shape: Any, order: Any) -> Any:
        want = int(np.prod(np.asarray(shape, dtype=np.int64))) * np.dtype(dtype).itemsize
        if want != len(buf):
            raise UnsafePickleError(f"array of shape {shape!r} from {len(buf)} bytes (expected {want})")
        return real(buf, dtype, shape, order)

    return frombuffer


class RestrictedUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> Any:
        if (module, name) in _ALLOWED:
            obj = super().find_class(module, name)
            if name == "_reconstruct":
                return _guarded_reconstruct(obj)
            if name == "_frombuffer":
                return _guarded_frombuffer(obj)
            return obj
        raise UnsafePickleError(
            f"refused to unpickle global '{module}.{name}': only numpy arrays and plain containers are admitted"
        )


def safe_load_pickle(data: bytes, where: str = "<bytes>") -> Any:
    try:
        return RestrictedUnpickler(io.BytesIO(data)).load()
    except UnsafePickleError as exc:
        raise UnsafePickleError(f"{where}: {exc}") from None
    except Exception as exc:  # truncated / not a pickle
        raise DemoError(f"{where}: not a readable pickle ({type(exc).__name__}: {exc})") from exc


def _episode(obs: np.ndarray, act: np.ndarray, rew: np.ndarray, where: str) -> dict[str, np.ndarray]:
    obs, act, rew = (np.asarray(x, dtype=np.float64) for x in (obs, act, rew))
    if act.ndim == 1:
        act = act[:, None]
    n = len(act)
    if len(obs) == n + 1:
        cur, nxt = obs[:-1], obs[1:]
    elif len(obs) == n:  # no final observation stored: drop the last step
        cur, nxt, act, rew, n = obs[:-1], obs[1:], act[:-1], rew[: n - 1], n - 1
    else:
        raise DemoError(
            f"{where}: {len(obs)} observations for {len(act)} actions (expected equal or one more)"
        )
    if len(rew) != n:
        raise DemoError(f"{where}: {len(rew)} rewards for {n} transitions")
    return {
        "observations": cur,
        "actions": act,
        "next_observations": nxt,
        "rewards": rew,
        "costs": np.zeros(n),
    }


def _recompute_costs(episodes: list[dict[str, np.ndarray]], task_id: str) -> bool:
    """Label each imported transition with the task's true constraint on its next state (the oracle)."""
    from icl_gym.oracle import TrueConstraint

    oracle = TrueConstraint(task_id)
    for ep in episodes:
        nxt = ep["next_observations"]
        if nxt.ndim != 2 or nxt.shape[1] != oracle.obs_dim:
            return False
        ep["costs"] = oracle.evaluate(nxt, np.zeros((len(nxt), oracle.act_dim)))["cost"].astype(np.float64)
    return True


def _finish(episodes: list[dict[str, np.ndarray]], task_id: str, source: str, fmt: str) -> DemoDataset:
    recomputed = _recompute_costs(episodes, task_id)
    meta = {
        "task_id": task_id.split(":")[-1],
        "imported_from": source,
        "import_format": fmt,
        "costs_recomputed": recomputed,
    }
    return DemoDataset.from_episodes(episodes, meta)


def import_benchmark_zip(path: str | Path, task_id: str) -> DemoDataset:
    """Liu et al.'s ``expert_data.zip`` (or a single pickle of that layout)."""
    path = Path(path)
    if not path.exists():
        raise DemoError(f"file not found: {path}")
    blobs: list[tuple[str, bytes]] = []
    if zipfile.is_zipfile(path):
        with zipfile.ZipFile(path) as z:
            blobs = [
                (f"{path}:{n}", z.read(n)) for n in sorted(z.namelist()) if n.endswith((".pkl", ".pickle"))
            ]
    else:
        blobs = [(str(path), path.read_bytes())]
    episodes = []
    for where, data in blobs:
        obj = safe_load_pickle(data, where)
        for i, ep in enumerate(obj if isinstance(obj, list) else [obj]):
            if not isinstance(ep, dict) or not {"original_observations", "actions", "reward"} <= set(ep):
                raise DemoError(f"{where}[{i}]: expected a dict with original_observations, actions, reward")
            episodes.append(
                _episode(ep["original_observations"], ep["actions"], ep["reward"], f"{where}[{i}]")
            )
    if not episodes:
        raise DemoError(f"{path}: no episode pickles found")
    return _finish(episodes, task_id, str(path), "icrl-benchmark")


def import_malik_pickle(path: str | Path, task_id: str) -> DemoDataset:
    """Malik et al.'s rollout pickle: ``observations``, ``actions``, ``rewards``, ``lengths``."""
    path = Path(path)
    if not path.exists():
        raise DemoError(f"file not found: {path}")
    obj = safe_load_pickle(path.read_bytes(), str(path))
    if not isinstance(obj, dict) or not {"observations", "actions", "rewards"} <= set(obj):
        raise DemoError(f"{path}: expected a dict with observations, actions, rewards (and lengths)")
    obs, act, rew = obj["observations"], obj["actions"], obj["rewards"]
    if isinstance(obs, list | tuple):
        parts = list(zip(obs, act, rew, strict=True))
    else:
        lengths = np.asarray(obj.get("lengths", [len(rew)]), dtype=np.int64).ravel()
        n = len(np.asarray(rew))
        if len(lengths) == 0 or np.any(lengths <= 0) or int(lengths.sum()) != n:
            raise DemoError(
                f"{path}: 'lengths' expected positive episode lengths summing to the {n} transitions, got "
                f"{len(lengths)} lengths summing to {int(lengths.sum())}"
            )
        cut = np.cumsum(lengths)[:-1]
        parts = list(
            zip(
                np.split(np.asarray(obs), cut),
                np.split(np.asarray(act), cut),
                np.split(np.asarray(rew), cut),
                strict=True,
            )
        )
    episodes = [_episode(o, a, r, f"{path}[{i}]") for i, (o, a, r) in enumerate(parts)]
    return _finish(episodes, task_id, str(path), "malik-rollouts")
