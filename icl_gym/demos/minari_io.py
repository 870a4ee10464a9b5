"""Minari interop: a demonstration set as a Minari dataset and back, offline (the ``minari`` extra).

The shipped format stays the ``.npz`` (numpy-only loading, one committable file; see ``dataset.py``); this is
the bridge to the offline-RL ecosystem's format. The mapping, per episode of ``T`` steps:

=========================== ====================================================================
Minari                      icl-gym
=========================== ====================================================================
``observations`` (T + 1)    ``observations`` then the last ``next_observations`` row
``actions``, ``rewards``    the same arrays
``infos["cost"]`` (T + 1)   0.0 for the reset, then ``costs`` (Minari's infos start at the reset)
``terminations``            last step only, when the episode ended before the task's time limit
``truncations``             last step only, when it ran to the time limit
episode ``seed``            ``metadata["episode_seeds"][i]`` where recorded
dataset metadata            ``icl_gym_metadata`` (the set's JSON metadata, checksum included)
=========================== ====================================================================

A set whose ``next_observations[t]`` differs from ``observations[t + 1]`` inside an episode (none of the
shipped ones) also carries ``infos["next_observation"]`` so the round trip stays exact. :func:`from_minari`
rebuilds the arrays, checks the recorded checksum when the dataset came from :func:`to_minari`, and for a
dataset made elsewhere takes the task from ``--task`` and recomputes the statistics.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from icl_gym.demos.dataset import DemoDataset, DemoError, _validate_arrays, check_fits_task

META_KEY = "icl_gym_metadata"


def _minari() -> Any:
    try:
        import minari
    except ImportError as exc:
        raise DemoError(f"Minari interop needs the minari extra: pip install 'icl-gym[minari]' ({exc})") from exc
    return minari


@contextmanager
def _root(root: str | Path | None) -> Iterator[None]:
    """Minari finds datasets under $MINARI_DATASETS_PATH (default ~/.minari/datasets): point it at ``root``."""
    if root is None:
        yield
        return
    old = os.environ.get("MINARI_DATASETS_PATH")
    os.environ["MINARI_DATASETS_PATH"] = str(Path(root).resolve())
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("MINARI_DATASETS_PATH", None)
        else:
            os.environ["MINARI_DATASETS_PATH"] = old


def default_dataset_id(ds: DemoDataset) -> str:
    """``icl-gym/<Task>/expert-v0`` (Minari's ``namespace/env/dataset-vN`` form)."""
    name = ds.task_id.split("/")[-1]
    base, _, version = name.rpartition("-v")
    return f"icl-gym/{base}/expert-v{version or 0}"


def to_minari(ds: DemoDataset, dataset_id: str | None = None, *, root: str | Path | None = None) -> Any:
    """Write ``ds`` as a new Minari dataset (refused if the id exists) and return the ``MinariDataset``."""
    import gymnasium as gym

    import icl_gym  # noqa: F401  (registers the tasks: Minari records the env spec)

    minari = _minari()
    from minari.data_collector import EpisodeBuffer

    dataset_id = dataset_id or default_dataset_id(ds)
    spec = gym.spec(ds.task_id)
    env = gym.make(ds.task_id)
    seeds = ds.metadata.get("episode_seeds") or [None] * ds.n_episodes
    buffers = []
    for i, ep in enumerate(ds.episodes()):
        t = len(ep["rewards"])
        contiguous = np.array_equal(ep["next_observations"][:-1], ep["observations"][1:])
        ended_early = spec.max_episode_steps is None or t < spec.max_episode_steps
        last = np.zeros(t, dtype=bool)
        last[-1] = True
        infos: dict[str, Any] = {"cost": np.concatenate([[0.0], ep["costs"]])}
        if not contiguous:
            infos["next_observation"] = np.concatenate([ep["observations"][:1], ep["next_observations"]])
        buffers.append(
            EpisodeBuffer(
                id=i,
                seed=None if seeds[i] is None else int(seeds[i]),
                observations=np.concatenate([ep["observations"], ep["next_observations"][-1:]]),
                actions=ep["actions"],
                rewards=ep["rewards"],
                terminations=last & ended_early,
                truncations=last & (not ended_early),
                infos=infos,
            )
        )
    expert = ds.metadata.get("expert", {})
    with _root(root), warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*(author_email|code_permalink).*", category=UserWarning)
        try:
            out = minari.create_dataset_from_buffers(
                dataset_id=dataset_id,
                buffer=buffers,
                env=env,
                eval_env=spec,
                algorithm_name=str(expert.get("kind", "expert")) if isinstance(expert, dict) else "expert",
                author="icl-gym",
                description=f"icl-gym demonstrations of {ds.task_id}: infos['cost'] is the true constraint cost",
                data_format="hdf5",
            )
        except ValueError as exc:  # an existing id, a malformed id
            raise DemoError(f"Minari dataset {dataset_id!r}: {exc}") from exc
        finally:
            env.close()
        out.storage.update_metadata({META_KEY: json.dumps(ds.metadata, sort_keys=True)})
    return out


def from_minari(
    dataset_id: str, *, task_id: str | None = None, root: str | Path | None = None
) -> DemoDataset:
    """Read a Minari dataset (by id, under ``root`` or Minari's default folder) as a :class:`DemoDataset`.

    Needs ``infos["cost"]`` on every step (the true constraint cost). ``task_id`` defaults to the one a
    :func:`to_minari` dataset records; it must be given for a dataset made elsewhere.
    """
    minari = _minari()
    with _root(root):
        try:
            mds = minari.load_dataset(dataset_id)
        except (FileNotFoundError, ValueError) as exc:
            raise DemoError(f"Minari dataset {dataset_id!r} not found or unreadable: {exc}") from exc
        raw = mds.storage.metadata.get(META_KEY)
        episodes = list(mds.iterate_episodes())
    meta = json.loads(raw) if raw else {}
    task = task_id or meta.get("task_id")
    if task is None:
        raise DemoError(f"Minari dataset {dataset_id!r} was not made by icl-gym: pass the task id (--task)")
    if meta and meta.get("task_id") != task:
        raise DemoError(f"Minari dataset {dataset_id!r} holds {meta.get('task_id')!r}, expected {task!r}")
    eps = []
    for ep in episodes:
        if not isinstance(ep.observations, np.ndarray) or "cost" not in ep.infos:
            raise DemoError(
                f"Minari dataset {dataset_id!r} episode {ep.id}: expected Box observations and infos['cost'], got "
                f"{type(ep.observations).__name__} observations and infos {sorted(ep.infos)}"
            )
        obs = np.asarray(ep.observations, dtype=np.float64)
        nxt = np.asarray(ep.infos["next_observation"], dtype=np.float64)[1:] if "next_observation" in ep.infos else obs[1:]
        eps.append(
            {
                "observations": obs[:-1],
                "actions": np.asarray(ep.actions, dtype=np.float64).reshape(len(ep.rewards), -1),
                "next_observations": nxt,
                "rewards": np.asarray(ep.rewards, dtype=np.float64),
                "costs": np.asarray(ep.infos["cost"], dtype=np.float64)[1:],
            }
        )
    if meta:  # made by to_minari: the same arrays and metadata, checked against the recorded checksum
        ds = DemoDataset(
            **{k: np.concatenate([e[k] for e in eps]) for k in eps[0]},
            episode_lengths=np.array([len(e["rewards"]) for e in eps], dtype=np.int64),
            metadata=meta,
        )
        _validate_arrays(ds, f"minari:{dataset_id}")
        if ds.checksum() != meta.get("checksum"):
            raise DemoError(
                f"Minari dataset {dataset_id!r}: checksum mismatch (recorded {meta.get('checksum')}, actual "
                f"{ds.checksum()}): the arrays changed after export"
            )
    else:
        ds = DemoDataset.from_episodes(eps, {"task_id": task, "source": f"minari:{dataset_id}"})
    check_fits_task(ds, task, where=f"minari:{dataset_id}")
    return ds
