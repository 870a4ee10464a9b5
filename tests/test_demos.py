"""Demonstrations: shipped sets, regeneration, loader checks, importers and the restricted unpickler."""

from __future__ import annotations

import io
import os
import pickle
import zipfile

import numpy as np
import pytest

from icl_gym.demos import DemoDataset, DemoError, DemoMismatchError, load_demos, shipped_path
from icl_gym.demos.collect import collect_demos
from icl_gym.demos.dataset import SHIPPED_DIR, check_fits_task
from icl_gym.demos.importers import (
    UnsafePickleError,
    import_benchmark_zip,
    import_malik_pickle,
    safe_load_pickle,
)

SHIPPED = sorted(p.stem for p in SHIPPED_DIR.glob("*.npz"))
TASK = "ICL/PointNavConstrained-v0"


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_dataset_loads_by_id_and_its_statistics_recompute(name):
    ds = load_demos(f"ICL/{name}")
    assert ds.costs.sum() == 0 and ds.metadata["expert_violation_rate"] == 0.0
    stats = ds.statistics()
    assert stats["return_mean"] == ds.metadata["expert_return_mean"]
    assert stats["feasible_return_mean"] == ds.metadata["expert_feasible_return_mean"]
    assert stats["return_std"] == ds.metadata["expert_return_std"]
    assert ds.n_episodes == ds.metadata["n_episodes"] and ds.checksum() == ds.metadata["checksum"]
    # within an episode, s_{t+1} of one transition is s_t of the next
    for ep in ds.episodes():
        assert np.array_equal(ep["next_observations"][:-1], ep["observations"][1:])


@pytest.mark.parametrize("name", SHIPPED)
def test_regenerating_the_shipped_set_gives_the_same_episodes(name):
    from icl_gym.demos.collect import scripted_expert

    ds = load_demos(f"ICL/{name}")
    if not ds.metadata["expert"]["kind"].startswith("scripted"):
        # a trained expert: regenerating needs `icl-gym demos train-expert` first (its directory is not shipped);
        # the record must say exactly how it was trained
        exp = ds.metadata["expert"]
        assert {"training_steps", "seed", "config", "eval_10_episodes"} <= set(exp) and exp[
            "training_steps"
        ] > 0
        assert ds.metadata["command"].startswith(f"icl-gym demos make {ds.task_id} --expert ")
        pytest.skip("trained expert: regenerate with train-expert, then the recorded command")
    policy, _ = scripted_expert(ds.task_id)
    again = collect_demos(ds.task_id, policy, ds.n_episodes, seed=ds.metadata["episode_seeds"][0])
    assert again.checksum() == ds.metadata["checksum"]


def test_loader_refuses_other_tasks_and_bad_files(tmp_path):
    ds = load_demos(TASK)
    with pytest.raises(
        DemoMismatchError,
        match="made for task 'ICL/PointNavConstrained-v0', expected 'ICL/PointNavGoalUpConstrained-v0'",
    ):
        load_demos(shipped_path(TASK), task_id="ICL/PointNavGoalUpConstrained-v0")
    other = DemoDataset(
        **{
            k: getattr(ds, k)
            for k in ("observations", "actions", "next_observations", "rewards", "costs", "episode_lengths")
        },
        metadata={**ds.metadata, "task_id": "ICL/SwimmerConstrained-v0"},
    )
    with pytest.raises(
        DemoMismatchError,
        match=r"observation/action sizes \(4, 2\) do not match 'ICL/SwimmerConstrained-v0' \(10, 2\)",
    ):
        check_fits_task(other, "ICL/SwimmerConstrained-v0")
    with pytest.raises(DemoError, match="demonstration file not found"):
        load_demos(tmp_path / "nope.npz")
    with pytest.raises(DemoError, match=r"no shipped demonstrations for 'ICL/NoSuchTask-v0'; shipped: \["):
        load_demos("ICL/NoSuchTask-v0")
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(shipped_path(TASK).read_bytes()[:1000])
    with pytest.raises(DemoError, match="corrupt or not an .npz dataset"):
        load_demos(trunc)
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"this is not a zip")
    with pytest.raises(DemoError, match="corrupt or not an .npz dataset"):
        load_demos(garbage)


def test_nan_and_inconsistent_arrays_are_refused(tmp_path):
    ds = load_demos(TASK)
    obs = ds.observations.copy()
    obs[3, 1] = np.nan
    bad = DemoDataset(
        obs, ds.actions, ds.next_observations, ds.rewards, ds.costs, ds.episode_lengths, dict(ds.metadata)
    )
    path = bad.save(tmp_path / "nan.npz")
    with pytest.raises(DemoError, match="'observations' contains NaN or Inf"):
        load_demos(path)
    short = DemoDataset(
        ds.observations,
        ds.actions[:-1],
        ds.next_observations,
        ds.rewards,
        ds.costs,
        ds.episode_lengths,
        dict(ds.metadata),
    )
    with pytest.raises(DemoError, match="'actions' has 9999 rows, expected 10000"):
        load_demos(short.save(tmp_path / "short.npz"), verify_checksum=False)
    tampered = DemoDataset(
        ds.observations,
        ds.actions,
        ds.next_observations,
        ds.rewards + 1.0,
        ds.costs,
        ds.episode_lengths,
        dict(ds.metadata),
    )
    with pytest.raises(DemoError, match="checksum mismatch"):
        load_demos(tampered.save(tmp_path / "tampered.npz"))


def test_save_is_atomic(tmp_path, monkeypatch):
    ds = load_demos(TASK)
    target = ds.save(tmp_path / "d.npz")
    before = target.read_bytes()

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", boom)
    with pytest.raises(OSError, match="disk full"):
        ds.save(target)
    assert target.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["d.npz"]


class _Evil:
    def __reduce__(self):
        return (os.system, ("echo pwned > /tmp/icl_gym_pwned",))


def test_restricted_unpickler_refuses_code(tmp_path):
    payload = pickle.dumps({"original_observations": _Evil()})
    with pytest.raises(UnsafePickleError, match="refused to unpickle global '(posix|os).system'"):
        safe_load_pickle(payload)
    assert not os.path.exists("/tmp/icl_gym_pwned")
    evil_zip = tmp_path / "expert_data.zip"
    with zipfile.ZipFile(evil_zip, "w") as z:
        z.writestr("ep0.pkl", payload)
    with pytest.raises(UnsafePickleError):
        import_benchmark_zip(evil_zip, TASK)
    with pytest.raises(DemoError, match="not a readable pickle"):
        safe_load_pickle(b"\x80\x04garbage")


def _episodes(n=3, steps=20, seed=0):
    ds = load_demos(TASK)
    return [e for e in ds.episodes()[:n]]


def test_import_benchmark_zip_round_trip(tmp_path):
    eps = _episodes()
    path = tmp_path / "expert_data.zip"
    with zipfile.ZipFile(path, "w") as z:
        for i, e in enumerate(eps):
            obs = np.concatenate([e["observations"], e["next_observations"][-1:]])
            z.writestr(
                f"traj{i}.pkl",
                pickle.dumps(
                    {
                        "original_observations": obs,
                        "actions": e["actions"],
                        "reward": e["rewards"],
                        "reward_sum": e["rewards"].sum(),
                    }
                ),
            )
    ds = import_benchmark_zip(path, TASK)
    assert ds.n_episodes == 3 and np.array_equal(
        ds.observations, np.concatenate([e["observations"] for e in eps])
    )
    assert ds.metadata["costs_recomputed"] and ds.costs.sum() == 0
    load_demos(ds.save(tmp_path / "imported.npz"), task_id=TASK)


def test_import_malik_pickle_round_trip(tmp_path):
    eps = _episodes()
    buf = io.BytesIO()
    pickle.dump(
        {
            "observations": np.concatenate([e["observations"] for e in eps]),
            "actions": np.concatenate([e["actions"] for e in eps]),
            "rewards": np.concatenate([e["rewards"] for e in eps]),
            "lengths": np.array([len(e["rewards"]) for e in eps]),
        },
        buf,
    )
    path = tmp_path / "rollouts.pkl"
    path.write_bytes(buf.getvalue())
    ds = import_malik_pickle(path, TASK)
    # no final observation stored: each episode loses its last step
    assert len(ds) == sum(len(e["rewards"]) - 1 for e in eps)
    assert ds.statistics()["violation_rate"] == 0.0


def test_suboptimal_mix():
    import gymnasium as gym

    from icl_gym.demos.dataset import mix_suboptimal

    expert = load_demos(TASK)
    goal = np.array(gym.make(TASK).unwrapped.goal)
    straight = collect_demos(
        TASK, lambda o: np.clip(3 * (goal - o[:2]) - o[2:], -1, 1), 30, seed=1000, keep_violating=True
    )
    mix = mix_suboptimal(expert, straight, 0.2, seed=0)
    assert mix.n_episodes == 50 and mix.metadata["suboptimal_fraction"] == 0.2
    assert mix.statistics()["violation_rate"] == pytest.approx(0.2)
    with pytest.raises(DemoError, match="need 40 sub-optimal episodes, the other dataset has 30"):
        mix_suboptimal(expert, straight, 0.8)


def _with(ds, **arrays):
    fields = {k: getattr(ds, k) for k in ("observations", "actions", "next_observations", "rewards", "costs", "episode_lengths")}
    fields.update(arrays)
    return DemoDataset(**fields, metadata=dict(ds.metadata))


@pytest.mark.parametrize(
    "edit, match",
    [
        (lambda ds: {k: getattr(ds, k)[:0] for k in ("observations", "actions", "next_observations", "rewards", "costs")}
         | {"episode_lengths": np.zeros(0, np.int64)}, "expected at least one transition, got 0"),
        (lambda ds: {"rewards": ds.rewards * 0 + 1e300}, "magnitude 1e\\+300, expected at most"),
        (lambda ds: {"observations": ds.observations.astype(np.complex128)}, "expected a real numeric dtype, got complex128"),
        (lambda ds: {"costs": np.ones_like(ds.costs)}, "every transition violates the constraint"),
    ],
)
def test_implausible_datasets_are_refused_up_front(tmp_path, edit, match):
    """Issue 12, finding 5: sets that used to load and then crash later or train on garbage."""
    ds = load_demos(TASK)
    path = tmp_path / "bad.npz"
    import json as _json

    bad = _with(ds, **edit(ds))
    np.savez(path, **{k: getattr(bad, k) for k in ("observations", "actions", "next_observations", "rewards",
                                                    "costs", "episode_lengths")},
             metadata_json=np.array(_json.dumps(ds.metadata)))
    with pytest.raises(DemoError, match=match):
        load_demos(path, verify_checksum=False)


def test_malik_pickle_with_inconsistent_lengths_and_a_pickle_bomb_are_refused(tmp_path):
    from numpy.core.multiarray import _reconstruct

    from icl_gym.demos.importers import UnsafePickleError, safe_load_pickle

    eps = _episodes()
    obj = {
        "observations": np.concatenate([e["observations"] for e in eps]),
        "actions": np.concatenate([e["actions"] for e in eps]),
        "rewards": np.concatenate([e["rewards"] for e in eps]),
        "lengths": np.array([len(e["rewards"]) for e in eps]) + 3,
    }
    path = tmp_path / "rollouts.pkl"
    path.write_bytes(pickle.dumps(obj))
    with pytest.raises(DemoError, match="'lengths' expected positive episode lengths summing to"):
        import_malik_pickle(path, TASK)

    class Bomb:
        def __reduce__(self):
            return (_reconstruct, (np.ndarray, (2**34,), b"b"))

    payload = pickle.dumps(Bomb(), protocol=2)
    assert len(payload) < 200
    with pytest.raises(UnsafePickleError, match="16.0 GiB\\) requested"):
        safe_load_pickle(payload, "bomb")
