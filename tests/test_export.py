"""Export: self-contained, checked, verified ONNX with the promised metadata; failures leave nothing behind."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch as th

from icl_gym.export import ExportVerificationError, export_constraint, load_run, onnx_export, weights_digest
from icl_gym.learn import RunDirError
from icl_runtime import LearnedConstraint


def test_artifact_is_self_contained_and_carries_metadata(artifact):
    assert not list(artifact.parent.glob("*.data"))
    model = onnx.load(artifact)
    onnx.checker.check_model(model, full_check=True)
    props = {p.key: p.value for p in model.metadata_props}
    for key in (
        "icl_format_version",
        "obs_dim",
        "act_dim",
        "obs_bounds",
        "act_bounds",
        "inputs",
        "preprocessing",
        "cost_scale",
        "recommended_threshold",
        "recommended_penalty_weight",
        "task_id",
        "training_config",
        "weights_sha256",
        "package_version",
        "threshold_calibration",
        "recommended_threshold_cost_q",
        "icl_seal",
        "icl_seal_kind",
        "constraint_kind",
        "reads_action",
        "demonstrations",
    ):
        assert key in props, key
    assert props["weights_sha256"] == weights_digest(model)
    assert props["task_id"] == "ICL/PointNavConstrained-v0" and props["obs_dim"] == "4"
    assert json.loads(props["outputs"]) == ["cost", "cost_q"]
    assert json.loads(props["act_bounds"]) == {"low": [-1.0, -1.0], "high": [1.0, 1.0]}
    assert props["constraint_kind"] == "irl" and props["reads_action"] == "false"
    assert props["icl_seal_kind"] == "sha256" and len(props["icl_seal"]) == 64


def test_onnxruntime_matches_torch_at_any_batch(artifact, tiny_run):
    net, critic, _ = load_run(tiny_run)
    sess = ort.InferenceSession(str(artifact), providers=["CPUExecutionProvider"])
    rng = np.random.default_rng(1)
    for b in (1, 7, 1000):
        o = rng.normal(0, 2, (b, 4)).astype(np.float32)
        a = rng.uniform(-1, 1, (b, 2)).astype(np.float32)
        cost, cost_q = sess.run(None, {"obs": o, "act": a})
        with th.no_grad():
            ref = net(th.as_tensor(o), th.as_tensor(a)).numpy()
            ref_q = th.min(th.cat(critic(th.as_tensor(o), th.as_tensor(a)), 1), 1).values.numpy()
        np.testing.assert_allclose(cost, ref, rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(cost_q, ref_q, rtol=1e-4, atol=1e-5)


def test_threshold_is_the_demo_quantile(artifact, tiny_run):
    from icl_gym.demos import load_demos

    net, _, _ = load_run(tiny_run)
    ds = load_demos("ICL/PointNavConstrained-v0")
    c = net.predict(ds.observations, ds.actions)
    props = {p.key: p.value for p in onnx.load(artifact).metadata_props}
    assert float(props["recommended_threshold"]) == pytest.approx(float(np.quantile(c, 0.99)), rel=1e-5)


def test_verification_failure_is_an_error_and_writes_nothing(tiny_run, tmp_path, monkeypatch):
    real = onnx_export._torch_outputs

    def skewed(graph, o, a):
        return {k: v + 1.0 for k, v in real(graph, o, a).items()}

    monkeypatch.setattr(onnx_export, "_torch_outputs", skewed)
    out = tmp_path / "c.onnx"
    with pytest.raises(ExportVerificationError, match="onnxruntime vs torch on random inputs, output 'cost'"):
        export_constraint(tiny_run, out)
    assert list(tmp_path.iterdir()) == []


def test_export_of_an_unfinished_run_is_a_clear_error(tmp_path):
    with pytest.raises(RunDirError, match="run file not found: .*cost_net.json"):
        export_constraint(tmp_path, tmp_path / "c.onnx")


def test_export_refuses_a_run_whose_constraint_never_trained(tiny_run, tmp_path):
    """A copy of a finished run whose progress says the constraint was inactive in every epoch (a warm start
    that outlasted the run): export names the cause instead of shipping the initial network's flat cost, and
    writes nothing; the original run, with active epochs, exports."""
    import csv
    import shutil

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    with open(run / "progress.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert any(r["constraint_active"] == "1" for r in rows)
    for r in rows:
        r["constraint_active"] = "0"
    with open(run / "progress.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    out = tmp_path / "c.onnx"
    with pytest.raises(RunDirError, match=rf"the constraint was never trained \(constraint_active is 0 in all {len(rows)} epochs"):
        export_constraint(run, out)
    assert not out.exists()
    assert export_constraint(tiny_run, tmp_path / "ok.onnx").stat().st_size > 0


@pytest.mark.parametrize("fast_update", [True, False])
def test_narrow_cost_critic_trains_and_exports(fast_update, tmp_path):
    """cost_critic_net gives Q_c its own width; the export rebuilds it from the run's config."""
    from icl_gym.demos import load_demos
    from icl_gym.learn import ConstraintLearner, make_config

    from conftest import TASK, TINY

    cfg = make_config(
        "irl-plus", TASK, overrides={**TINY, "cost_critic_net": (8,), "shared_cost_critic": False, "fast_update": fast_update}
    )
    learner = ConstraintLearner(
        task_id=TASK, demos=load_demos(TASK), config=cfg, run_dir=tmp_path / "run", progress=False
    )
    assert [
        m.out_features for m in learner.model.cost_critic.q_networks[0] if hasattr(m, "out_features")
    ] == [
        8,
        1,
    ]
    learner.train()
    critic = learner.model.cost_critic  # the trained critic itself, not a rebuild from the run folder
    out = export_constraint(tmp_path / "run", tmp_path / "c.onnx")
    sess = ort.InferenceSession(str(out), providers=["CPUExecutionProvider"])
    o = np.random.default_rng(0).normal(0, 2, (5, 4)).astype(np.float32)
    a = np.zeros((5, 2), np.float32)
    _, cost_q = sess.run(None, {"obs": o, "act": a})
    with th.no_grad():
        ref_q = th.min(th.cat(critic(th.as_tensor(o), th.as_tensor(a)), 1), 1).values.numpy()
    np.testing.assert_allclose(cost_q, ref_q, rtol=1e-4, atol=1e-5)


def test_export_reads_the_spaces_the_run_recorded(tiny_run, tmp_path, monkeypatch):
    """A finished run records its spaces, so export makes no env; a run recorded before that falls back to
    the task's env and gives the same bounds."""
    import json
    import shutil

    import gymnasium as gym

    from icl_runtime import LearnedConstraint

    meta = json.loads((tiny_run / "cost_net.json").read_text())
    env = gym.make(meta["task_id"])
    assert meta["spaces"]["observation"]["shape"] == list(env.observation_space.shape)

    def no_env(*a, **k):
        raise AssertionError("export made an env")

    with monkeypatch.context() as m:
        m.setattr(gym, "make", no_env)
        recorded = LearnedConstraint.load(export_constraint(tiny_run, tmp_path / "a.onnx"))
    old = tmp_path / "old_run"
    shutil.copytree(tiny_run, old)
    del meta["spaces"]
    (old / "cost_net.json").write_text(json.dumps(meta))
    fallback = LearnedConstraint.load(export_constraint(old, tmp_path / "b.onnx"))
    for which in ("obs", "act"):
        for a, b in zip(recorded.metadata.bounds(which), fallback.metadata.bounds(which), strict=True):
            np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(recorded.metadata.bounds("act")[1], env.action_space.high)


def test_card_describes_the_artifact_and_the_run(tiny_run, artifact, tmp_path):
    from icl_gym.export.card import write_card

    card = write_card(artifact, tiny_run, out=tmp_path / "card.md", extra={"Notes": "made by a test"}).read_text()
    assert card.startswith(f"# Constraint card: `{artifact.name}`")
    assert "learned on **`ICL/PointNavConstrained-v0`** with variant `irl-plus`" in card
    assert "## Source-task evaluation" in card and "## Notes\n\nmade by a test" in card
    assert "## Constraint recovery" not in card  # the tiny run has no recovery
    assert card.rstrip().endswith("```")
    reads_action = LearnedConstraint.load(artifact).metadata.reads_action
    assert ("safe = SafetyFilter(c) " in card) == reads_action and ("predictor=" in card) != reads_action


@pytest.mark.parametrize(
    "blind,support,quantile,says",
    [
        ("policy", "quantile", 0.99, "7 counterfactual states of the blind warm-start policy (those within the "
         "demonstrations' resolution"),
        ("policy", "quantile", 0.0, "7 counterfactual states of the blind warm-start policy (every one kept); the "
         "warm-start policy's return 1.0, the demonstrator's 2.0;"),
        ("planner", "own_path", 0.99, "7 counterfactual states of the constraint-blind reward planner (those within "
         "one demonstrator step of the demonstration's own path dropped);"),
        ("planner", "paths", 0.99, "reward planner (those within one demonstrator step of the demonstration's own path "
         "or of any demonstration state dropped);"),
    ],
)
def test_card_says_what_rolled_the_evidence_and_which_states_count(blind, support, quantile, says):
    from icl_gym.export.card import _recovery
    from icl_gym.learn import make_config

    rep = {"n_counterfactual_states": 7, "blind": blind, "blind_policy_return": 1.0, "expert_return": 2.0,
           "holdout_false_positive_rate": 0.01, "settings": {"support": support, "support_quantile": quantile}}
    assert says in "\n".join(_recovery({"recovery_report": json.dumps(rep)}))
    # an exported artifact keeps the settings in its training config only
    cfg = make_config("icl-stable", overrides={"recovery.support": support, "recovery.support_quantile": quantile})
    raw = {"recovery_report": json.dumps({k: v for k, v in rep.items() if k != "settings"}),
           "training_config": json.dumps(cfg.to_dict())}
    assert says in "\n".join(_recovery(raw))


def test_card_of_a_state_only_constraint_applies_it_with_a_predictor(tmp_path):
    from icl_gym.export.card import write_card

    shipped = Path(__file__).resolve().parent.parent / "export" / "fmu_cart_constraint.onnx"
    card = write_card(shipped, None, out=tmp_path / "card.md").read_text()
    assert "reads the action: false" in card and "SafetyFilter(c, predictor=model, horizon=10)" in card


@pytest.mark.parametrize(
    "head,features,use_action,batch_norm",
    [
        ("sigmoid", [0, 1], False, False),
        ("plus", None, True, False),
        ("softplus", [3, 0, 0], True, False),  # reordered and repeated features
        ("base", [2], False, False),
        ("feasibility", [1, 2], True, False),
        ("softplus", None, True, True),  # BatchNorm: the full graph's cost nodes are cut out instead
    ],
)
def test_cost_graph_matches_torch_for_every_head(head, features, use_action, batch_norm):
    import base64

    import onnxruntime as ort
    import torch as th

    from icl_gym.export.onnx_export import _ExportGraph, _to_onnx, cost_graph
    from icl_gym.learn.cost_net import CostNet

    th.manual_seed(0)
    rng = np.random.default_rng(0)
    in_dim = (4 if features is None else len(features)) + (2 if use_action else 0)
    net = CostNet(
        obs_dim=4, act_dim=2, obs_features=features, use_action=use_action, hidden=(8, 8), head=head,
        batch_norm=batch_norm, input_mean=rng.normal(size=in_dim), input_std=rng.uniform(0.5, 2.0, in_dim),
    )
    for p in net.parameters():  # away from the zero-initialised head
        th.nn.init.normal_(p, std=0.7)
    net.eval()
    graph = _ExportGraph(net, None).eval()
    sub = ort.InferenceSession(base64.b64decode(cost_graph(_to_onnx(graph, 4, 2), net)), providers=["CPUExecutionProvider"])
    names = [i.name for i in sub.get_inputs()]
    assert names == (["obs", "act"] if use_action or batch_norm else ["obs"])
    obs = rng.uniform(-3, 3, (500, 4)).astype(np.float32)
    act = rng.uniform(-1, 1, (500, 2)).astype(np.float32)
    got = sub.run(None, {k: {"obs": obs, "act": act}[k] for k in names})[0]
    np.testing.assert_allclose(got, net.predict(obs, act), rtol=1e-4, atol=1e-5)


def test_recovered_constraint_of_an_older_run_folder_loads(tmp_path):
    """Run folders from before the classifier became a CostNet: one ``mlp`` Sequential, no ``head`` recorded."""
    import json

    import torch as th

    from icl_gym.export.onnx_export import load_recovered
    from icl_gym.learn.cost_net import CostNet

    th.manual_seed(0)
    kwargs = {"obs_dim": 4, "act_dim": 2, "obs_features": [0, 1], "use_action": False, "hidden": [8, 8],
              "input_mean": [0.5, -0.1], "input_std": [1.5, 0.3]}
    net = CostNet(**kwargs, head="sigmoid")
    for p in net.parameters():
        th.nn.init.normal_(p, std=0.5)
    old = {}
    for k, v in net.state_dict().items():
        if k.startswith("body."):
            k = "mlp." + k[len("body."):]
        elif k.startswith("out."):
            k = "mlp.4." + k[len("out."):]
        old[k] = v
    th.save(old, tmp_path / "feasibility_net.pt")
    (tmp_path / "feasibility_net.json").write_text(json.dumps({"constructor": kwargs, "report": {"threshold": 0.5}}))
    loaded, report = load_recovered(tmp_path)
    obs, act = np.random.default_rng(0).normal(size=(50, 4)), np.zeros((50, 2))
    np.testing.assert_allclose(loaded.predict(obs, act), net.predict(obs, act), rtol=1e-6)
    assert loaded.head == "sigmoid" and report == {"threshold": 0.5}
