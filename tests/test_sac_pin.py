"""ICLSAC.train must equal SB3's SAC.train when no cost is in play: notices an upstream change."""

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch as th
from stable_baselines3 import SAC

import icl_gym  # noqa: F401
from icl_gym.learn.sac import ICLSAC, CorrectedReplayBuffer


def _train(cls, **extra):
    th.manual_seed(0)
    np.random.seed(0)
    env = gym.make("ICL/PointNavConstrained-v0")
    model = cls(
        "MlpPolicy",
        env,
        learning_starts=50,
        batch_size=32,
        policy_kwargs={"net_arch": [16, 16]},
        seed=0,
        device="cpu",
        buffer_size=1000,
        **extra,
    )
    model.learn(150)
    return model.policy.state_dict()


def test_iclsac_matches_sb3_sac_without_a_cost():
    ours = _train(ICLSAC, replay_buffer_class=CorrectedReplayBuffer)
    ref = _train(SAC)
    assert ours.keys() == ref.keys()
    for k in ref:
        assert th.equal(ours[k], ref[k]), f"{k} differs from SB3 {stable_baselines3.__version__}'s SAC"
