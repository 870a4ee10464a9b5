"""Expert trainer: trains, checkpoints as plain state, loads without pickle, resumes, refuses clobbering."""

import json

import numpy as np
import pytest

from icl_gym.demos.collect import collect_demos
from icl_gym.demos.expert import ExpertError, load_expert, train_expert

TASK = "ICL/InvertedPendulumConstrained-v0"


def test_train_save_load_resume(tmp_path):
    out = tmp_path / "expert"
    rec = train_expert(TASK, out, seed=0, total_steps=2048, progress=False)
    assert rec["task_id"] == TASK and (out / "policy.pt").exists() and (out / "obs_rms.npz").exists()
    policy, record = load_expert(out)
    assert record["num_timesteps"] >= 2048
    a = policy(np.zeros(4))
    assert a.shape == (1,) and np.all(np.abs(a) <= 3)
    with pytest.raises(ExpertError, match="already holds an expert"):
        train_expert(TASK, out, total_steps=4096, progress=False)
    train_expert(TASK, out, total_steps=4096, resume=True, progress=False)
    _, record = load_expert(out)
    assert record["num_timesteps"] >= 4096
    ds = collect_demos(TASK, policy, 2, seed=0, keep_violating=True)
    assert ds.n_episodes == 2


def test_sac_resume_continues_on_the_saved_replay_buffer_and_refills_without_it(tmp_path):
    """An off-policy checkpoint saves its replay buffer beside it (``replay.npz``, not committed): a resume loads
    the whole buffer and continues without a refill; a buffer from another step count, a corrupt one or none at
    all falls back to the refill (with a message), and the checkpoint itself still loads."""
    from unittest import mock

    import icl_gym.demos.expert as ex

    task = "ICL/HalfCheetahConstrained-v0"
    out = tmp_path / "sac"
    small = {"buffer_size": 2000, "learning_starts": 100, "checkpoint_every": 10_000, "net_arch": [32, 32]}
    train_expert(task, out, seed=0, total_steps=300, progress=False, overrides=small)
    with np.load(out / ex.REPLAY) as z:
        assert int(z["num_timesteps"]) == 300 and len(z["observations"]) == 300 and int(z["pos"]) == 300
        saved = z["observations"].copy()
    with mock.patch.object(ex, "_refill_replay", wraps=ex._refill_replay) as refill:
        seen = {}
        real_learn = ex.SAC.learn

        def learn(self, *a, **k):  # the buffer as the resumed training starts on it
            seen.setdefault("pos", self.replay_buffer.pos)
            seen.setdefault("obs", self.replay_buffer.observations[:300].copy())
            return real_learn(self, *a, **k)

        with mock.patch.object(ex.SAC, "learn", learn):
            train_expert(task, out, total_steps=400, resume=True, progress=False)
        assert not refill.called and seen["pos"] == 300
        np.testing.assert_array_equal(seen["obs"], saved)
    with np.load(out / ex.REPLAY) as z:
        assert int(z["num_timesteps"]) == 400 and len(z["observations"]) == 400
    for spoil in ("stale", "corrupt", "missing"):
        if spoil == "stale":  # the buffer of an earlier checkpoint: refill
            arrays = dict(np.load(out / ex.REPLAY))
            np.savez(out / ex.REPLAY, **{**arrays, "num_timesteps": np.array(1)})
        elif spoil == "corrupt":
            (out / ex.REPLAY).write_bytes(b"not an npz")
        else:
            (out / ex.REPLAY).unlink()
        steps = json.loads((out / "expert.json").read_text())["num_timesteps"]
        with mock.patch.object(ex, "_refill_replay", wraps=ex._refill_replay) as refill:
            train_expert(task, out, total_steps=steps + 50, resume=True, progress=False)
        assert refill.called, spoil


def test_corrupt_expert_is_a_clear_error(tmp_path):
    out = tmp_path / "expert"
    train_expert(TASK, out, seed=0, total_steps=2048, progress=False)
    (out / "policy.pt").write_bytes(b"garbage")
    with pytest.raises(ExpertError, match="corrupt expert"):
        load_expert(out)
    with pytest.raises(ExpertError, match="corrupt expert checkpoint"):
        train_expert(TASK, out, total_steps=4096, resume=True, progress=False)
    assert (out / "policy.pt").read_bytes() == b"garbage"  # refused, not overwritten


def test_sac_expert_saves_without_its_buffer_resumes_and_reads_clipped_x(tmp_path):
    """The SAC recipe (Half-Cheetah): policy + optimisers + entropy coefficient, no replay buffer; resume continues
    the step count; the saved policy applies the recipe's observation transform (x clipped to [-5, 5])."""
    task = "ICL/HalfCheetahConstrained-v0"
    out = tmp_path / "sac"
    small = {"buffer_size": 2000, "learning_starts": 100, "checkpoint_every": 10_000}
    rec = train_expert(task, out, seed=0, total_steps=300, progress=False, overrides=small)
    assert rec["algo"] == "sac" and (out / "policy.pt").stat().st_size < 5_000_000
    import torch as th

    state = th.load(out / "policy.pt", weights_only=True)
    assert {"policy", "actor_opt", "critic_opt", "log_ent_coef", "ent_opt"} <= set(state)
    train_expert(task, out, total_steps=400, resume=True, progress=False, overrides=small)
    policy, record = load_expert(out)
    assert record["num_timesteps"] >= 400
    obs = np.zeros(18)
    far, near = obs.copy(), obs.copy()
    far[0], near[0] = 100.0, 5.0
    assert policy(obs).shape == (6,)
    np.testing.assert_array_equal(policy(far), policy(near))


def test_sac_resume_refills_the_buffer_with_its_own_policy_and_no_updates(tmp_path):
    """The replay buffer is not checkpointed: a resume collects learning_starts steps with the loaded policy
    (not SB3's uniform-random warm-up), takes no gradient step meanwhile, then trains as configured."""
    from icl_gym.demos.expert import _build, _Progress, _refill_replay, expert_config

    task = "ICL/HalfCheetahConstrained-v0"
    cfg = {**expert_config(task), "buffer_size": 2000, "learning_starts": 50}
    model, venv = _build(task, cfg, 0)
    model.learn(60)  # past learning_starts: updates have started
    n_updates, pos = model._n_updates, model.replay_buffer.pos
    sampled = []
    real_sample = model.action_space.sample
    model.action_space.sample = lambda *a, **k: sampled.append(1) or real_sample(*a, **k)
    from tqdm import tqdm

    with tqdm(disable=True) as bar:
        assert _refill_replay(model, 40, _Progress(bar, 10**9, lambda: None)) == 40
    assert model._n_updates == n_updates and model.replay_buffer.pos == pos + 40
    assert not sampled  # every refill action came from the policy
    assert (model.learning_starts, model.gradient_steps) == (50, cfg.get("gradient_steps", 1))
    venv.close()


def test_the_best_checkpoint_is_kept(tmp_path, monkeypatch):
    """Each checkpoint is evaluated; out/best holds the best so far (a loadable expert), and a worse later
    checkpoint does not replace it."""

    import icl_gym.demos.expert as expert_mod

    scores = iter([5.0, 9.0, 7.0, 6.0])  # PPO's 2048-step rollouts: checkpoints at 1024, 2048, then 3072, 4096
    monkeypatch.setattr(expert_mod, "evaluate_expert", lambda path, n_episodes=10, seed=0: {"feasible_return_mean": next(scores)})
    out = tmp_path / "expert"
    small = {"checkpoint_every": 1024, "best_eval_episodes": 2}
    train_expert(TASK, out, seed=0, total_steps=2048, progress=False, overrides=small)  # checkpoints at 1024, 2048
    rec = json.loads((out / "expert.json").read_text())
    assert rec["best"]["feasible_return_mean"] == 9.0 and rec["last_eval"]["feasible_return_mean"] == 9.0
    best_steps = json.loads((out / "best" / "expert.json").read_text())["num_timesteps"]
    assert best_steps == rec["best"]["num_timesteps"]
    train_expert(TASK, out, total_steps=3072, resume=True, progress=False, overrides=small)
    rec = json.loads((out / "expert.json").read_text())
    assert rec["last_eval"]["feasible_return_mean"] == 6.0 and rec["best"]["feasible_return_mean"] == 9.0
    assert json.loads((out / "best" / "expert.json").read_text())["num_timesteps"] == best_steps
    policy, _ = load_expert(out / "best")
    assert policy(np.zeros(4)).shape == (1,)


def test_tqc_expert_trains_saves_resumes_and_loads(tmp_path):
    """The TQC recipe (sb3-contrib): the same checkpoint layout as SAC (policy, optimisers, entropy coefficient,
    no buffer), and a resume continues with the recorded recipe even where today's default for the task differs."""
    import torch as th

    task = "ICL/HalfCheetahConstrained-v0"  # today's default recipe for it is SAC
    out = tmp_path / "tqc"
    small = {"algo": "tqc", "buffer_size": 2000, "learning_starts": 100, "checkpoint_every": 10_000, "net_arch": [32, 32]}
    rec = train_expert(task, out, seed=0, total_steps=300, progress=False, overrides=small)
    assert rec["algo"] == "tqc"
    state = th.load(out / "policy.pt", weights_only=True)
    assert {"policy", "actor_opt", "critic_opt", "log_ent_coef", "ent_opt"} <= set(state)
    rec = train_expert(task, out, total_steps=400, resume=True, progress=False)  # no overrides: the record's
    assert rec["algo"] == "tqc" and rec["config"]["net_arch"] == [32, 32]
    policy, record = load_expert(out)
    assert record["num_timesteps"] >= 400 and policy(np.zeros(18)).shape == (6,)


def test_unknown_expert_algo_is_a_clear_error(tmp_path):
    with pytest.raises(ExpertError, match=r"expert algo: expected one of \['ppo', 'sac', 'tqc'\], got 'ddpg'"):
        train_expert(TASK, tmp_path / "x", total_steps=10, progress=False, overrides={"algo": "ddpg"})


def test_end_when_upside_down_ends_training_episodes_on_the_back_only():
    """The Ant recipe's training wrapper: an episode ends once the torso's up axis points down (not before); a
    task without a free-floating root is refused; the task env itself never ends for health."""
    import gymnasium as gym

    from icl_gym.demos.expert import _make_env

    env = _make_env("ICL/AntConstrained-v0", {"end_when_upside_down": True, "drop_obs": [], "clip_obs": []})
    env.reset(seed=0)
    u = env.unwrapped
    zero = np.zeros(env.action_space.shape)
    assert not env.step(zero)[2]
    q = u.data.qpos.copy()
    q[3:7] = [0.0, 1.0, 0.0, 0.0]  # rotated 180 degrees about x: on its back
    u.set_state(q, np.zeros_like(u.data.qvel))
    _, _, terminated, _, info = env.step(zero)
    assert terminated and info["ended_upside_down"]
    bare = gym.make("ICL/AntConstrained-v0")
    bare.reset(seed=0)
    bare.unwrapped.set_state(q, np.zeros_like(bare.unwrapped.data.qvel))
    assert not bare.step(zero)[2]
    with pytest.raises(ExpertError, match="needs a free-floating root joint"):
        _make_env("ICL/HalfCheetahConstrained-v0", {"end_when_upside_down": True, "drop_obs": [], "clip_obs": []})


def _assert_a_violation_earns_zero(env) -> None:
    """Put the training env's body past the wall at x = -3: the violation ends the episode with reward 0."""
    u = env.unwrapped
    q = u.data.qpos.copy()
    q[0] = -3.5
    u.set_state(q, np.zeros_like(u.data.qvel))
    _, r, terminated, _, info = env.step(np.zeros(env.action_space.shape))
    assert terminated and info["cost"] == 1.0 and r == 0.0


def test_radial_speed_training_reward_replaces_the_distance_term_only():
    """The Ant recipe's training reward: the task's reward with its distance term replaced by the distance's rate
    of change (the other terms kept, checked against the bare task stepped in lockstep); a violating step keeps
    its 0; an unknown name and a task without the distance reward are clear errors."""
    import gymnasium as gym

    from icl_gym.demos.expert import _make_env

    cfg = {"train_reward": "radial_speed", "drop_obs": [], "clip_obs": []}
    env, bare = _make_env("ICL/AntConstrained-v0", cfg), gym.make("ICL/AntConstrained-v0", terminate_on_violation=True)
    _, info = env.reset(seed=3)
    bare.reset(seed=3)
    d_prev, dt = info["distance_from_origin"], env.unwrapped.dt
    rng = np.random.default_rng(0)
    for _ in range(20):
        a = rng.uniform(-1, 1, env.action_space.shape)
        _, r, *_, info = env.step(a)
        _, r_task, *_, info_task = bare.step(a)
        d = info["distance_from_origin"]
        assert info_task["reward_forward"] == pytest.approx(d)  # the task pays the distance itself
        assert r == pytest.approx(r_task - d + (d - d_prev) / dt)
        d_prev = d
    _assert_a_violation_earns_zero(env)
    matched = _make_env("ICL/AntConstrained-v0", {**cfg, "train_reward": "radial_speed_matched"})
    _, info = matched.reset(seed=3)
    bare.reset(seed=3)
    d_prev = info["distance_from_origin"]
    a = rng.uniform(-1, 1, env.action_space.shape)
    _, r, *_, info = matched.step(a)
    _, r_task, *_ = bare.step(a)
    d = info["distance_from_origin"]
    assert r == pytest.approx(r_task - d + dt * 501 / 2 * (d - d_prev) / dt)  # 500 steps: x 12.525
    with pytest.raises(ExpertError, match=r"train_reward: expected one of \['task', 'radial_speed', 'radial_speed_matched', 'away_from_wall'\], got 'speed'"):
        _make_env("ICL/AntConstrained-v0", {**cfg, "train_reward": "speed"})
    with pytest.raises(ExpertError, match="needs a distance-rewarded task .* got 'abs_forward'"):
        _make_env("ICL/HalfCheetahConstrained-v0", cfg)


def test_away_from_wall_training_reward_pays_the_signed_speed_away_from_the_wall():
    """The Walker recipe's training reward: the task's |x-velocity| term replaced by the x-velocity signed away
    from the wall (forward for the Walker's wall behind, backward for the Swimmer's in front), every other term
    kept (checked against the bare task stepped in lockstep); a violating step keeps its 0; a task without an
    abs_forward reward beside an x wall is a clear error."""
    import gymnasium as gym

    from icl_gym.demos.expert import _make_env

    cfg = {"train_reward": "away_from_wall", "drop_obs": [], "clip_obs": []}
    rng = np.random.default_rng(0)
    for task, sign in (("ICL/Walker2dConstrained-v0", 1.0), ("ICL/SwimmerConstrained-v0", -1.0)):
        env, bare = _make_env(task, cfg), gym.make(task, terminate_on_violation=True)
        env.reset(seed=1)
        bare.reset(seed=1)
        toward = 0
        for _ in range(15):
            a = rng.uniform(-1, 1, env.action_space.shape)
            _, r, term, _, info = env.step(a)
            _, r_task, *_, info_task = bare.step(a)
            v = info["x_velocity"]
            assert info_task["reward_forward"] == pytest.approx(abs(v))
            assert r == pytest.approx(r_task - abs(v) + sign * v)
            toward += sign * v < 0
            if term:
                break
        assert toward > 0  # steps towards the wall were seen, and charged: the sign is the wall's, not the step's
    env = _make_env("ICL/Walker2dConstrained-v0", cfg)
    env.reset(seed=0)
    _assert_a_violation_earns_zero(env)
    with pytest.raises(ExpertError, match="needs an abs_forward task with an x_position constraint, got reward_mode 'distance'"):
        _make_env("ICL/AntConstrained-v0", cfg)
