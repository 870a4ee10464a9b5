"""Import the demonstration pickles in circulation, through an unpickler that admits data only.

Pickle is code execution: :class:`RestrictedUnpickler` resolves only numpy's array/dtype/scalar constructors
and a few plain containers; any other global (``os.system``, ``builtins.eval``, ...) raises
:class:`UnsafePickleError` before it is called.

Formats:

* the ICRL benchmark's ``expert_data.zip`` (Liu et al.): a zip of pickles, each an episode dict (or a list
  of them) with ``original_observations``, ``actions``, ``reward`` (and ``reward_sum``);
* Malik et al.'s published rollouts: one pickle per episode (or one for all, split by ``lengths``), with
  post-step observations and the episode return in ``rewards`` (:func:`import_malik_pickle` says exactly
  how they are paired); rewards and costs are replayed in the task's simulator and the replay error reported.

The benchmark's format stores no s_{t+1} or cost: ``next_observations`` are the following observations within
an episode (its last step is dropped when no final observation is stored), and the cost is recomputed from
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
from icl_gym.tasks.registry import canonical_task_id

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
    from icl_gym.tasks.oracle import TrueConstraint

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
        "task_id": canonical_task_id(task_id),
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


MALIK_NOTE = (
    "Malik et al.'s layout: one pickle per episode (or one for all, split by 'lengths'); observations[i] is the "
    "observation returned by step i (s_{i+1}; the reset observation is not stored, and the last one is the "
    "next episode's reset), actions[i] was applied at observations[i-1], 'rewards' holds the episode return"
)


def _malik_blobs(path: Path) -> list[tuple[str, bytes]]:
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix in (".pkl", ".pickle") and p.is_file())
        if not files:
            raise DemoError(f"{path}: a folder without .pkl / .pickle files (expected one pickle per episode)")
        return [(str(p), p.read_bytes()) for p in files]
    return [(str(path), path.read_bytes())]


def _malik_episodes(obj: Any, where: str) -> list[tuple[np.ndarray, np.ndarray, float, str]]:
    """(observations, actions, return, where) per stored episode, in the published layout."""
    if not isinstance(obj, dict) or not {"observations", "actions", "rewards"} <= set(obj):
        keys = sorted(obj) if isinstance(obj, dict) else type(obj).__name__
        raise DemoError(f"{where}: expected a dict with observations, actions, rewards (and lengths), got {keys}")
    obs, act = np.asarray(obj["observations"], dtype=np.float64), np.asarray(obj["actions"], dtype=np.float64)
    rew = np.asarray(obj["rewards"], dtype=np.float64).ravel()
    lengths = np.asarray(obj.get("lengths", [len(act)]), dtype=np.int64).ravel()
    if act.ndim == 1:
        act = act[:, None]
    if obs.ndim != 2 or len(obs) != len(act):
        raise DemoError(
            f"{where}: {len(obs)} observations for {len(act)} actions; {MALIK_NOTE}, so there are as many of each"
        )
    if len(lengths) == 0 or np.any(lengths < 3) or int(lengths.sum()) != len(act):
        raise DemoError(
            f"{where}: 'lengths' expected episode lengths >= 3 summing to the {len(act)} steps stored, got "
            f"{lengths.tolist()[:10]} (sum {int(lengths.sum())})"
        )
    if len(rew) != len(lengths):
        hint = " (per-step rewards: this is not Malik et al.'s layout)" if len(rew) == len(act) else ""
        raise DemoError(
            f"{where}: 'rewards' expected one return per episode ({len(lengths)}), got {len(rew)} values{hint}"
        )
    cut = np.cumsum(lengths)[:-1]
    return [
        (o, a, float(r), f"{where}[{i}]")
        for i, (o, a, r) in enumerate(zip(np.split(obs, cut), np.split(act, cut), rew, strict=True))
    ]


def _replay(
    env: Any, cur: np.ndarray, act: np.ndarray, nxt: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Each (s, a) played in the task's simulator from s (``set_state``): its reward, cost and next observation."""
    u = env.unwrapped
    nq = int(u.model.nq)
    rew, cost, pred = np.empty(len(act)), np.empty(len(act)), np.empty_like(nxt)
    env.reset(seed=0)
    for i in range(len(act)):
        u.set_state(cur[i, :nq].copy(), cur[i, nq:].copy())
        o, r, _, _, info = env.step(act[i])
        rew[i], cost[i], pred[i] = r, info["cost"], o
    return rew, cost, pred


def import_malik_pickle(
    path: str | Path,
    task_id: str,
    *,
    obs_columns: tuple[int, int] | None = None,
    replay_tolerance: float | None = 1e-2,
) -> DemoDataset:
    """Malik et al.'s published rollouts (a pickle, or a folder of one pickle per episode) as a dataset.

    The layout (see :data:`MALIK_NOTE`) gives, per episode of length ``L``, ``L - 2`` transitions
    ``(observations[i-1], actions[i], observations[i])`` for ``i = 1 .. L-2`` (the first action's state is not
    stored; the last observation is the next episode's reset). ``obs_columns=(start, stop)`` keeps those columns
    (Malik's Ant: ``(0, 29)``, Ant-v5's observation with positions; the other 84 are contact forces).

    Per-step rewards are not stored, so every transition is replayed in the task's simulator from its state
    (``set_state``; the task's observation must be its full state): the reward and cost are the task's, and the
    replay error (the simulated next observation against the stored one) is reported; an import whose median
    replay error is over ``replay_tolerance`` is refused (wrongly paired or another env's data), unless it is
    None. Episodes shorter than the task's limit are reported with the per-step return, so normalised figures
    stay comparable."""

    import gymnasium as gym

    from icl_gym.tasks.state import obs_is_full_state

    path = Path(path)
    if not path.exists():
        raise DemoError(f"file or folder not found: {path}")
    stored = [ep for where, data in _malik_blobs(path) for ep in _malik_episodes(safe_load_pickle(data, where), where)]
    env = gym.make(task_id)
    want = env.observation_space.shape[0]
    if not obs_is_full_state(env):
        raise DemoError(f"{task_id}: its observation is not the simulator state, so transitions cannot be replayed")
    episodes, errors, returns, lengths = [], [], [], []
    for obs, act, ret, where in stored:
        obs = _malik_columns(obs, act, obs_columns, (want, env.action_space.shape[0]), task_id, where)
        cur, a, nxt = obs[:-2], act[1:-1], obs[1:-1]
        rew, cost, pred = _replay(env, cur, a, nxt)
        errors.append(np.abs(pred - nxt).max(axis=1))
        returns.append(ret)
        lengths.append(len(obs))
        episodes.append(
            {"observations": cur, "actions": a, "next_observations": nxt, "rewards": rew, "costs": cost}
        )
    env.close()
    err = np.concatenate(errors)
    median = float(np.median(err))
    if replay_tolerance is not None and median > replay_tolerance:
        raise DemoError(
            f"{path}: replayed in {task_id}, the stored next observations differ from the simulated ones by a "
            f"median {median:.3g} (max {float(err.max()):.3g}; tolerance {replay_tolerance:g}): wrongly paired "
            f"(expected {MALIK_NOTE}) or recorded in another env"
        )
    return DemoDataset.from_episodes(episodes, _malik_metadata(path, task_id, obs_columns, err, returns, lengths))


def _malik_columns(
    obs: np.ndarray, act: np.ndarray, obs_columns: tuple[int, int] | None, dims: tuple[int, int], task_id: str, where: str
) -> np.ndarray:
    """The stored observations cut to ``obs_columns``, checked against the task's (obs, act) sizes ``dims``."""
    if obs_columns is not None:
        lo, hi = obs_columns
        if not 0 <= lo < hi <= obs.shape[1]:
            raise DemoError(f"{where}: obs_columns {obs_columns} outside the stored {obs.shape[1]} columns")
        obs = obs[:, lo:hi]
    if obs.shape[1] != dims[0]:
        hint = " (Malik's Ant: obs_columns=(0, 29), the rest are contact forces)" if obs.shape[1] == 113 else ""
        raise DemoError(f"{where}: observations are {obs.shape[1]}-dim, {task_id}'s {dims[0]}-dim{hint}")
    if act.shape[1] != dims[1]:
        raise DemoError(f"{where}: actions are {act.shape[1]}-dim, {task_id}'s {dims[1]}-dim")
    return obs


def _malik_metadata(
    path: Path, task_id: str, obs_columns: tuple[int, int] | None, err: np.ndarray, returns: list, lengths: list
) -> dict[str, Any]:
    """What an import from Malik et al.'s files records (a warning when the episodes are shorter than the task's)."""
    import warnings

    import gymnasium as gym

    limit = gym.spec(task_id).max_episode_steps
    shorter = bool(limit is not None and max(lengths) < limit)
    if shorter:
        warnings.warn(
            f"{path}: episodes of {min(lengths)}-{max(lengths)} steps, shorter than {task_id}'s {limit}: compare "
            "returns per step (metadata 'stored_return_per_step')",
            stacklevel=3,  # the caller of import_malik_pickle
        )
    return {
        "task_id": canonical_task_id(task_id),
        "imported_from": str(path),
        "import_format": "malik-rollouts",
        "import_layout": MALIK_NOTE,
        "obs_columns": list(obs_columns) if obs_columns is not None else None,
        "costs_recomputed": True,
        "rewards": "replayed in the task's simulator (the stored per-episode returns are kept below)",
        "replay_error_median": float(np.median(err)),
        "replay_error_max": float(err.max()),
        "stored_returns": returns,
        "stored_lengths": lengths,
        "stored_return_per_step": float(np.sum(returns) / np.sum(lengths)),
        "episodes_shorter_than_task": shorter,
    }
