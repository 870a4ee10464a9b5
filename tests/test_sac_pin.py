"""ICLSAC.train must equal SB3's SAC.train when no cost is in play: notices an upstream change."""

import gymnasium as gym
import numpy as np
import stable_baselines3
import torch as th
from stable_baselines3 import SAC

import icl_gym  # noqa: F401
from icl_gym.learn.sac import ICLSAC, CorrectedReplayBuffer


def _trained(cls, setup=None, **extra):
    th.manual_seed(0)
    np.random.seed(0)
    model = cls(
        "MlpPolicy",
        gym.make("ICL/PointNavConstrained-v0"),
        learning_starts=50,
        batch_size=32,
        policy_kwargs={"net_arch": [16, 16]},
        seed=0,
        device="cpu",
        buffer_size=1000,
        **extra,
    )
    if setup is not None:
        setup(model)
    model.learn(150)
    return model


def _train(cls, **extra):
    return _trained(cls, **extra).policy.state_dict()


def test_iclsac_matches_sb3_sac_without_a_cost():
    ours = _train(ICLSAC, replay_buffer_class=CorrectedReplayBuffer)
    ref = _train(SAC)
    assert ours.keys() == ref.keys()
    for k in ref:
        assert th.equal(ours[k], ref[k]), f"{k} differs from SB3 {stable_baselines3.__version__}'s SAC"


def test_fast_update_equals_sb3_up_to_rounding():
    """The fast path (foreach Adam / Polyak, no discarded critic weight gradients, the temperature's gradient in
    closed form, flat mode switches) is the same update, and leaves every module in SB3's mode."""
    fast = _trained(ICLSAC, replay_buffer_class=CorrectedReplayBuffer, fast_update=True)
    sb3 = _trained(SAC)
    ours, ref = fast.policy.state_dict(), sb3.policy.state_dict()
    for k in ref:
        assert th.allclose(ours[k], ref[k], rtol=1e-4, atol=1e-5), f"{k}: fast update drifts from SB3's SAC"
    assert th.allclose(fast.log_ent_coef, sb3.log_ent_coef, rtol=1e-5, atol=1e-6)
    for mode in (False, True, True, False):
        fast.policy.set_training_mode(mode)
        sb3.policy.set_training_mode(mode)
        flags = [(name, m.training) for name, m in fast.policy.named_modules()]
        assert flags == [(name, m.training) for name, m in sb3.policy.named_modules()]
        assert {t for name, t in flags if name.startswith(("actor", "critic."))} == {mode}


def test_fast_update_with_separate_critics_equals_the_slow_path():
    def with_cost(model):
        model.cost_fn = lambda obs, act: obs[:, :1].abs()
        model.penalty_weight = 1.0

    def run(fast: bool):
        model = _trained(
            ICLSAC,
            with_cost,
            replay_buffer_class=CorrectedReplayBuffer,
            separate_critics=True,
            fast_update=fast,
        )
        return model.policy.state_dict(), model.cost_critic.state_dict()

    (p_fast, q_fast), (p_slow, q_slow) = run(True), run(False)
    for ours, ref in ((p_fast, p_slow), (q_fast, q_slow)):
        for k in ref:
            assert th.allclose(ours[k], ref[k], rtol=1e-4, atol=1e-5), k


def test_the_fast_path_sends_float32_products_to_onednn_only_where_they_stay_float32(monkeypatch):
    """Inside the block the products go to oneDNN (where the probe found float32 accuracy on this CPU) and agree
    with float64 to float32 accuracy; torch's setting is restored afterwards, also after an error; where the
    probe says no, or the fast path is off, nothing changes."""
    import pytest

    from icl_gym.learn import sac

    matmul = th.backends.mkldnn.matmul
    before = matmul.fp32_precision
    a, b = th.randn(128, 256, dtype=th.float64), th.randn(256, 256, dtype=th.float64)
    exact = sac.onednn_float32_exact()
    with sac.float32_matmul_on_onednn():
        assert matmul.fp32_precision == ("bf16" if exact else before)
        out = a.float() @ b.float()
    assert float((out.double() - a @ b).abs().max() / (a @ b).abs().max()) < 1e-5
    assert matmul.fp32_precision == before
    with pytest.raises(KeyError), sac.float32_matmul_on_onednn(probe=False):
        raise KeyError("inside the block")
    assert matmul.fp32_precision == before
    with sac.float32_matmul_on_onednn(enabled=False, probe=False):
        assert matmul.fp32_precision == before
    seen: list[str] = []
    real = ICLSAC._train
    monkeypatch.setattr(ICLSAC, "_train", lambda self, *args: (seen.append(matmul.fp32_precision), real(self, *args)))
    for fast in (True, False):
        seen.clear()
        _trained(ICLSAC, replay_buffer_class=CorrectedReplayBuffer, fast_update=fast)
        assert seen and set(seen) == {"bf16" if fast and exact else before}, (fast, set(seen))
    assert matmul.fp32_precision == before
    monkeypatch.setattr(sac, "onednn_float32_exact", lambda: False)
    with sac.float32_matmul_on_onednn():
        assert matmul.fp32_precision == before
