"""Minari interop: the shipped sets round-trip through a real Minari (HDF5) dataset, offline."""

import numpy as np
import pytest

pytest.importorskip("minari")
pytest.importorskip("h5py")

from icl_gym.demos import load_demos  # noqa: E402
from icl_gym.demos.dataset import ARRAYS, DemoError, DemoMismatchError  # noqa: E402
from icl_gym.demos.minari_io import default_dataset_id, from_minari, to_minari  # noqa: E402

PN = "ICL/PointNavConstrained-v0"


@pytest.mark.parametrize("task", [PN, "ICL/InvertedPendulumConstrained-v0", "ICL/Walker2dConstrained-v0"])
def test_shipped_set_round_trips_with_equal_arrays(task, tmp_path):
    ds = load_demos(task)
    mds = to_minari(ds, root=tmp_path)
    assert mds.spec.dataset_id == default_dataset_id(ds)
    assert (mds.total_episodes, mds.total_steps) == (ds.n_episodes, len(ds))
    back = from_minari(mds.spec.dataset_id, root=tmp_path)
    for name in ARRAYS:
        assert np.array_equal(getattr(back, name), getattr(ds, name)), name
        assert getattr(back, name).dtype == getattr(ds, name).dtype
    assert back.metadata == ds.metadata


def test_minari_layout_follows_its_conventions(tmp_path):
    import gymnasium as gym

    ds = load_demos(PN)
    mds = to_minari(ds, "icl-gym/pn/test-v1", root=tmp_path)
    limit = gym.spec(PN).max_episode_steps
    for ep, mine, seed in zip(mds.iterate_episodes(), ds.episodes(), ds.metadata["episode_seeds"], strict=True):
        t = len(mine["rewards"])
        assert ep.observations.shape == (t + 1, ds.observations.shape[1])
        assert np.array_equal(ep.observations[-1], mine["next_observations"][-1])
        assert ep.infos["cost"].shape == (t + 1,) and ep.infos["cost"][0] == 0.0
        assert np.array_equal(ep.infos["cost"][1:], mine["costs"])
        assert ep.truncations.sum() + ep.terminations.sum() == 1
        assert bool(ep.truncations[-1]) == (t == limit)
        assert next(iter(mds.storage.get_episode_metadata([ep.id])))["seed"] == seed
    env = mds.recover_environment()
    assert env.spec.id == PN
    env.close()


def test_existing_missing_and_malformed_ids_are_clear_errors(tmp_path):
    ds = load_demos(PN)
    to_minari(ds, root=tmp_path)
    with pytest.raises(DemoError, match="already exists"):
        to_minari(ds, root=tmp_path)
    with pytest.raises(DemoError, match="not found or unreadable"):
        from_minari("icl-gym/nope/x-v0", root=tmp_path)
    with pytest.raises(DemoError, match="Malformed dataset ID"):
        to_minari(ds, "no version", root=tmp_path)
    with pytest.raises(DemoError, match="holds 'ICL/PointNavConstrained-v0', expected 'ICL/PointNavHeavyConstrained-v0'"):
        from_minari(default_dataset_id(ds), task_id="ICL/PointNavHeavyConstrained-v0", root=tmp_path)


def test_arrays_changed_after_export_are_refused(tmp_path):
    import h5py

    ds = load_demos(PN)
    mds = to_minari(ds, root=tmp_path)
    path = tmp_path / "icl-gym" / "PointNavConstrained" / "expert-v0" / "data" / "main_data.hdf5"
    with h5py.File(path, "r+") as f:
        f["episode_3"]["rewards"][5] += 1.0
    with pytest.raises(DemoError, match="checksum mismatch"):
        from_minari(mds.spec.dataset_id, root=tmp_path)


def _foreign(tmp_path, dataset_id, ds, with_cost=True, obs_dim=None):
    """A Minari dataset made without icl-gym (no icl-gym metadata), from the same episodes."""
    import gymnasium as gym
    import minari
    from minari.data_collector import EpisodeBuffer

    import icl_gym  # noqa: F401

    env = gym.make(PN)
    bufs = []
    for i, ep in enumerate(ds.episodes()[:5]):
        t = len(ep["rewards"])
        obs = np.concatenate([ep["observations"], ep["next_observations"][-1:]])
        if obs_dim is not None:
            obs = obs[:, :obs_dim]
        infos = {"cost": np.concatenate([[0.0], ep["costs"]])} if with_cost else {"x": np.zeros(t + 1)}
        bufs.append(EpisodeBuffer(id=i, observations=obs, actions=ep["actions"], rewards=ep["rewards"],
                                  terminations=np.zeros(t, bool), truncations=np.eye(1, t, t - 1, dtype=bool)[0],
                                  infos=infos))
    import os

    os.environ["MINARI_DATASETS_PATH"] = str(tmp_path)
    try:
        minari.create_dataset_from_buffers(dataset_id, bufs, env=env, eval_env=PN, author="someone", algorithm_name="x",
                                           description="x", code_permalink="x", author_email="x", data_format="hdf5")
    finally:
        del os.environ["MINARI_DATASETS_PATH"]


def test_a_dataset_made_elsewhere_imports_with_its_task(tmp_path):
    ds = load_demos(PN)
    _foreign(tmp_path, "other/pn-v0", ds)
    with pytest.raises(DemoError, match="not made by icl-gym: pass the task id"):
        from_minari("other/pn-v0", root=tmp_path)
    got = from_minari("other/pn-v0", task_id=PN, root=tmp_path)
    assert got.n_episodes == 5 and got.task_id == PN
    assert got.metadata["source"] == "minari:other/pn-v0"
    n = int(ds.episode_lengths[:5].sum())
    assert np.array_equal(got.rewards, ds.rewards[:n]) and np.array_equal(got.costs, ds.costs[:n])
    assert got.metadata["expert_return_mean"] == pytest.approx(ds.rewards[:n].sum() / 5)


def test_a_dataset_without_costs_or_of_another_shape_is_refused(tmp_path):
    ds = load_demos(PN)
    _foreign(tmp_path, "other/nocost-v0", ds, with_cost=False)
    with pytest.raises(DemoError, match="expected Box observations and infos\\['cost'\\], got ndarray observations and infos \\['x'\\]"):
        from_minari("other/nocost-v0", task_id=PN, root=tmp_path)
    _foreign(tmp_path, "other/small-v0", ds, obs_dim=2)
    with pytest.raises(DemoMismatchError, match="do not match"):
        from_minari("other/small-v0", task_id=PN, root=tmp_path)


def test_cli_export_then_import(tmp_path, capsys):
    from icl_gym.cli import EXIT_USER_ERROR, main

    root = str(tmp_path / "m")
    assert main(["demos", "export", PN, "--minari", "icl-gym/pn/cli-v0", "--minari-root", root]) == 0
    assert "icl-gym/pn/cli-v0: 50 episodes, 10000 steps" in capsys.readouterr().out
    out = tmp_path / "back.npz"
    assert main(["demos", "import", "--minari", "icl-gym/pn/cli-v0", "--minari-root", root, "--out", str(out)]) == 0
    assert load_demos(out, task_id=PN).checksum() == load_demos(PN).checksum()
    assert main(["demos", "import", "x.zip", "--minari", "icl-gym/pn/cli-v0", "--out", str(out)]) == EXIT_USER_ERROR
    assert "expected a dataset id instead of PATH" in capsys.readouterr().err
    assert main(["demos", "import", "--out", str(out)]) == EXIT_USER_ERROR
    assert "expected PATH, --task and --format" in capsys.readouterr().err
