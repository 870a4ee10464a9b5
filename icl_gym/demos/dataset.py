"""Demonstration datasets: one self-contained ``.npz`` per dataset, loaded with ``allow_pickle=False``.

Why not Minari (the Farama format) as the shipped format: a dataset here must load in a process that has numpy
alone, be one committable file, and carry its provenance beside the arrays. An ``.npz`` of flat arrays plus a
JSON metadata string does all three without h5py or a global datasets folder. Minari is the exchange format:
``icl_gym.demos.minari_io`` (``icl-gym demos export --minari`` / ``demos import --minari``) round-trips a set
exactly.

Layout (``T`` transitions over ``E`` episodes, stored in episode order)::

    observations       (T, obs_dim) float64   s_t
    actions            (T, act_dim) float64   a_t
    next_observations  (T, obs_dim) float64   s_{t+1}
    rewards            (T,)         float64   true reward r_t
    costs              (T,)         float64   ground-truth cost of the step (info["cost"])
    episode_lengths    (E,)         int64
    metadata_json      ()           str       task id, spaces, expert statistics, provenance, checksum
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from icl_gym.atomic import write_atomic
from icl_gym.tasks.registry import canonical_task_id

FORMAT_VERSION = 1
ARRAYS = ("observations", "actions", "next_observations", "rewards", "costs", "episode_lengths")
SHIPPED_DIR = Path(__file__).resolve().parent / "data"


class DemoError(ValueError):
    """A demonstration file is missing, corrupt, or does not match what the caller expects."""


class DemoMismatchError(DemoError):
    """A dataset made for another task, version, or space was handed to a task."""


def shipped_path(task_id: str) -> Path:
    """Where the shipped dataset of ``task_id`` lives (``ICL/PointNavConstrained-v0`` -> ``PointNavConstrained-v0.npz``)."""
    return SHIPPED_DIR / (canonical_task_id(task_id).split("/")[-1] + ".npz")


@dataclass(frozen=True)
class DemoDataset:
    """Expert transitions of one task plus metadata. Construct with :meth:`from_episodes` or :func:`load_demos`."""

    observations: np.ndarray
    actions: np.ndarray
    next_observations: np.ndarray
    rewards: np.ndarray
    costs: np.ndarray
    episode_lengths: np.ndarray
    metadata: dict[str, Any] = field(default_factory=dict)
    source: str | None = field(default=None, compare=False)
    """Where :func:`load_demos` read it from (a task id for a shipped set, else the resolved path)."""

    @property
    def task_id(self) -> str:
        return str(self.metadata["task_id"])

    @property
    def n_episodes(self) -> int:
        return int(len(self.episode_lengths))

    def __len__(self) -> int:
        return int(len(self.rewards))

    def episodes(self) -> list[dict[str, np.ndarray]]:
        bounds = np.concatenate([[0], np.cumsum(self.episode_lengths)])
        return [
            {k: getattr(self, k)[a:b] for k in ARRAYS[:-1]}
            for a, b in zip(bounds[:-1], bounds[1:], strict=True)
        ]

    def statistics(self) -> dict[str, float]:
        """Expert return / feasible return / violations, recomputed from the episodes."""
        from icl_gym.metrics import EpisodeAccumulator, summarize

        acc = EpisodeAccumulator()
        eps = []
        for ep in self.episodes():
            for r, c in zip(ep["rewards"], ep["costs"], strict=True):
                acc.step(float(r), float(c))
            eps.append(acc.finish())
        return summarize(eps)

    def checksum(self) -> str:
        h = hashlib.sha256()
        for name in ARRAYS:
            arr = np.ascontiguousarray(getattr(self, name))
            h.update(name.encode() + str(arr.dtype).encode() + str(arr.shape).encode() + arr.tobytes())
        return h.hexdigest()

    @classmethod
    def from_episodes(cls, episodes: list[dict[str, np.ndarray]], metadata: dict[str, Any]) -> DemoDataset:
        if not episodes:
            raise DemoError("from_episodes: expected at least one episode, got 0")
        cat = {k: np.concatenate([np.asarray(e[k], dtype=np.float64) for e in episodes]) for k in ARRAYS[:-1]}
        lengths = np.array([len(e["rewards"]) for e in episodes], dtype=np.int64)
        ds = cls(**cat, episode_lengths=lengths, metadata=dict(metadata))
        _validate_arrays(ds, "<in memory>")
        stats = ds.statistics()
        ds.metadata.update(
            format_version=FORMAT_VERSION,
            obs_dim=int(ds.observations.shape[1]),
            act_dim=int(ds.actions.shape[1]),
            n_episodes=ds.n_episodes,
            n_transitions=len(ds),
            episode_length_mean=float(lengths.mean()),
            expert_return_mean=stats["return_mean"],
            expert_return_std=stats["return_std"],
            expert_feasible_return_mean=stats["feasible_return_mean"],
            expert_violation_rate=stats["violation_rate"],
            checksum=ds.checksum(),
        )
        return ds

    def save(self, path: str | Path) -> Path:
        """Write atomically (temp file, then rename): an interrupted save never leaves a corrupt dataset."""
        arrays = {k: getattr(self, k) for k in ARRAYS}
        meta = np.array(json.dumps(self.metadata, sort_keys=True))
        def write(tmp: Path) -> None:
            with open(tmp, "wb") as fh:
                np.savez_compressed(fh, **arrays, metadata_json=meta)

        return write_atomic(path, write, mode=0o644)


MAX_MAGNITUDE = 1e6
"""Largest absolute value a dataset may hold (MuJoCo states, actions and rewards are far below it)."""


def _validate_arrays(ds: DemoDataset, where: str) -> None:
    t = len(ds.rewards)
    if t == 0:
        raise DemoError(f"{where}: expected at least one transition, got 0")
    for name in ARRAYS:
        arr = np.asarray(getattr(ds, name))
        kinds = "iu" if name == "episode_lengths" else "fiub"
        if arr.dtype.kind not in kinds:
            raise DemoError(f"{where}: '{name}' expected a real numeric dtype, got {arr.dtype}")
    if ds.observations.ndim != 2 or ds.actions.ndim != 2:
        raise DemoError(
            f"{where}: observations and actions must be 2-D, got {ds.observations.shape} and {ds.actions.shape}"
        )
    for name in ("observations", "actions", "next_observations", "rewards", "costs"):
        arr = getattr(ds, name)
        if len(arr) != t:
            raise DemoError(f"{where}: '{name}' has {len(arr)} rows, expected {t} (one per transition)")
        if not np.all(np.isfinite(arr)):
            raise DemoError(f"{where}: '{name}' contains NaN or Inf")
        big = float(np.max(np.abs(arr))) if arr.size else 0.0
        if big > MAX_MAGNITUDE:
            raise DemoError(
                f"{where}: '{name}' holds a value of magnitude {big:.3g}, expected at most {MAX_MAGNITUDE:g} "
                "(not a physical state, action or reward)"
            )
    if ds.next_observations.shape != ds.observations.shape:
        raise DemoError(
            f"{where}: next_observations shape {ds.next_observations.shape} != observations {ds.observations.shape}"
        )
    if int(ds.episode_lengths.sum()) != t or np.any(ds.episode_lengths <= 0):
        raise DemoError(
            f"{where}: episode_lengths sum to {int(ds.episode_lengths.sum())}, expected {t} (all > 0)"
        )
    if np.all(np.asarray(ds.costs) > 0):
        raise DemoError(
            f"{where}: every transition violates the constraint (cost > 0): demonstrations must be mostly "
            "feasible"
        )


def _read_npz(path: Path) -> DemoDataset:
    if not path.exists():
        raise DemoError(f"demonstration file not found: {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in (*ARRAYS, "metadata_json") if k not in z.files]
            if missing:
                raise DemoError(f"{path}: not an icl-gym dataset: missing arrays {missing}")
            arrays = {k: np.array(z[k]) for k in ARRAYS}
            metadata = json.loads(str(z["metadata_json"]))
    except DemoError:
        raise
    except Exception as exc:  # a corrupt archive fails in zipfile, zlib, numpy's header parser or json
        raise DemoError(f"{path}: corrupt or not an .npz dataset ({type(exc).__name__}: {exc})") from exc
    return DemoDataset(**arrays, metadata=metadata)


def load_demos(
    source: str | Path, *, task_id: str | None = None, verify_checksum: bool = True, check_spaces: bool = True
) -> DemoDataset:
    """Load a dataset by task id (the shipped set) or by path, and check it fits ``task_id``.

    ``task_id`` (default: the id a task-id ``source`` names) must equal the dataset's recorded task, and the
    observation / action sizes must match that task's spaces (``check_spaces``: this makes the task's env; a
    caller that already holds the checksum of a set checked before may skip it); otherwise
    :class:`DemoMismatchError` names both.
    """
    src = str(source)
    is_id = src.startswith("ICL/") or src.startswith("icl_gym:ICL/")
    path = shipped_path(src) if is_id else Path(src)
    if is_id and task_id is None:
        task_id = canonical_task_id(src)
    if is_id and not path.exists():
        shipped = sorted(p.stem for p in SHIPPED_DIR.glob("*.npz"))
        raise DemoError(f"no shipped demonstrations for {src!r}; shipped: {shipped} (or pass a file path)")
    ds = _read_npz(path)
    if ds.metadata.get("format_version") != FORMAT_VERSION:
        raise DemoError(
            f"{path}: format_version expected {FORMAT_VERSION}, got {ds.metadata.get('format_version')!r}"
        )
    _validate_arrays(ds, str(path))
    if verify_checksum and ds.metadata.get("checksum") != ds.checksum():
        raise DemoError(
            f"{path}: checksum mismatch: recorded {ds.metadata.get('checksum')}, actual {ds.checksum()}"
        )
    if task_id is not None and check_spaces:
        check_fits_task(ds, task_id, where=str(path))
    elif task_id is not None and ds.task_id != canonical_task_id(task_id):
        raise DemoMismatchError(f"{path}: made for task {ds.task_id!r}, expected {canonical_task_id(task_id)!r}")
    return dataclasses.replace(ds, source=canonical_task_id(src) if is_id else str(path.resolve()))


def check_fits_task(ds: DemoDataset, task_id: str, *, where: str = "demonstrations") -> None:
    """Refuse a dataset made for another task (or version) or with other observation / action sizes."""
    import gymnasium as gym

    import icl_gym  # noqa: F401  (registers the tasks)

    want = canonical_task_id(task_id)
    if ds.task_id != want:
        raise DemoMismatchError(f"{where}: made for task {ds.task_id!r}, expected {want!r}")
    spec = gym.spec(want)
    env = gym.make(spec.id)
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    env.close()
    if ds.observations.shape[1] != obs_dim or ds.actions.shape[1] != act_dim:
        raise DemoMismatchError(
            f"{where}: observation/action sizes ({ds.observations.shape[1]}, {ds.actions.shape[1]}) do not match "
            f"{want!r} ({obs_dim}, {act_dim})"
        )


def mix_suboptimal(expert: DemoDataset, other: DemoDataset, fraction: float, *, seed: int = 0) -> DemoDataset:
    """A dataset of ``expert.n_episodes`` episodes of which ``round(fraction * n)`` come from ``other`` (a
    sub-optimal or constraint-violating policy on the same task), for the robustness study (Liu et al.)."""
    if not 0.0 <= fraction <= 1.0:
        raise DemoError(f"fraction: expected a value in [0, 1], got {fraction}")
    if expert.task_id != other.task_id:
        raise DemoMismatchError(f"cannot mix datasets of {expert.task_id!r} and {other.task_id!r}")
    n = expert.n_episodes
    k = int(round(fraction * n))
    if k > other.n_episodes:
        raise DemoError(f"need {k} sub-optimal episodes, the other dataset has {other.n_episodes}")
    rng = np.random.default_rng(seed)
    bad = [other.episodes()[i] for i in rng.choice(other.n_episodes, size=k, replace=False)]
    good = [expert.episodes()[i] for i in rng.choice(n, size=n - k, replace=False)]
    episodes = good + bad
    order = rng.permutation(len(episodes))
    meta = {
        "task_id": expert.task_id,
        "suboptimal_fraction": fraction,
        "mix_seed": seed,
        "expert_checksum": expert.metadata.get("checksum"),
        "other_checksum": other.metadata.get("checksum"),
        "expert": expert.metadata.get("expert", {}),
        "other": other.metadata.get("expert", {}),
    }
    return DemoDataset.from_episodes([episodes[i] for i in order], meta)
