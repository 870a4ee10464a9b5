"""Demonstrations: shipped sets, regeneration, loader checks, importers and the restricted unpickler."""

from __future__ import annotations

import os
import pickle
import zipfile
from pathlib import Path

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

ROOT = Path(__file__).resolve().parents[1]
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
        if not (ROOT / exp["path"] / "policy.pt").exists():
            pytest.skip("trained expert not committed: regenerate with train-expert, then the recorded command")
        _check_regenerates_from_committed_expert(ds, ROOT / exp["path"])
        return
    policy, _ = scripted_expert(ds.task_id)
    again = collect_demos(ds.task_id, policy, ds.n_episodes, seed=ds.metadata["episode_seeds"][0])
    if again.checksum() == ds.metadata["checksum"]:
        return
    # bit-for-bit only on the machine that made it: numpy's and MuJoCo's vectorised maths differ in the last
    # bits between CPUs (measured: up to 4e-12 over the shipped sets); the same episodes up to that rounding
    assert list(again.episode_lengths) == list(ds.episode_lengths)
    for field in ("observations", "actions", "rewards", "next_observations", "costs"):
        np.testing.assert_allclose(getattr(again, field), getattr(ds, field), rtol=1e-9, atol=1e-9, err_msg=field)


def _check_regenerates_from_committed_expert(ds: DemoDataset, path: os.PathLike) -> None:
    """A set made by a committed expert checkpoint: that checkpoint, on the first recorded episode seed, replays
    the set's first episode. Its first 10 steps must match to 1e-3: the policy runs in float32, whose last bits
    differ between torch builds and CPUs (measured: 3e-6 after one Half-Cheetah step under torch 2.16 against
    the 2.15 that made the set, 5e-4 after 20), and contact-rich dynamics amplify that over hundreds of steps;
    another checkpoint's actions differ by tenths. Bit-for-bit holds only on the machine that made the set.
    """
    from icl_gym.demos.expert import load_expert

    policy, record = load_expert(path)
    assert record["task_id"] == ds.task_id and record["num_timesteps"] == ds.metadata["expert"]["training_steps"]
    again = collect_demos(ds.task_id, policy, 1, seed=ds.metadata["episode_seeds"][0], max_attempts=1)
    n = 10
    for field in ("observations", "actions", "rewards"):
        np.testing.assert_allclose(getattr(again, field)[:n], getattr(ds, field)[:n], rtol=0, atol=1e-3, err_msg=field)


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


def _malik_layout(task: str, n_episodes: int, length: int, seed: int = 0) -> list[dict]:
    """Episodes recorded the way Malik et al.'s published rollouts are: a vector env's auto-reset, so
    observations[i] is what step i returned (the last one the next episode's reset), actions[i] was applied at
    observations[i-1] (the first at the unstored reset observation), rewards holds the episode return."""
    import gymnasium as gym

    env = gym.make(task)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out = []
    for _ in range(n_episodes):
        o_l, a_l, ret = [], [], 0.0
        for t in range(length):
            a = np.clip(np.array([1.0, 0.2]) + 0.3 * rng.standard_normal(2), -1, 1)
            obs, r, _, _, _ = env.step(a)
            ret += r
            if t == length - 1:  # auto-reset: the terminal observation is replaced by the next reset's
                obs, _ = env.reset()
            o_l.append(obs)
            a_l.append(a)
        out.append({"observations": np.array(o_l), "actions": np.array(a_l), "rewards": np.array([ret]),
                    "lengths": np.array([length])})
    return out


def test_import_malik_published_layout_replays_small(tmp_path):
    eps = _malik_layout(TASK, 3, 60)
    folder = tmp_path / "rollouts"
    folder.mkdir()
    for i, e in enumerate(eps):
        (folder / f"ep_{i:03d}.pkl").write_bytes(pickle.dumps(e))
    with pytest.warns(UserWarning, match="shorter than ICL/PointNavConstrained-v0's 200"):
        ds = import_malik_pickle(folder, TASK)
    assert ds.n_episodes == 3 and len(ds) == 3 * (60 - 2)
    assert ds.metadata["replay_error_max"] < 1e-9  # right pairing: the simulator reproduces every s'
    assert ds.metadata["stored_returns"] == pytest.approx([float(e["rewards"][0]) for e in eps])
    # the stored episodes' own transitions: (obs[i-1], act[i], obs[i]) for i = 1 .. L-2
    assert np.array_equal(ds.observations[:58], eps[0]["observations"][:58])
    assert np.array_equal(ds.actions[:58], eps[0]["actions"][1:59])
    # rewards are the task's per step: they sum to the stored return minus its first and last steps
    assert float(ds.rewards[:58].sum()) < eps[0]["rewards"][0] + 1.0
    # one file for all episodes, split by lengths
    one = {k: np.concatenate([e[k] for e in eps]) for k in ("observations", "actions", "rewards", "lengths")}
    (tmp_path / "all.pkl").write_bytes(pickle.dumps(one))
    with pytest.warns(UserWarning):
        both = import_malik_pickle(tmp_path / "all.pkl", TASK)
    assert np.array_equal(both.observations, ds.observations)


def test_import_malik_refuses_a_wrong_pairing_and_names_the_layout(tmp_path):
    e = _malik_layout(TASK, 1, 60)[0]
    shifted = dict(e, actions=np.roll(e["actions"], 1, axis=0))  # each action paired with the wrong state
    (tmp_path / "bad.pkl").write_bytes(pickle.dumps(shifted))
    with pytest.raises(DemoError, match=r"differ from the simulated ones by a median .*wrongly paired"):
        import_malik_pickle(tmp_path / "bad.pkl", TASK)
    per_step = dict(e, rewards=np.ones(60))
    (tmp_path / "per_step.pkl").write_bytes(pickle.dumps(per_step))
    with pytest.raises(DemoError, match=r"one return per episode \(1\), got 60 values \(per-step rewards"):
        import_malik_pickle(tmp_path / "per_step.pkl", TASK)
    wide = dict(e, observations=np.concatenate([e["observations"], np.zeros((60, 109))], axis=1))
    (tmp_path / "wide.pkl").write_bytes(pickle.dumps(wide))
    with pytest.raises(DemoError, match=r"observations are 113-dim, .*obs_columns=\(0, 29\)"):
        import_malik_pickle(tmp_path / "wide.pkl", TASK)
    with pytest.warns(UserWarning):
        ds = import_malik_pickle(tmp_path / "wide.pkl", TASK, obs_columns=(0, 4))
    assert ds.observations.shape[1] == 4
    (tmp_path / "empty").mkdir()
    with pytest.raises(DemoError, match="a folder without .pkl"):
        import_malik_pickle(tmp_path / "empty", TASK)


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

    e = _malik_layout(TASK, 1, 30)[0]
    obj = dict(e, lengths=np.array([33]))
    path = tmp_path / "rollouts.pkl"
    path.write_bytes(pickle.dumps(obj))
    with pytest.raises(DemoError, match="'lengths' expected episode lengths >= 3 summing to the 30 steps"):
        import_malik_pickle(path, TASK)

    class Bomb:
        def __reduce__(self):
            return (_reconstruct, (np.ndarray, (2**34,), b"b"))

    payload = pickle.dumps(Bomb(), protocol=2)
    assert len(payload) < 200
    with pytest.raises(UnsafePickleError, match="16.0 GiB\\) requested"):
        safe_load_pickle(payload, "bomb")


def test_scatter_task_expert_hugs_the_disc_from_every_side():
    """The spread-start task's demonstrations ride the disc's boundary (0.05 m margin) on both sides of it and
    never enter: the evidence a recovered set can be tight against."""
    from icl_gym.demos.collect import DETOUR_MARGINS, scripted_expert

    task = "ICL/PointNavScatterConstrained-v0"
    assert scripted_expert(task)[1]["margin"] == DETOUR_MARGINS[task] == 0.05
    assert scripted_expert(TASK)[1]["margin"] == 0.2
    ds = load_demos(task)
    xy = ds.observations[:, :2]
    d = np.linalg.norm(xy, axis=1)
    assert d.min() >= 0.5 and ds.costs.sum() == 0
    near = xy[d < 0.6]
    assert (near[:, 1] > 0.3).any() and (near[:, 1] < -0.3).any() and (near[:, 0] < -0.3).any()


def test_goals_task_expert_reaches_every_goal_round_the_disc_without_entering():
    """The goal-conditioned task's demonstrations: the detour expert reads the goal from the observation,
    rounds the disc on the side its straight path passes, never enters it, and reaches the goal."""
    from icl_gym.demos.collect import scripted_expert

    task = "ICL/PointNavGoalsConstrained-v0"
    ds = load_demos(task)
    assert ds.observations.shape[1] == 6 and ds.costs.sum() == 0 and len(ds.episode_lengths) >= 200
    d = np.linalg.norm(ds.observations[:, :2], axis=1)
    assert 0.5 <= d.min() < 0.6  # it hugs the disc (0.05 m margin) somewhere, and never enters
    last = ds.observations[np.cumsum(ds.episode_lengths) - 1]
    assert np.median(np.linalg.norm(last[:, :2] - last[:, 4:6], axis=1)) < 0.2
    expert, meta = scripted_expert(task)
    assert meta["margin"] == 0.05 and expert.goal_from_obs
    # both sides: goals straight behind the disc are reached over the top and from below
    near = ds.observations[d < 0.6, :2]
    assert (near[:, 1] > 0.3).any() and (near[:, 1] < -0.3).any() and (near[:, 0] > 0.3).any()

