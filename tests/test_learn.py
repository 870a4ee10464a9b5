"""The constraint learner: every variant runs, the constraint step moves c the right way, runs are
reproducible and resume exactly, and bad input is refused."""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from icl_gym.demos import DemoMismatchError, load_demos
from icl_gym.demos.collect import collect_demos
from icl_gym.learn import (
    VARIANTS,
    ConfigError,
    ConstraintLearner,
    CostNet,
    RunDirError,
    constraint_update,
    make_config,
    roc_auc,
)

from conftest import PRESET_BAR, TASK, TINY, cost_gaps, cost_moved, preset_check, preset_check_passed


@pytest.fixture(scope="module")
def demos():
    return load_demos(TASK)


def _rows(run_dir):
    with open(os.path.join(run_dir, "progress.csv")) as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        r.pop("wall_s")
    return rows


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_every_variant_runs(variant, demos, tmp_path):
    cfg = make_config(variant, TASK, overrides=TINY)
    res = ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path, progress=False).train()
    assert res["env_steps"] == 600 and 0.0 <= res["final_eval"]["violation_rate"] <= 1.0
    rows = _rows(tmp_path)
    assert [int(r["epoch"]) for r in rows] == [0, 1, 2]
    assert (
        rows[0]["constraint_active"] == ("0" if cfg.loop.warm_start else "1")
        and rows[-1]["constraint_active"] == "1"
    )
    for name in ("config.json", "cost_net.pt", "cost_net.json", "final_eval.json", "checkpoints/latest.json"):
        assert (tmp_path / name).exists()
    assert (tmp_path / "cost_critic.pt").exists() == cfg.sac.separate_critics


def test_full_loop_moves_the_cost_the_right_way(demos, tmp_path):
    """After constraint learning switches on, c is higher on the learner's samples than on the expert's."""
    cfg = make_config("icl-stable", TASK, overrides={**TINY, "total_steps": 1000})
    ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path, progress=False).train()
    gaps = cost_gaps(tmp_path)
    assert cost_moved(gaps), gaps


@pytest.mark.slow
def test_the_recommended_preset_recovers_the_disc(tmp_path):
    """CI's learning check of ``icl-shaped`` (reliable over 10 seeds: ``benchmarks/full_loop_trials.py --check
    preset``): after the 2-D task's own warm start and one constraint epoch, the IRL cost is higher on the
    learner's samples than on the expert's, and the exported constraint (the set recovered from the warm-start
    policy's counterfactual continuations) separates the disc on the arena grid."""
    m = preset_check(0, tmp_path)
    assert preset_check_passed(m), (m, PRESET_BAR)


def test_cost_lr_anneal_schedule(demos, tmp_path):
    cfg = make_config("icl-stable", TASK, overrides={**TINY, "total_steps": 2200, "cost_lr_anneal": 0.5})
    learner = ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path, progress=False)
    lrs = []
    for epoch in range(cfg.n_epochs):
        learner.epoch = epoch
        lrs.append(learner._cost_lr())
    # 11 epochs, warm start 1: full rate at epoch 1, zero from epoch 1 + 0.5 * 10 = 6 on
    assert lrs[1] == cfg.constraint.lr and lrs[6:] == [0.0] * 5
    assert all(a >= b for a, b in zip(lrs[1:], lrs[2:], strict=False))


def test_separate_critics_and_policy_reset_branches_change_the_update(demos, tmp_path):
    """Separate critics: a SAC step trains Q_c (and the actor feels lambda Q_c) only while the constraint is
    on; off, Q_c is untouched and the step is plain SAC. Policy reset re-initialises the actor's heads and
    Q_c's last layers (target synced). Here with a cost critic of its own (the shared head has its test below)."""
    learner = ConstraintLearner(
        task_id=TASK,
        demos=demos,
        config=make_config("irl-plus", TASK, overrides={**TINY, "sac.shared_cost_critic": False}),
        run_dir=tmp_path,
        progress=False,
    )
    m = learner.model
    m.learn(150)  # a filled buffer (past learning_starts) to sample from

    import copy

    nets = [m.policy, m.cost_critic, m.cost_critic_target]
    opts = [m.actor.optimizer, m.critic.optimizer, m.cost_critic.optimizer, m.ent_coef_optimizer]
    saved = (
        [copy.deepcopy(n.state_dict()) for n in nets],
        [copy.deepcopy(o.state_dict()) for o in opts],
        m.log_ent_coef.detach().clone(),
        np.random.get_state(),
    )

    def one_step(penalty):  # the same SAC step (same batch, same noise) from the same start
        for n, sd in zip(nets, saved[0], strict=True):
            n.load_state_dict(sd)
        for o, sd in zip(opts, saved[1], strict=True):
            o.load_state_dict(copy.deepcopy(sd))
        with th.no_grad():
            m.log_ent_coef.copy_(saved[2])
        np.random.set_state(saved[3])
        th.manual_seed(0)
        m.penalty_weight = penalty
        qc = [p.detach().clone() for p in m.cost_critic.parameters()]
        actor = [p.detach().clone() for p in m.actor.parameters()]
        m.train(1, 32)
        qc_moved = any(not th.equal(a, b) for a, b in zip(qc, m.cost_critic.parameters(), strict=True))
        return qc_moved, [p.detach().clone() for p in m.actor.parameters()], actor

    off_moved, actor_off, start = one_step(0.0)
    on_moved, actor_on, _ = one_step(5.0)
    assert not off_moved and on_moved
    assert any(not th.equal(a, b) for a, b in zip(actor_on, actor_off, strict=True))  # lambda Q_c in the actor loss
    assert any(not th.equal(a, b) for a, b in zip(actor_off, start, strict=True))

    before = m.actor.mu.weight.detach().clone()
    qc_last = [q[-1].weight.detach().clone() for q in m.cost_critic.q_networks]
    m.reset_policy_heads()
    assert not th.equal(before, m.actor.mu.weight)
    for q, qt, old in zip(m.cost_critic.q_networks, m.cost_critic_target.q_networks, qc_last, strict=True):
        assert not th.equal(q[-1].weight, old)
        assert th.equal(q[-1].weight, qt[-1].weight)


@pytest.mark.parametrize("head", ["plus", "base", "softplus"])
def test_one_constraint_step_widens_the_learner_expert_cost_gap(head):
    """One step of E_e[c] - E_l[c] + beta E_e[c^2] raises c on the learner's samples relative to the expert's,
    for every initialisation (10 seeds), and moves at least one side the right way. (Each side alone is not
    guaranteed: a shared bias can move both; for some inits the learner's mean cost dips while the gap grows.)"""
    for seed in range(10):
        th.manual_seed(seed)
        rng = np.random.default_rng(seed)
        expert = (rng.normal(0, 1, (500, 4)), rng.uniform(-1, 1, (500, 2)))
        learner = (rng.normal(2, 1, (500, 4)), rng.uniform(-1, 1, (500, 2)))
        net = CostNet(obs_dim=4, act_dim=2, head=head, hidden=(16, 16))
        if head == "base":  # Base's ordinary init can start with c clipped at 0 everywhere; lift it into range
            th.nn.init.constant_(net.out.bias, 1.0)
        cfg = make_config("irl-plus", overrides=dict(cost_lr=1e-2, constraint_batch=256, constraint_steps=1))
        e0, l0 = net.predict(*expert).mean(), net.predict(*learner).mean()
        constraint_update(net, th.optim.Adam(net.parameters(), lr=1e-2), cfg, expert, learner, rng)
        e1, l1 = net.predict(*expert).mean(), net.predict(*learner).mean()
        assert l1 - e1 > l0 - e0, seed
        assert l1 > l0 or e1 < e0, seed


def test_constraint_step_on_fixed_data_finds_the_zone():
    """Learning check: expert detours vs. straight-through rollouts; position-only c separates the zone."""
    env = gym.make(TASK)
    goal = np.array(env.unwrapped.goal)

    def straight(o):
        return np.clip(3 * (goal - o[:2]) - o[2:], -1, 1)

    bad = collect_demos(TASK, straight, 10, seed=100, keep_violating=True)
    expert = load_demos(TASK)
    cfg = make_config(
        "irl-plus", TASK, overrides=dict(head="softplus", constraint_batch=1000, constraint_steps=300)
    )
    from icl_gym.learn.trainer import build_cost_net

    net = build_cost_net(cfg, 4, 2, expert)
    opt = th.optim.Adam(net.parameters(), lr=cfg.constraint.lr, weight_decay=cfg.constraint.weight_decay)
    constraint_update(
        net,
        opt,
        cfg,
        (expert.observations, expert.actions),
        (bad.observations, bad.actions),
        np.random.default_rng(0),
    )
    held_out = collect_demos(TASK, straight, 5, seed=500, keep_violating=True)
    scores = net.predict(held_out.next_observations, held_out.actions)
    auc = roc_auc(scores, held_out.costs > 0)
    assert auc >= 0.9, auc


def _resumes_exactly(cfg, demos, tmp_path) -> None:
    """A run straight through (``tmp_path/full``) and one stopped after two epochs and resumed (``part``) give
    the same rows."""
    ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "full", progress=False).train()
    part = ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "part", progress=False)
    assert part.train(max_epochs=2) is None
    ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "part", progress=False).train(resume=True)
    assert _rows(tmp_path / "full") == _rows(tmp_path / "part")


def _exported_cost_q_is_the_critics(run, cfg, demos, onnx_path, q_c) -> None:
    """The artifact exported from ``run`` has a ``cost_q`` output equal to ``q_c(model, obs, act)`` (numpy,
    (B,)) of the run's last checkpoint on random inputs."""
    from icl_gym.export import export_constraint
    from icl_runtime import LearnedConstraint

    c = LearnedConstraint.load(export_constraint(run, onnx_path))
    assert "cost_q" in c.output_names
    trained = ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=run, progress=False)
    trained.load_checkpoint(trained.run.latest_checkpoint())
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(16, 4)).astype(np.float32)
    act = rng.uniform(-1, 1, size=(16, 2)).astype(np.float32)
    with th.no_grad():
        want = q_c(trained.model, th.as_tensor(obs), th.as_tensor(act))
    np.testing.assert_allclose(c.evaluate(obs, act)["cost_q"], want, rtol=1e-5, atol=1e-5)


def _twin_min(out, column=None) -> np.ndarray:
    """min over a critic's twins of one value column (None: the whole single-column output), as (B,)."""
    cols = [q if column is None else q[:, column : column + 1] for q in out]
    return th.min(th.cat(cols, dim=1), dim=1)[0].numpy()


def test_seeded_runs_are_identical(demos, tmp_path):
    cfg = make_config("irl-plus", TASK, overrides=TINY)
    for name in ("a", "b"):
        ConstraintLearner(
            task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / name, progress=False
        ).train()
    assert _rows(tmp_path / "a") == _rows(tmp_path / "b")


@pytest.mark.parametrize(
    ("variant", "extra"),
    [
        ("irl-plus", {}),
        ("three-level", {}),
        ("irl-plus", {"shared_cost_critic": True}),
        # the shaping classifier is re-fitted on resume: the same one, the RNG streams untouched
        ("icl-stable", {"recovery": "counterfactual", "recovery_branches": 6, "recovery_horizon": 10,
                        "recovery_steps": 100, "recovery.penalty": 1.0}),
    ],
)
def test_resume_gives_the_same_next_epoch(variant, extra, demos, tmp_path):
    cfg = make_config(variant, TASK, overrides={**TINY, **extra})
    ConstraintLearner(
        task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "full", progress=False
    ).train()
    part = ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "part", progress=False)
    assert part.train(max_epochs=2) is None
    ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "part", progress=False).train(
        resume=True
    )
    assert _rows(tmp_path / "full") == _rows(tmp_path / "part")
    a = th.load(tmp_path / "full" / "cost_net.pt", weights_only=True)
    b = th.load(tmp_path / "part" / "cost_net.pt", weights_only=True)
    assert all(th.equal(a[k], b[k]) for k in a)


def test_a_run_in_slices_records_its_wall_time_over_all_of_them(demos, tmp_path):
    """``wall_s`` in progress.csv counts from the run's start, not the slice's (it is checkpointed), and
    final_eval.json's ``wall_s`` adds the final phase to ``train_wall_s``; a checkpoint from before the learner
    kept it reads the slices off progress.csv, where the column restarted from 0 in each slice."""
    from icl_gym.learn.trainer import progress_wall_s

    cfg = make_config("irl-plus", TASK, overrides=TINY)
    ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "r", progress=False).train(max_epochs=2)
    with open(tmp_path / "r" / "progress.csv") as fh:
        first = [float(r["wall_s"]) for r in csv.DictReader(fh)]
    time.sleep(0.3)  # a gap between the slices is not the run's time
    final = ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "r", progress=False).train(
        resume=True
    )
    with open(tmp_path / "r" / "progress.csv") as fh:
        walls = [float(r["wall_s"]) for r in csv.DictReader(fh)]
    assert walls[:2] == first and len(walls) > 2
    assert all(b > a for a, b in zip(walls, walls[1:], strict=False))  # no restart at the resume
    assert final["train_wall_s"] == walls[-1] < final["wall_s"]
    csv_path = tmp_path / "old.csv"
    csv_path.write_text("epoch,wall_s\n0,10\n1,20\n2,5\n3,15\n4,3\n5,9\n")
    assert progress_wall_s(csv_path, 5) == pytest.approx(20 + 15 + 3)  # epoch 5's row is past the checkpoint
    assert progress_wall_s(csv_path, 0) == 0.0 and progress_wall_s(tmp_path / "missing.csv", 3) == 0.0
    # a sweep record of a run finished before the learner recorded its wall time reads it the same way
    from icl_gym.sweep.runner import run_one
    from icl_gym.sweep.spec import SweepSpec

    spec = SweepSpec.from_dict({"name": "w", "tasks": [TASK], "variants": {"irl-plus": {}}, "seeds": [0],
                                "budgets": [TINY["total_steps"]], "overrides": {k: v for k, v in TINY.items() if k != "total_steps"}})
    key = spec.runs()[0]
    assert spec.config(key).to_dict() == cfg.to_dict()  # the same run
    run_dir = tmp_path / "sweep" / key.run_id
    run_dir.parent.mkdir()
    (tmp_path / "r").rename(run_dir)
    old = json.loads((run_dir / "final_eval.json").read_text())
    assert run_one(spec.to_dict(), dataclasses.astuple(key), str(tmp_path / "sweep"))["wall_s"] == final["wall_s"]
    del old["wall_s"], old["train_wall_s"]
    (run_dir / "final_eval.json").write_text(json.dumps(old))
    assert run_one(spec.to_dict(), dataclasses.astuple(key), str(tmp_path / "sweep"))["wall_s"] == pytest.approx(walls[-1])


def test_kill_9_then_resume_loses_and_duplicates_no_epoch(tmp_path):
    over = json.dumps({**TINY, "total_steps": 1400})
    code = (
        "import json,sys; from icl_gym.demos import load_demos; from icl_gym.learn import ConstraintLearner, make_config;"
        f"cfg = make_config('irl+l2', '{TASK}', overrides=json.loads(sys.argv[1]));"
        f"ConstraintLearner(task_id='{TASK}', demos=load_demos('{TASK}'), config=cfg, run_dir=sys.argv[2],"
        " progress=False).train(resume=sys.argv[3] == '1')"
    )
    run = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-c", code, over, str(run), "0"])
    deadline = time.time() + 120
    while time.time() < deadline and not (run / "checkpoints" / "epoch_00002").exists():
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (run / "checkpoints" / "latest.json").exists()
    out = subprocess.run(
        [sys.executable, "-c", code, over, str(run), "1"], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert [int(r["epoch"]) for r in _rows(run)] == list(range(7))


def test_bad_inputs_are_clear_errors(demos, tmp_path):
    with pytest.raises(ConfigError, match="unknown variant 'irl-mega'"):
        make_config("irl-mega")
    with pytest.raises(ConfigError, match="unknown config field 'lerning_rate'"):
        make_config("irl-plus", overrides={"lerning_rate": 1})
    with pytest.raises(
        DemoMismatchError,
        match="made for task 'ICL/PointNavConstrained-v0', expected 'ICL/SwimmerConstrained-v0'",
    ):
        ConstraintLearner(
            task_id="ICL/SwimmerConstrained-v0",
            demos=demos,
            config=make_config("irl-plus"),
            run_dir=tmp_path / "x",
            progress=False,
        )
    cfg = make_config("irl-plus", TASK, overrides=TINY)
    ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "r", progress=False).train(
        max_epochs=1
    )
    with pytest.raises(RunDirError, match="already holds a run"):
        ConstraintLearner(
            task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "r", progress=False
        ).train()
    other = cfg.replace(cost_lr=0.5)
    with pytest.raises(RunDirError, match="constraint.lr: run has 0.001, now 0.5"):
        ConstraintLearner(
            task_id=TASK, demos=demos, config=other, run_dir=tmp_path / "r", progress=False
        ).train(resume=True)
    ckpt = next((tmp_path / "r" / "checkpoints").glob("epoch_*"))
    (ckpt / "model.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(RunDirError, match="corrupt checkpoint"):
        ConstraintLearner(
            task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "r", progress=False
        ).train(resume=True)


@pytest.mark.parametrize("variant", ["irl-plus", "icl-stable", "three-level"])
def test_absorbing_cost_rises_when_only_the_learner_terminates(variant):
    """DAC-style absorbing state: the learner terminates, the expert never does, so c_abs must rise (50 steps:
    with 20, IRL-Plus's leaky head left it at 0 for 3 of 10 initialisations; with 50 it rose for all 10 in
    every variant)."""
    th.manual_seed(0)
    rng = np.random.default_rng(0)
    expert = (rng.normal(0, 1, (500, 4)), rng.uniform(-1, 1, (500, 2)))
    learner = (rng.normal(0, 1, (500, 4)), rng.uniform(-1, 1, (500, 2)))
    cfg = make_config(variant, overrides=dict(absorbing_cost=True, constraint_batch=256, constraint_steps=50))
    from icl_gym.learn.trainer import build_cost_net, termination_share

    net = build_cost_net(cfg, 4, 2, None)
    before = float(net.absorbing_cost().item())
    shares = (termination_share(0, 500), termination_share(50, 500))
    assert shares[0] == 0.0 and shares[1] == pytest.approx(50 / 550)
    constraint_update(net, th.optim.Adam(net.parameters(), lr=1e-2), cfg, expert, learner, rng, shares)
    assert float(net.absorbing_cost().item()) > before + 0.01
    with pytest.raises(ValueError, match="absorbing"):
        CostNet(obs_dim=4, act_dim=2).absorbing_cost()
    with pytest.raises(ValueError, match="batch_norm"):
        CostNet(obs_dim=4, act_dim=2, absorbing=True, batch_norm=True)


@pytest.mark.parametrize("variant", ["irl+l2", "irl-plus"])
def test_absorbing_cost_on_a_terminating_task(variant, tmp_path):
    """Single critic: terminal transitions' relabelled reward carries -lambda gamma c_abs / (1 - gamma);
    separate critics: Q_c's target does. The run finishes, logs c_abs, and the export records it."""
    task = "ICL/InvertedPendulumConstrained-v0"
    cfg = make_config(variant, task, overrides={**TINY, "absorbing_cost": True, "warm_start": False})
    learner = ConstraintLearner(
        task_id=task, demos=load_demos(task), config=cfg, run_dir=tmp_path / "run", progress=False
    )
    assert learner.expert_termination_share == 0.0  # the LQR expert never drops the pole
    learner.train()
    rows = _rows(tmp_path / "run")
    assert all(np.isfinite(float(r["absorbing_cost"])) for r in rows)
    assert max(float(r["learner_termination_share"]) for r in rows) > 0
    th.nn.init.constant_(learner.cost_net.absorbing_embed, 3.0)
    value = learner._terminal_value()
    assert value == pytest.approx(cfg.sac.gamma / (1 - cfg.sac.gamma) * learner.cost_net.absorbing_cost().item())
    learner.penalty = 1.0
    buf = learner.model.replay_buffer
    samples = buf.sample(64)
    dones = samples.dones.squeeze(1) > 0
    if variant == "irl+l2":
        base = samples.rewards - learner._cost_column(samples.observations, samples.actions)
        corrected = learner._corrected_reward(samples)
        assert dones.any() and th.allclose(corrected[dones], base[dones] - value)
        assert th.allclose(corrected[~dones], base[~dones])
    else:
        assert learner.model.terminal_cost is not None and learner.model.terminal_cost() == value
    import onnx

    from icl_gym.export import export_constraint

    out = export_constraint(tmp_path / "run", tmp_path / "c.onnx")
    props = {p.key: p.value for p in onnx.load(str(out)).metadata_props}
    assert float(props["absorbing_cost"]) == pytest.approx(float(rows[-1]["absorbing_cost"]))


def test_policy_reset_skips_the_last_epoch(demos, tmp_path, monkeypatch):
    """PR re-initialises heads for the training that follows; after the last epoch none follows, so the final
    evaluation must see the trained policy, not fresh heads."""
    from icl_gym.learn.sac import ICLSAC

    resets = []
    monkeypatch.setattr(ICLSAC, "reset_policy_heads", lambda self: resets.append(1))
    cfg = make_config("irl+l2+pr", TASK, overrides=TINY)  # 3 epochs, warm start 1: constraint on in 1 and 2
    ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path, progress=False).train()
    assert len(resets) == 1


def test_a_run_recorded_before_a_field_existed_resumes(demos, tmp_path):
    from icl_gym.learn.config import LEGACY_NAMES

    """A config field added later (ent_lr) defaults to the old behaviour: a run recorded without it resumes;
    one recorded with another value is refused, naming the field."""
    cfg = make_config("irl+l2", TASK, overrides={**TINY, "total_steps": 400})
    ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path, progress=False).train(max_epochs=1)
    record = json.loads((tmp_path / "config.json").read_text())
    del record["config"]["sac"]["ent_lr"]
    (tmp_path / "config.json").write_text(json.dumps(record))
    ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path, progress=False).train(resume=True)
    record["config"]["sac"]["ent_lr"] = 1e-2
    (tmp_path / "config.json").write_text(json.dumps(record))
    with pytest.raises(RunDirError, match="sac.ent_lr: run has 0.01, now 0.0003"):
        ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path, progress=False).train(resume=True)
    # a run folder of a version before the sections (flat names, the retired three_level) resumes too
    flat = {"variant": "irl+l2", "three_level": False}
    flat.update({k: record["config"][sec][n] for k, (sec, n) in LEGACY_NAMES.items() if n in record["config"][sec]})
    flat["ent_lr"] = cfg.sac.ent_lr
    (tmp_path / "config.json").write_text(json.dumps({**record, "config": {**flat, "seed": cfg.seed}}))
    ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path, progress=False).train(resume=True)


def _active(run):
    return [int(r["constraint_active"]) for r in _rows(run)]


def test_adaptive_warm_start_waits_for_the_blind_policy_to_out_earn_the_demonstrator(demos, tmp_path):
    """warm_start_until_margin: the constraint switches on once the blind policy's evaluation return beats the
    demonstrations' (after warm_start_epochs), or at warm_start_max_epochs; a resume mid-warm-start gives the
    uninterrupted run's epochs; a fixed warm start is unchanged."""
    import dataclasses

    over = {**TINY, "total_steps": 800, "warm_start_epochs": 1}
    never = make_config("irl-plus", TASK, overrides={**over, "warm_start_until_margin": 1e9, "warm_start_max_epochs": 3})
    res = ConstraintLearner(task_id=TASK, demos=demos, config=never, run_dir=tmp_path / "cap", progress=False).train()
    assert _active(tmp_path / "cap") == [0, 0, 0, 1] and res["warm_start_epochs_used"] == 3

    weak = dataclasses.replace(demos, metadata={**demos.metadata, "expert_return_mean": -1e9})
    beat = make_config("irl-plus", TASK, overrides={**over, "warm_start_until_margin": 0.0, "warm_start_max_epochs": 3})
    ConstraintLearner(task_id=TASK, demos=weak, config=beat, run_dir=tmp_path / "beat", progress=False).train()
    assert _active(tmp_path / "beat") == [0, 1, 1, 1]

    part = ConstraintLearner(task_id=TASK, demos=demos, config=never, run_dir=tmp_path / "part", progress=False)
    part.train(max_epochs=2)
    ConstraintLearner(task_id=TASK, demos=demos, config=never, run_dir=tmp_path / "part", progress=False).train(resume=True)
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]  # noqa: E731
    assert strip(_rows(tmp_path / "part")) == strip(_rows(tmp_path / "cap"))

    fixed = make_config("irl-plus", TASK, overrides={**over, "warm_start_epochs": 2})
    ConstraintLearner(task_id=TASK, demos=demos, config=fixed, run_dir=tmp_path / "fixed", progress=False).train()
    assert _active(tmp_path / "fixed") == [0, 0, 1, 1]


@pytest.mark.parametrize(
    "over, match",
    [
        ({"warm_start_until_margin": -0.5}, "warm_start_until_margin: expected a number >= 0"),
        ({"warm_start_until_margin": 0.0, "warm_start": False}, "with loop.warm_start on"),
        ({"warm_start_max_epochs": 0, "warm_start_epochs": 2}, "loop.warm_start_max_epochs: expected >= loop.warm_start_epochs \\(2\\), got 0"),
    ],
)
def test_adaptive_warm_start_settings_are_checked(over, match):
    from icl_gym.learn import ConfigError

    with pytest.raises(ConfigError, match=match):
        make_config("irl-plus", TASK, overrides={**TINY, **over})


def test_a_task_warm_start_budget_does_not_break_a_preset_without_a_warm_start():
    """The goals task's adaptive warm start (task_configs.toml) is a default for the presets that warm-start:
    three-level (no warm start) builds without it; set by the user with the warm start off it is still refused."""
    from icl_gym.learn import ConfigError

    goals = "ICL/PointNavGoalsConstrained-v0"
    c = make_config("three-level", goals)
    assert not c.loop.warm_start and c.loop.warm_start_until_margin is None and c.loop.warm_start_max_epochs is None
    w = make_config("icl-stable", goals)
    assert w.loop.warm_start and w.loop.warm_start_until_margin == 0.0 and w.loop.warm_start_max_epochs == 20
    with pytest.raises(ConfigError, match="with loop.warm_start on"):
        make_config("three-level", goals, overrides={"loop.warm_start_until_margin": 0.0})


def test_demonstration_sampling_mixes_batches_and_resumes_exactly(demos, tmp_path):
    """demo_sampling: half of every SAC batch from the demonstrations (apart from the replay), the reward
    transform applied to those rows too; a run with it resumes to the same next epoch and differs from one
    without it."""
    from icl_gym.learn.sac import CorrectedReplayBuffer

    env = gym.make(TASK)
    buf = CorrectedReplayBuffer(100, env.observation_space, env.action_space, device="cpu")
    for i in range(10):
        o = np.full((1, 4), float(i))
        buf.add(o, o, np.zeros((1, 2)), np.array([0.0]), np.array([False]), [{"cost": 0.0}])
    n = 20
    term = np.zeros(n, dtype=bool)
    term[-1] = True
    buf.set_demonstrations(
        np.full((n, 4), -7.0), np.ones((n, 2)), np.full((n, 4), -8.0), np.full(n, 3.0), term, 0.5
    )
    buf.reward_transform = lambda s: s.rewards - 1.0
    s = buf.sample(64)
    from_demos = (s.observations[:, 0] == -7.0).numpy()
    assert s.observations.shape == (64, 4) and from_demos.sum() == 32 and not from_demos[:32].any()
    assert th.all(s.rewards[from_demos] == 2.0) and th.all(s.rewards[~from_demos] == -1.0)  # transformed
    assert th.all(s.next_observations[from_demos] == -8.0) and set(s.dones[from_demos].flatten().tolist()) <= {0.0, 1.0}
    assert buf.valid_size() == 10  # the demonstrations are not in the replay
    with pytest.raises(ValueError, match=r"demo fraction: expected a number in \[0, 1\), got 1.0"):
        buf.set_demonstrations(np.zeros((1, 4)), np.zeros((1, 2)), np.zeros((1, 4)), np.zeros(1), np.zeros(1), 1.0)
    with pytest.raises(ConfigError, match=r"sac.demo_sampling: expected a fraction in \[0, 1\), got 1.5"):
        make_config("irl-plus", TASK, overrides={"demo_sampling": 1.5})

    cfg = make_config("irl-plus", TASK, overrides={**TINY, "demo_sampling": 0.5})
    ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "full", progress=False).train()
    part = ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "part", progress=False)
    assert part.train(max_epochs=2) is None
    ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "part", progress=False).train(
        resume=True
    )
    assert _rows(tmp_path / "full") == _rows(tmp_path / "part")
    plain = make_config("irl-plus", TASK, overrides=TINY)
    ConstraintLearner(task_id=TASK, demos=demos, config=plain, run_dir=tmp_path / "plain", progress=False).train()
    assert _rows(tmp_path / "plain") != _rows(tmp_path / "full")


def test_shared_cost_critic_trains_its_head_only_with_a_cost_and_exports_it(demos, tmp_path):
    """Shared trunk: Q_c is column 1 of each reward-critic twin. Without a cost in play the step leaves the Q_c
    row of the last layers untouched; with one it moves it and the actor feels lambda Q_c. Policy reset redraws
    that row only (target synced); export ships the head with the trunk, equal to the critic's column 1."""
    import copy

    cfg = make_config("irl-plus", TASK, overrides={**TINY, "shared_cost_critic": True})
    learner = ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "a", progress=False)
    m = learner.model
    assert not m.has_cost_critic_net and not hasattr(m, "cost_critic")
    m.learn(150)
    last = [q[-1] for q in m.critic.q_networks]
    assert all(layer.out_features == 2 for layer in last)
    saved = copy.deepcopy(m.policy.state_dict()), copy.deepcopy(m.critic.optimizer.state_dict()), np.random.get_state()

    def one_step(penalty):
        m.policy.load_state_dict(saved[0])
        m.critic.optimizer.load_state_dict(copy.deepcopy(saved[1]))
        np.random.set_state(saved[2])
        th.manual_seed(0)
        m.penalty_weight = penalty
        rows = [layer.weight[1].detach().clone() for layer in last]
        m.train(1, 32)
        return any(not th.equal(r, layer.weight[1]) for r, layer in zip(rows, last, strict=True))

    assert not one_step(0.0) and one_step(5.0)
    q_r_rows = [layer.weight[0].detach().clone() for layer in last]
    q_c_rows = [layer.weight[1].detach().clone() for layer in last]
    m.reset_policy_heads()
    for layer, target, r, c in zip(last, [q[-1] for q in m.critic_target.q_networks], q_r_rows, q_c_rows, strict=True):
        assert th.equal(layer.weight[0], r) and not th.equal(layer.weight[1], c)
        assert th.equal(layer.weight[1], target.weight[1])

    run = tmp_path / "b"
    ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=run, progress=False).train()
    _exported_cost_q_is_the_critics(run, cfg, demos, tmp_path / "c.onnx", lambda m, o, a: _twin_min(m.critic(o, a), 1))


def test_the_cost_critic_of_its_own_is_the_default_and_the_shared_one_is_checked():
    """Q_c is a network of its own by default (the shared trunk learned worse on the 2-D task); the shared
    one refuses a width of its own; without separate critics the setting does nothing and is not a difference
    between two runs; a record made before the field existed ran a cost critic of its own."""
    from icl_gym.learn.config import config_diff, from_record

    assert make_config("irl-plus", TASK).sac.shared_cost_critic is False
    with pytest.raises(ConfigError, match=r"sac.cost_critic_net: expected None .* got \(64, 64\)"):
        make_config("irl-plus", TASK, overrides={"shared_cost_critic": True, "cost_critic_net": [64, 64]})
    own = make_config("irl-plus", TASK, overrides={"cost_critic_net": [64, 64]})
    assert own.sac.cost_critic_net == (64, 64)
    base = make_config("irl-base", TASK).to_dict()
    other = make_config("irl-base", TASK, overrides={"shared_cost_critic": True}).to_dict()
    assert config_diff(base, other) == []
    plus = make_config("irl-plus", TASK).to_dict()
    assert config_diff(plus, make_config("irl-plus", TASK, overrides={"shared_cost_critic": True}).to_dict()) == [
        "sac.shared_cost_critic"
    ]
    before = {**plus, "sac": {k: v for k, v in plus["sac"].items() if k != "shared_cost_critic"}}
    assert from_record(before).sac.shared_cost_critic is False


def test_the_evaluation_policy_is_sb3s_deterministic_predict_bit_for_bit(demos, tmp_path):
    learner = ConstraintLearner(
        task_id=TASK, demos=demos, config=make_config("irl-plus", TASK, overrides=TINY), run_dir=tmp_path,
        progress=False,
    )
    learner.model.learn(150)
    act_of = learner._deterministic_policy()
    obs = np.random.default_rng(0).normal(size=(64, 4)).astype(np.float32)
    for o in obs:
        want, _ = learner.model.predict(o, deterministic=True)
        np.testing.assert_array_equal(act_of(o), want)


def test_config_sections_accept_dotted_nested_and_flat_names():
    from icl_gym.learn.config import LEGACY_NAMES, SECTION_TYPES, config_diff, from_record

    dotted = make_config("irl-plus", TASK, overrides={"sac.lr": 5e-4, "loop.eval_episodes": 3, "cost.head": "softplus"})
    nested = make_config("irl-plus", TASK, overrides={"sac": {"lr": 5e-4}, "loop": {"eval_episodes": 3}, "cost": {"head": "softplus"}})
    flat = make_config("irl-plus", TASK, overrides={"sac_lr": 5e-4, "eval_episodes": 3, "head": "softplus"})
    assert dotted == nested == flat and dotted.sac.lr == 5e-4 and dotted.loop.eval_episodes == 3
    # every flat name maps to a field of its section, and the recorded form is nested
    for old, (sec, name) in LEGACY_NAMES.items():
        assert name in {f.name for f in dataclasses.fields(SECTION_TYPES[sec])}, old
    d = json.loads(json.dumps(dotted.to_dict()))
    assert set(d) == {"variant", "seed", "torch_threads", "extra", *SECTION_TYPES} and d["sac"]["lr"] == 5e-4
    assert from_record(d) == dotted and config_diff(d, d) == []
    assert from_record(flat.flat()) == dotted  # "section.name" keys read back too
    # the three-level baseline is the feasibility head; the retired flag must agree with it
    assert make_config("three-level", TASK).three_level and not dotted.three_level
    assert from_record({**d, "three_level": False}) == dotted
    with pytest.raises(ConfigError, match="three_level=True disagrees with cost.head='softplus'"):
        from_record({**d, "three_level": True})
    with pytest.raises(ConfigError, match=r"unknown config field 'sac.lerning_rate'; known: .*'sac.lr'"):
        make_config("irl-plus", TASK, overrides={"sac.lerning_rate": 1.0})
    with pytest.raises(ConfigError, match="unknown config field 'nope'"):
        make_config("irl-plus", TASK, overrides={"nope": {"lr": 1.0}})


def test_delayed_actor_and_one_cost_critic_train_resume_and_export(demos, tmp_path):
    """sac.policy_delay = 2: the actor and the temperature step on every second update only (counted over the
    run, so a run resumed at an odd update count keeps the phase: the same rows as one run straight through);
    the critics step every update. sac.cost_critics = 1: Q_c is one network, and export ships it as cost_q."""
    cfg = make_config(
        "irl-plus", TASK, overrides={**TINY, "policy_delay": 2, "cost_critics": 1, "learning_starts": 101}
    )
    learner = ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "a", progress=False)
    m = learner.model
    assert len(m.cost_critic.q_networks) == 1 and len(m.critic.q_networks) == 2
    m.learn(150)
    m.penalty_weight = 1.0
    moved = []
    for _ in range(4):
        before = [
            [p.detach().clone() for p in net.parameters()] for net in (m.actor, m.critic, m.cost_critic)
        ] + [m.log_ent_coef.detach().clone()]
        turn = m._n_updates % 2 == 0
        m.train(1, 32)
        after = [list(net.parameters()) for net in (m.actor, m.critic, m.cost_critic)] + [m.log_ent_coef]
        changed = [
            any(not th.equal(b, a) for b, a in zip(bs, as_, strict=True)) for bs, as_ in zip(before[:3], after[:3], strict=True)
        ] + [not th.equal(before[3], after[3])]
        moved.append((turn, changed))
    assert [t for t, _ in moved] == [moved[0][0], not moved[0][0]] * 2
    for turn, (actor, critic, cost_critic, temperature) in moved:
        assert (actor, temperature) == (turn, turn) and critic and cost_critic

    ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "full", progress=False).train()
    part = ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "part", progress=False)
    assert part.train(max_epochs=2) is None
    assert part.model._n_updates % 2 == 1  # the resume starts on the off phase
    resumed = ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "part", progress=False)
    resumed.train(resume=True)
    assert _rows(tmp_path / "full") == _rows(tmp_path / "part")
    _exported_cost_q_is_the_critics(
        tmp_path / "full", cfg, demos, tmp_path / "c.onnx", lambda m, o, a: _twin_min(m.cost_critic(o, a))
    )


def test_the_delay_and_the_cost_critic_count_are_checked_and_default_to_the_paper():
    """Both default to the paper (and a record made before the fields existed ran the paper's); bad values are
    a ConfigError naming the field; the count is not a difference between runs without separate critics."""
    from icl_gym.learn.config import config_diff, from_record

    plus = make_config("irl-plus", TASK)
    assert (plus.sac.policy_delay, plus.sac.cost_critics) == (1, 2)
    d = plus.to_dict()
    before = {**d, "sac": {k: v for k, v in d["sac"].items() if k not in ("policy_delay", "cost_critics")}}
    assert (from_record(before).sac.policy_delay, from_record(before).sac.cost_critics) == (1, 2)
    with pytest.raises(ConfigError, match=r"sac.policy_delay: expected an integer >= 1, got 0"):
        make_config("irl-plus", TASK, overrides={"policy_delay": 0})
    with pytest.raises(ConfigError, match=r"sac.cost_critics: expected 1 or 2 .* got 3"):
        make_config("irl-plus", TASK, overrides={"cost_critics": 3})
    with pytest.raises(ConfigError, match=r"sac.cost_critics: expected 1 or 2 \(2 with sac.shared_cost_critic.*got 1"):
        make_config("irl-plus", TASK, overrides={"cost_critics": 1, "shared_cost_critic": True})
    base = make_config("irl-base", TASK).to_dict()
    assert config_diff(base, make_config("irl-base", TASK, overrides={"cost_critics": 1}).to_dict()) == []
    assert config_diff(d, make_config("irl-plus", TASK, overrides={"policy_delay": 2}).to_dict()) == [
        "sac.policy_delay"
    ]


def test_the_bfloat16_update_keeps_float32_state_and_resumes_exactly(demos, tmp_path):
    """sac.precision = "bfloat16": the update's forward passes run under CPU autocast (the critics' outputs differ
    from float32 by bfloat16 rounding, not more), their outputs, the losses, the gradients and every parameter
    stay float32, each network moves, and a run resumed mid-way gives the same rows as one straight through."""
    cfg = make_config("irl-plus", TASK, overrides={**TINY, "precision": "bfloat16", "learning_starts": 101})
    learner = ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "a", progress=False)
    m = learner.model
    assert m.precision == "bfloat16"
    m.learn(150)
    m.penalty_weight = 1.0
    data = m.replay_buffer.sample(64)
    with th.no_grad():
        low = m._q(m.critic, data.observations, data.actions)
        full = m.critic(data.observations, data.actions)
        a, logp = m._pi(data.observations)
    assert all(q.dtype == th.float32 for q in (*low, a, logp)) and logp.shape == (64, 1)
    for q_low, q_full in zip(low, full, strict=True):
        assert not th.equal(q_low, q_full)  # autocast is on ...
        np.testing.assert_allclose(q_low.numpy(), q_full.numpy(), rtol=0.05, atol=0.02)  # ... and only rounds
    nets = (m.actor, m.critic, m.cost_critic)
    before = [[p.detach().clone() for p in net.parameters()] for net in nets]
    m.train(2, 32)
    for b, net in zip(before, nets, strict=True):
        params = list(net.parameters())
        assert all(p.dtype == th.float32 and th.isfinite(p).all() for p in params)
        assert any(not th.equal(x, p) for x, p in zip(b, params, strict=True))
    assert all(p.grad is None or p.grad.dtype == th.float32 for net in nets for p in net.parameters())
    _resumes_exactly(cfg, demos, tmp_path)


def test_the_update_precision_is_checked_and_defaults_to_float32():
    """float32 by default (and for a record made before the field existed); anything but the two names is a
    ConfigError naming the field, the choices and the value; a different precision is a difference between runs."""
    from icl_gym.learn.config import config_diff, from_record
    from icl_gym.learn.sac import ICLSAC

    d = make_config("irl-plus", TASK).to_dict()
    assert d["sac"]["precision"] == "float32"
    assert from_record({**d, "sac": {k: v for k, v in d["sac"].items() if k != "precision"}}).sac.precision == "float32"
    with pytest.raises(ConfigError, match=r"sac.precision: expected one of \['float32', 'bfloat16'\], got 'float16'"):
        make_config("irl-plus", TASK, overrides={"precision": "float16"})
    with pytest.raises(ValueError, match="precision: expected 'float32' or 'bfloat16', got 'half'"):
        ICLSAC("MlpPolicy", gym.make(TASK), precision="half")
    assert config_diff(d, make_config("irl-plus", TASK, overrides={"sac.precision": "bfloat16"}).to_dict()) == [
        "sac.precision"
    ]


def test_bfloat16_warns_where_the_cpu_would_emulate_it(monkeypatch):
    """bfloat16 on a CPU without native support is slower than float32: the learner says so (and stays quiet
    where the CPU has it, and in float32)."""
    import warnings

    from icl_gym.learn import sac

    assert isinstance(sac.native_bfloat16(), bool)
    monkeypatch.setattr(sac, "native_bfloat16", lambda: False)
    with pytest.warns(RuntimeWarning, match="without native bfloat16 .* slower than in float32"):
        sac.ICLSAC("MlpPolicy", gym.make(TASK), precision="bfloat16")
    monkeypatch.setattr(sac, "native_bfloat16", lambda: True)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        sac.ICLSAC("MlpPolicy", gym.make(TASK), precision="bfloat16")
        sac.ICLSAC("MlpPolicy", gym.make(TASK))


def test_the_recommended_preset_is_the_five_task_sweeps_shaped_learner():
    """``icl-shaped`` is IRL-Plus plus the two switches the five-task sweep measured as ``irl-plus-demos-shaped``:
    on every benchmark task the preset gives that variant's config field for field (so its committed results
    are the preset's), and it differs from IRL-Plus in exactly those switches."""
    from icl_gym.learn.config import config_diff
    from icl_gym.sweep.spec import RunKey, load_spec

    spec = load_spec(os.path.join(os.path.dirname(__file__), "..", "benchmarks", "sweeps", "five_task_30k.toml"))
    for task in spec.tasks:
        swept = spec.config(RunKey(task, "irl-plus-demos-shaped", 0, 30000))
        preset = make_config("icl-shaped", task, overrides={**{k: v for k, v in spec.overrides.items()},
                                                            "total_steps": 30000, "seed": 0, "variant": swept.variant})
        assert config_diff(json.loads(json.dumps(preset.to_dict())), json.loads(json.dumps(swept.to_dict()))) == [], task
    plain = make_config("irl-plus", TASK)
    shaped = make_config("icl-shaped", TASK)
    diff = config_diff(json.loads(json.dumps(plain.to_dict())), json.loads(json.dumps(shaped.to_dict())))
    assert diff == ["recovery.mode", "recovery.penalty", "sac.demo_sampling", "variant"]


@pytest.mark.parametrize("shared", [False, True])
def test_layer_norm_critics_and_more_updates_per_step_train_resume_and_export(shared, demos, tmp_path):
    """sac.critic_layer_norm: every critic (Q_r's and Q_c's twins, their targets; with the shared trunk the one
    network) has a LayerNorm after each hidden Linear and its output layer as before, its LayerNorms train, and
    export ships Q_c with them (ONNX equal to the torch critic). sac.utd = 2: two gradient steps per env step.
    A run resumed mid-way gives the same rows as one straight through."""
    extra = {"sac.critic_layer_norm": True, "sac.utd": 2, "learning_starts": 101, "shared_cost_critic": shared}
    cfg = make_config("irl-plus", TASK, overrides={**TINY, **extra})
    m = ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "a", progress=False).model
    critics = [m.critic, m.critic_target] + ([] if shared else [m.cost_critic, m.cost_critic_target])
    for critic in critics:
        assert len(critic.q_networks) == 2
        for idx, q in enumerate(critic.q_networks):
            assert getattr(critic, f"qf{idx}") is q
            kinds = [type(layer).__name__ for layer in q]
            assert kinds == ["Linear", "LayerNorm", "ReLU", "Linear", "LayerNorm", "ReLU", "Linear"], kinds
    targets = [m.critic_target] + ([] if shared else [m.cost_critic_target])
    assert not any(module.training for target in targets for module in target.modules())  # as SB3 keeps them
    norms = [p for q in m.critic.q_networks for layer in q if isinstance(layer, th.nn.LayerNorm) for p in layer.parameters()]
    in_optimiser = {id(p) for group in m.critic.optimizer.param_groups for p in group["params"]}
    assert norms and all(id(p) in in_optimiser for p in norms)
    before = [p.detach().clone() for p in norms]
    m.learn(150)
    assert m._n_updates == 2 * (150 - 101)  # SB3 updates from the step after learning_starts on
    assert any(not th.equal(b, p) for b, p in zip(before, norms, strict=True))
    _resumes_exactly(cfg, demos, tmp_path)
    _exported_cost_q_is_the_critics(
        tmp_path / "full", cfg, demos, tmp_path / "c.onnx",
        (lambda m, o, a: _twin_min(m.critic(o, a), 1)) if shared else (lambda m, o, a: _twin_min(m.cost_critic(o, a))),
    )


def test_the_update_ratio_and_layer_norm_are_checked_and_default_to_the_paper():
    """One gradient step per env step and SB3's critics by default (and for a record made before the fields
    existed); a ratio that is not a whole number >= 1 is a ConfigError naming the field and the value; either
    is a difference between runs."""
    from icl_gym.learn.config import config_diff, from_record

    d = make_config("irl-plus", TASK).to_dict()
    assert (d["sac"]["utd"], d["sac"]["critic_layer_norm"]) == (1, False)
    old = from_record({**d, "sac": {k: v for k, v in d["sac"].items() if k not in ("utd", "critic_layer_norm")}})
    assert (old.sac.utd, old.sac.critic_layer_norm) == (1, False)
    for bad in (0, 1.5, True):
        with pytest.raises(ConfigError, match=rf"sac.utd: expected an integer >= 1 .* got {bad!r}"):
            make_config("irl-plus", TASK, overrides={"sac.utd": bad})
    assert config_diff(d, make_config("irl-plus", TASK, overrides={"sac.utd": 2}).to_dict()) == ["sac.utd"]
    assert config_diff(d, make_config("irl-plus", TASK, overrides={"sac.critic_layer_norm": True}).to_dict()) == [
        "sac.critic_layer_norm"
    ]
