"""Expert trainer: trains, checkpoints as plain state, loads without pickle, resumes, refuses clobbering."""

import numpy as np
import pytest

from icl_gym.demos.collect import collect_demos
from icl_gym.demos.expert import load_expert, train_expert
from icl_gym.learn import RunDirError

TASK = "ICL/InvertedPendulumConstrained-v0"


def test_train_save_load_resume(tmp_path):
    out = tmp_path / "expert"
    rec = train_expert(TASK, out, seed=0, total_steps=2048, progress=False)
    assert rec["task_id"] == TASK and (out / "policy.pt").exists() and (out / "obs_rms.npz").exists()
    policy, record = load_expert(out)
    assert record["num_timesteps"] >= 2048
    a = policy(np.zeros(4))
    assert a.shape == (1,) and np.all(np.abs(a) <= 3)
    with pytest.raises(RunDirError, match="already holds an expert"):
        train_expert(TASK, out, total_steps=4096, progress=False)
    train_expert(TASK, out, total_steps=4096, resume=True, progress=False)
    _, record = load_expert(out)
    assert record["num_timesteps"] >= 4096
    ds = collect_demos(TASK, policy, 2, seed=0, keep_violating=True)
    assert ds.n_episodes == 2


def test_corrupt_expert_is_a_clear_error(tmp_path):
    out = tmp_path / "expert"
    train_expert(TASK, out, seed=0, total_steps=2048, progress=False)
    (out / "policy.pt").write_bytes(b"garbage")
    with pytest.raises(RunDirError, match="corrupt expert"):
        load_expert(out)
