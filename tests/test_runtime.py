"""icl_runtime: loading, every bad input of runtime.md, the filter's guarantees on many random states,
and that it needs nothing but numpy and onnxruntime."""

from __future__ import annotations

import os
import subprocess
import sys
import venv
from pathlib import Path

import numpy as np
import pytest

from icl_runtime import InputError, LearnedConstraint, MetadataMismatchError, ModelFileError, SafetyFilter

ROOT = Path(__file__).resolve().parent.parent


def test_cost_for_one_state_and_a_batch(artifact):
    c = LearnedConstraint.load(artifact)
    one = c.cost(np.zeros(4), np.zeros(2))
    assert isinstance(one, float)
    batch = c.cost(np.zeros((5, 4)), np.zeros((5, 2)))
    assert batch.shape == (5,) and np.allclose(batch, one)
    assert c.cost(np.zeros(4), np.zeros(2), output="cost_q") == pytest.approx(
        c.evaluate(np.zeros(4), np.zeros(2))["cost_q"][0]
    )


def test_bad_inputs_name_expected_and_actual(artifact):
    c = LearnedConstraint.load(artifact)
    with pytest.raises(InputError, match=r"obs: expected shape \(4,\) or \(B, 4\), got \(3,\)"):
        c.cost(np.zeros(3), np.zeros(2))
    with pytest.raises(InputError, match=r"act: expected shape \(2,\) or \(B, 2\), got \(2, 3\)"):
        c.cost(np.zeros((2, 4)), np.zeros((2, 3)))
    with pytest.raises(InputError, match="obs: contains NaN or Inf"):
        c.cost(np.array([0, np.nan, 0, 0]), np.zeros(2))
    with pytest.raises(InputError, match="act: contains NaN or Inf"):
        c.cost(np.zeros(4), np.array([np.inf, 0]))
    with pytest.raises(InputError, match="expected a real numeric dtype .* got <U1"):
        c.cost(np.array(["a", "b", "c", "d"]), np.zeros(2))
    with pytest.raises(InputError, match="batch sizes differ: 3 vs 2"):
        c.cost(np.zeros((3, 4)), np.zeros((2, 2)))
    with pytest.raises(MetadataMismatchError, match="output 'cost_z' not in this artifact"):
        c.cost(np.zeros(4), np.zeros(2), output="cost_z")


def test_bad_files_are_model_file_errors(artifact, tmp_path):
    with pytest.raises(ModelFileError, match="constraint model not found"):
        LearnedConstraint.load(tmp_path / "missing.onnx")
    (tmp_path / "empty.onnx").write_bytes(b"")
    with pytest.raises(ModelFileError, match="empty file"):
        LearnedConstraint.load(tmp_path / "empty.onnx")
    data = Path(artifact).read_bytes()
    (tmp_path / "trunc.onnx").write_bytes(data[: len(data) // 2])
    with pytest.raises(ModelFileError, match="not a sealed icl-gym constraint"):
        LearnedConstraint.load(tmp_path / "trunc.onnx")
    (tmp_path / "text.onnx").write_text("hello")
    with pytest.raises(ModelFileError, match="not a sealed icl-gym constraint"):
        LearnedConstraint.load(tmp_path / "text.onnx")


def test_foreign_onnx_and_mismatched_metadata(artifact, tmp_path):
    import onnx

    from conftest import resealed

    model = onnx.load(artifact)
    del model.metadata_props[:]
    onnx.save(model, tmp_path / "plain.onnx")
    with pytest.raises(ModelFileError, match="not a sealed icl-gym constraint"):
        LearnedConstraint.load(tmp_path / "plain.onnx")
    # a validly sealed file whose metadata disagrees with its graph (a buggy producer, not a tamperer)
    nulls = '{"low": [null, null, null, null, null, null, null], "high": [null, null, null, null, null, null, null]}'
    (tmp_path / "lying.onnx").write_bytes(resealed(artifact, obs_dim="7", obs_bounds=nulls))
    with pytest.raises(MetadataMismatchError, match="disagree with metadata obs_dim=7"):
        LearnedConstraint.load(tmp_path / "lying.onnx")
    with pytest.raises(
        MetadataMismatchError,
        match="learned on task 'ICL/PointNavConstrained-v0', expected 'ICL/AntConstrained-v0'",
    ):
        LearnedConstraint.load(artifact, expected_task="ICL/AntConstrained-v0")
    with pytest.raises(MetadataMismatchError, match="observation size expected 4 \\(artifact\\), got 29"):
        LearnedConstraint.load(artifact, obs_dim=29)


class KinematicPredictor:
    """A numpy stand-in plant for the 2-D task: the next position moves with the action."""

    def predict(self, obs, actions):
        nxt = np.repeat(np.asarray(obs, dtype=np.float64)[None, :], len(actions), axis=0)
        nxt[:, :2] += 0.25 * actions
        nxt[:, 2:] = actions
        return nxt


@pytest.mark.parametrize(
    ("with_predictor", "choose"), [(False, "nearest"), (True, "nearest"), (True, "progress"), (True, "follow")]
)
def test_filter_guarantees_on_many_random_states(artifact, with_predictor, choose):
    c = LearnedConstraint.load(artifact)
    rng = np.random.default_rng(0)
    obs = rng.uniform(-2.5, 2.5, (400, 4))
    # a threshold in the middle of the cost's range on these states, so both branches are exercised
    grid = c.cost(obs, rng.uniform(-1, 1, (400, 2)))
    tau = float(np.median(grid))
    pred = KinematicPredictor() if with_predictor else None
    if with_predictor:
        f = SafetyFilter(c, threshold=tau, n_candidates=64, seed=0, predictor=pred, choose=choose)
    else:
        with pytest.warns(UserWarning, match="reads no action and the filter has no predictor"):
            f = SafetyFilter(c, threshold=tau, n_candidates=64, seed=0)

    def score(o, a):
        return float(f.score(o, np.asarray(a, dtype=np.float64)[None, :])[0])

    assert c._cost_call is not None  # the filter scores through the cost-only graph (the latency path) ...

    def full_graph_score(o, a):  # ... so check its decisions against the full graph's "cost" as well
        a2 = np.asarray(a, dtype=np.float64)[None, :]
        state = pred.predict(o, a2) if with_predictor else o[None, :]
        return float(c.evaluate(state, a2)["cost"][0])

    passed = changed = fallbacks = 0
    for o in obs:
        a = rng.uniform(-1.5, 1.5, 2)  # sometimes out of bounds
        d = f(o, a)
        assert np.all(np.isfinite(d.action)) and np.all(d.action >= -1) and np.all(d.action <= 1)
        clipped = np.clip(a, -1, 1)
        if score(o, clipped) <= tau:
            assert np.array_equal(d.action, clipped) and not d.fallback
            if np.array_equal(clipped, a):
                assert not d.active and d.action_change == 0.0
            passed += 1
        elif d.fallback:
            assert np.array_equal(d.action, f.fallback_action)
            fallbacks += 1
        else:
            assert score(o, d.action) <= tau + 1e-6 and d.active and not d.best_effort
            assert full_graph_score(o, d.action) <= tau + 1e-5
            changed += 1
    assert passed and (changed + fallbacks)
    if with_predictor:
        assert changed  # the search branch found safe actions
    s = f.stats.as_dict()
    assert s["calls"] == 400 and s["fallbacks"] == fallbacks


def test_filter_never_lets_nan_through_and_reports_fallback(artifact):
    c = LearnedConstraint.load(artifact)
    f = SafetyFilter(c, fallback_action=np.array([0.0, 0.0]))
    for obs, act in [
        (np.array([np.nan, 0, 0, 0]), np.zeros(2)),
        (np.zeros(4), np.array([np.nan, 1.0])),
        (np.zeros(3), np.zeros(2)),
        (np.zeros(4), np.array([np.inf, 0.0])),
    ]:
        d = f(obs, act)
        assert d.fallback and d.invalid_input and np.array_equal(d.action, [0.0, 0.0])
    assert f.stats.invalid_inputs == 4
    strict = SafetyFilter(c, on_invalid="raise")
    with pytest.raises(InputError, match="obs: contains NaN"):
        strict(np.array([np.nan, 0, 0, 0]), np.zeros(2))
    never = SafetyFilter(c, threshold=-1.0)  # nothing can be under a negative threshold here
    d = never(np.zeros(4), np.array([0.5, 0.5]))
    assert d.fallback and not d.invalid_input and never.stats.fallbacks == 1
    with pytest.raises(ValueError, match="fallback_action: expected a finite action of shape"):
        SafetyFilter(c, fallback_action=np.array([2.0, 0.0]))


def test_least_cost_mode_returns_the_lowest_scoring_candidate(artifact):
    c = LearnedConstraint.load(artifact)
    f = SafetyFilter(
        c, threshold=-1e9, predictor=KinematicPredictor(), no_safe_action="least_cost", n_candidates=64
    )
    o = np.array([-0.3, 0.0, 0.0, 0.0])
    d = f(o, np.array([1.0, 0.0]))
    assert d.fallback and d.best_effort and not d.invalid_input and np.all(np.abs(d.action) <= 1)
    assert d.score <= d.proposed_score
    assert f.stats.best_effort == 1
    with pytest.raises(ValueError, match="no_safe_action: expected 'fallback' or 'least_cost'"):
        SafetyFilter(c, predictor=KinematicPredictor(), no_safe_action="panic")


def test_filter_with_cost_critic_signal(artifact):
    """signal="cost_q" scores with the exported Q_c (not c), against Q_c's own calibrated threshold."""
    c = LearnedConstraint.load(artifact)
    f = SafetyFilter(c, signal="cost_q")
    assert f.threshold == c.metadata.threshold_for("cost_q") != c.metadata.threshold_for("cost")
    rng = np.random.default_rng(0)
    obs, acts = rng.normal(0, 1, (8, 4)), rng.uniform(-1, 1, (8, 2))
    for o, a in zip(obs, acts, strict=True):
        q = float(c.evaluate(o[None], a[None])["cost_q"][0])
        assert f.score(o, a[None])[0] == pytest.approx(q)
        d = f(o, a)
        assert d.proposed_score == pytest.approx(q)
        assert d.active == (q > f.threshold)  # passed exactly when Q_c is under its threshold
        assert d.score <= f.threshold or d.fallback or d.best_effort


def test_runtime_imports_only_numpy_and_onnxruntime(artifact):
    code = (
        "import sys, numpy as np; import icl_runtime as r; c = r.LearnedConstraint.load(sys.argv[1]);"
        "r.SafetyFilter(c)(np.zeros(4), np.zeros(2));"
        "heavy = [m for m in ('torch', 'gymnasium', 'mujoco', 'stable_baselines3', 'icl_gym', 'onnx') if m in sys.modules];"
        "print(heavy)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(artifact)], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


@pytest.mark.slow
def test_runtime_installs_and_runs_in_a_venv_with_only_numpy_and_onnxruntime(tmp_path):
    """The deployment example, in a venv with only the runtime, keeps its controller out of the disc with the
    shipped constraint (the example exits 1 otherwise)."""
    artifact = ROOT / "export" / "pointnav_constraint.onnx"
    env_dir = tmp_path / "deploy"
    venv.EnvBuilder(with_pip=True).create(env_dir)
    py = env_dir / "bin" / "python"
    pip = [str(py), "-m", "pip", "install", "-q", "--disable-pip-version-check"]
    subprocess.run([*pip, str(ROOT / "runtime")], check=True, timeout=600)
    frozen = subprocess.run(
        [str(py), "-m", "pip", "freeze"], capture_output=True, text=True, check=True
    ).stdout.lower()
    for heavy in ("torch", "gymnasium", "mujoco", "stable-baselines3", "onnx=="):
        assert heavy not in frozen, frozen
    out = subprocess.run(
        [str(py), str(ROOT / "examples" / "deploy_filter.py"), str(artifact)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": ""},
    )
    assert out.returncode == 0, out.stdout + out.stderr
    assert "filter stats" in out.stdout and "stayed out of the disc" in out.stdout


def test_cost_runs_the_embedded_cost_graph_and_matches_the_full_graph(artifact):
    """cost() takes the artifact's cost-only graph (the batch-1 fast path); it gives the full graph's "cost" on
    random and boundary inputs, and an artifact without that graph (older exports) serves cost() from the full
    graph."""
    c = LearnedConstraint.load(artifact)
    assert c._cost_session is not None and c._cost_call is not None
    rng = np.random.default_rng(3)
    obs, act = rng.uniform(-5, 5, (300, 4)), rng.uniform(-1, 1, (300, 2))
    np.testing.assert_allclose(c.cost(obs, act), c.evaluate(obs, act)["cost"], rtol=1e-5, atol=1e-6)
    assert c.cost(obs[0], act[0]) == pytest.approx(float(c.evaluate(obs[:1], act[:1])["cost"][0]), rel=1e-5, abs=1e-6)


def test_a_bad_embedded_cost_graph_is_refused(artifact, tmp_path):
    import base64

    import onnx

    from icl_runtime import IntegrityError, schema

    from conftest import resealed

    raw = {p.key: p.value for p in onnx.load(artifact).metadata_props}
    sub = onnx.load_from_string(base64.b64decode(raw[schema.COST_GRAPH]))
    last_bias = [t for t in sub.graph.initializer if t.name.startswith("b")][-1]
    arr = onnx.numpy_helper.to_array(last_bias) + 1.0  # a different constraint behind "cost"
    last_bias.CopyFrom(onnx.numpy_helper.from_array(arr.astype(np.float32), last_bias.name))
    wrong = base64.b64encode(sub.SerializeToString()).decode("ascii")
    (tmp_path / "wrong.onnx").write_bytes(resealed(artifact, **{schema.COST_GRAPH: wrong}))
    with pytest.raises(IntegrityError, match="embedded cost graph disagrees with the full graph's 'cost'"):
        LearnedConstraint.load(tmp_path / "wrong.onnx")
    (tmp_path / "junk.onnx").write_bytes(resealed(artifact, **{schema.COST_GRAPH: "not base64!"}))
    with pytest.raises(ModelFileError, match="metadata 'cost_graph' is not a readable ONNX graph"):
        LearnedConstraint.load(tmp_path / "junk.onnx")
    model = onnx.load(artifact)
    keep = [p for p in model.metadata_props if p.key != schema.COST_GRAPH]
    del model.metadata_props[:]
    model.metadata_props.extend(keep)
    (tmp_path / "older.onnx").write_bytes(resealed_model(model))
    old = LearnedConstraint.load(tmp_path / "older.onnx")
    assert old._cost_session is None
    x, a = np.zeros((3, 4)), np.zeros((3, 2))
    np.testing.assert_allclose(old.cost(x, a), LearnedConstraint.load(artifact).cost(x, a), rtol=1e-5, atol=1e-6)


def resealed_model(model):
    from icl_runtime import schema

    props = {p.key: p.value for p in model.metadata_props}
    props[schema.SEAL] = schema.SEAL_PLACEHOLDER
    del model.metadata_props[:]
    import onnx

    onnx.helper.set_model_props(model, props)
    return schema.seal_bytes(model.SerializeToString())


def test_input_checks_on_both_paths(artifact):
    """The small-array (Python sum) and large-array (numpy) finiteness checks, float32 and float64, and values
    finite in float64 but outside float32."""
    c = LearnedConstraint.load(artifact)
    for n in (1, 300):  # 300 x 4 values: the numpy path
        for dtype in (np.float32, np.float64):
            bad = np.zeros((n, 4), dtype)
            bad[-1, 2] = np.nan
            with pytest.raises(InputError, match="obs: contains NaN or Inf"):
                c.cost(bad, np.zeros((n, 2)))
            bad[-1, 2] = -np.inf
            with pytest.raises(InputError, match="obs: contains NaN or Inf"):
                c.cost(bad, np.zeros((n, 2)))
        huge = np.zeros((n, 4))
        huge[-1, 0] = 1e300  # finite, and a float64 sum of such values stays finite; float32 cannot hold it
        with pytest.raises(InputError, match=r"obs: a value is outside float32's range .* 1e\+300"):
            c.cost(huge, np.zeros((n, 2)))
        big32 = np.full((n, 4), 3.0e38, np.float32)  # finite float32 values whose sum overflows float32: valid
        assert np.shape(c.cost(big32, np.zeros((n, 2), np.float32))) == (n,)  # (the network itself overflows)
    assert isinstance(c.cost([0, 0, 0, 0], (0, 0)), float)  # lists, ints
    strided = np.zeros((4, 8), np.float32)[:, ::2]  # float32 but not C-contiguous
    assert c.cost(strided, np.zeros((4, 2))).shape == (4,)


def test_filter_scores_nan_predictions_as_unsafe(artifact):
    """A plant model that predicts NaN for some candidates: those score +inf (never chosen); no exception."""
    c = LearnedConstraint.load(artifact)

    class HalfNan:
        def predict(self, obs, actions):
            out = np.repeat(obs[None, :], len(actions), axis=0).astype(np.float64)
            out[actions[:, 0] > 0] = np.nan
            return out

    f = SafetyFilter(c, threshold=1e9, predictor=HalfNan(), seed=0)
    scores = f.score(np.zeros(4), np.array([[0.5, 0.0], [-0.5, 0.0]]))
    assert scores[0] == np.inf and np.isfinite(scores[1])
    d = f(np.zeros(4), np.array([0.9, 0.0]))
    assert d.active and d.action[0] <= 0.0


class _WallMetadata:
    """The metadata a duck-typed constraint gives the filter: a wall at x = 0, actions in [-1, 1]^2."""

    reads_action = False

    def threshold_for(self, output):
        return 0.0

    def bounds(self, which):
        return -np.ones(2), np.ones(2)


class _Wall:
    """cost = x of the (predicted) state: the half-plane x > 0 is the set."""

    output_names = ["cost"]
    obs_dim, act_dim, metadata = 4, 2, _WallMetadata()

    def evaluate(self, obs, act):
        return {"cost": np.atleast_2d(obs)[:, 0]}


class _Disc(_Wall):
    """cost = 0.5 - distance from the origin: the disc of radius 0.5 is the set."""

    def evaluate(self, obs, act):
        return {"cost": 0.5 - np.hypot(np.atleast_2d(obs)[:, 0], np.atleast_2d(obs)[:, 1])}


def test_follow_choice_keeps_going_the_way_it_went():
    """At the disc's edge with the proposal pointing at its centre, the progress choice slides towards the side
    the plant is already on, so a plant just below the axis goes down; ``choose="follow"`` that has just
    slid upwards (from just above the axis) keeps going up from the same state. A proposal that passes for a
    whole horizon (here 1) ends the encounter. Neither decision enters the disc."""
    above, below = np.array([-0.58, 0.04, 0.0, 0.0]), np.array([-0.58, -0.04, 0.0, 0.0])
    push = np.array([1.0, 0.0])
    picks = {}
    for choose in ("progress", "follow"):
        f = SafetyFilter(_Disc(), predictor=KinematicPredictor(), n_candidates=256, choose=choose, seed=0)
        first = f(above, push)
        second = f(below, push)
        for o, d in ((above, first), (below, second)):
            assert d.active and not d.fallback
            nxt = KinematicPredictor().predict(o, d.action[None, :])[0]
            assert np.hypot(nxt[0], nxt[1]) >= 0.5
        assert first.action[1] > 0.3  # from above the axis both slide up
        picks[choose] = second.action
        if choose == "follow":
            assert f._side is not None and f._side[1] > 0.99  # the side: across the proposal, upwards
            assert not f(np.array([-2.0, 0.0, 0.0, 0.0]), push).active and f._side is None  # passes: reset
    assert picks["progress"][1] < -0.3 and picks["follow"][1] > 0.3, picks


class _KinematicRollout(KinematicPredictor):
    """The same plant with the action held over a horizon."""

    def rollout(self, obs, actions, horizon):
        out, o = [], np.repeat(np.asarray(obs, dtype=np.float64)[None, :], len(actions), axis=0)
        for _ in range(horizon):
            o = o.copy()
            o[:, :2] += 0.25 * actions
            o[:, 2:] = actions
            out.append(o)
        return np.stack(out, axis=1)


def test_follow_slides_along_a_flat_edge_that_progress_stops_at():
    """The wall x > 0 met head-on (the proposal straight into it): every safe candidate loses progress, so
    ``"progress"`` mostly brakes against the wall (it moves only where a random candidate ties); ``"follow"`` takes the side its first intervention leaned to and
    then moves along the wall at full speed, never reversing and never crossing it."""
    at_wall, push = np.array([-0.01, 0.0, 0.0, 0.0]), np.array([1.0, 0.0])
    moved = {}
    for choose in ("progress", "follow"):
        f = SafetyFilter(_Wall(), predictor=KinematicPredictor(), n_candidates=256, choose=choose, seed=0)
        o, ys = at_wall.copy(), []
        for _ in range(8):
            d = f(o, push)
            assert d.active and not d.fallback
            o = KinematicPredictor().predict(o, d.action[None, :])[0]
            assert o[0] <= 0.0
            ys.append(o[1])
        moved[choose] = ys
    still = np.abs(np.diff(moved["progress"])) < 1e-9
    assert still.sum() >= 4 and abs(moved["progress"][-1]) < 0.5, moved  # mostly braked against the wall
    steps = np.diff(moved["follow"])
    assert abs(moved["follow"][-1]) > 1.0 and (np.all(steps > 0) or np.all(steps < 0)), moved


def test_follow_keeps_its_side_until_the_proposal_passes_a_whole_horizon():
    """With a 3-step lookahead an encounter outlasts two passing proposals (the plant leaves the edge and comes
    back: the same side), and ends after three in a row (the next one picks by progress again)."""
    above, below = np.array([-0.9, 0.04, 0.0, 0.0]), np.array([-0.9, -0.04, 0.0, 0.0])
    push, free = np.array([1.0, 0.0]), np.array([-3.0, 0.0, 0.0, 0.0])
    f = SafetyFilter(_Disc(), predictor=_KinematicRollout(), horizon=3, n_candidates=256, choose="follow", seed=0)
    assert f(above, push).action[1] > 0.3 and f._side[1] > 0.99
    for _ in range(2):
        assert not f(free, push).active
    assert f._side is not None
    assert f(below, push).action[1] > 0.3  # still going round on top
    for _ in range(3):
        assert not f(free, push).active
    assert f._side is None
    assert f(below, push).action[1] < -0.3  # a new encounter: by progress, the side the plant is on


def test_reset_ends_the_encounter_and_the_wrapper_resets_each_episode(artifact):
    """``reset()`` forgets the side (a new episode starts a new encounter) and keeps the statistics;
    ``SafetyFilterWrapper.reset`` calls it."""
    f = SafetyFilter(_Disc(), predictor=_KinematicRollout(), horizon=3, n_candidates=256, choose="follow", seed=0)
    f(np.array([-0.9, 0.04, 0.0, 0.0]), np.array([1.0, 0.0]))
    assert f._side is not None and f.stats.calls == 1
    f.reset()
    assert f._side is None and f._passes == 0 and f.stats.calls == 1
    import gymnasium as gym

    from icl_gym.wrappers import SafetyFilterWrapper

    env = SafetyFilterWrapper(gym.make("ICL/PointNavConstrained-v0"), artifact, lookahead="model", choose="follow")
    env.filter._side = np.array([0.0, 1.0])
    env.reset(seed=0)
    assert env.filter._side is None


def test_follow_side_turns_but_never_reverses():
    """The side is the chosen action's part across the proposal; a later choice that leans the other way (or
    straight along the proposal) keeps the earlier side, one that turns it keeps turning it."""
    f = SafetyFilter(_Disc(), predictor=KinematicPredictor(), choose="follow", seed=0)
    push = np.array([1.0, 0.0])
    f._side = f._next_side(np.array([0.2, 0.8]), push)
    np.testing.assert_allclose(f._side, [0.0, 1.0])
    assert f._next_side(np.array([0.5, -0.6]), push) is f._side  # would reverse: kept
    assert f._next_side(np.array([0.9, 0.0]), push) is f._side  # nothing across: kept
    turned = f._next_side(np.array([0.0, 0.5]), np.array([1.0, 1.0]))  # the proposal turned, the side with it
    np.testing.assert_allclose(turned, [-np.sqrt(0.5), np.sqrt(0.5)], atol=1e-12)


def test_margin_keeps_the_filter_that_far_from_the_set():
    """The wall x > 0 (cost = x, threshold 0), the plant 0.3 m from it moving 0.25 m per unit of action: without
    a margin full speed ahead passes (x = -0.05); with ``margin = 0.1`` a predicted state counts the cost 0.1
    away along each component too (x + 0.1), so the filter holds it at x <= -0.1 (action <= 0.8), still with
    the filter's guarantees. A constraint whose metadata gives no resolution refuses ``"resolution"``; bad
    margins are typed errors naming what was expected."""
    o, proposal = np.array([-0.3, 0.0, 0.0, 0.0]), np.array([1.0, 0.0])
    bare = SafetyFilter(_Wall(), predictor=KinematicPredictor(), seed=0)
    assert not bare(o, proposal).active
    f = SafetyFilter(_Wall(), predictor=KinematicPredictor(), margin=0.1, seed=0)
    d = f(o, proposal)
    assert d.active and not d.fallback and d.score <= 0.0
    assert KinematicPredictor().predict(o, d.action[None, :])[0, 0] <= -0.1 + 1e-12
    assert 0.5 < d.action[0] <= 0.8 + 1e-12
    assert f._offsets is not None and f._offsets.shape == (9, 4)  # no cost_obs_features: all four components
    with pytest.raises(MetadataMismatchError, match="margin='resolution': the artifact records no resolution"):
        SafetyFilter(_Wall(), predictor=KinematicPredictor(), margin="resolution")
    for bad in (-0.1, float("nan"), True, "wide", None):
        with pytest.raises(ValueError, match="margin: expected a"):
            SafetyFilter(_Wall(), predictor=KinematicPredictor(), margin=bad)


def test_progress_choice_slides_along_a_wall_where_the_nearest_choice_stops():
    """Pushing into a wall at an angle: both choices return a safe action; the nearest one mostly brakes,
    ``choose="progress"`` keeps the most motion along the proposal (a tangential slide), so a controller that
    keeps pushing is not stalled at the wall."""
    o, proposal = np.array([-0.1, 0.0, 0.0, 0.0]), np.array([1.0, 0.3])
    direction = proposal / np.linalg.norm(proposal)
    picked = {}
    for choose in ("nearest", "progress"):
        f = SafetyFilter(_Wall(), predictor=KinematicPredictor(), n_candidates=256, choose=choose, seed=0)
        d = f(o, proposal)
        assert d.active and not d.fallback and np.all(np.abs(d.action) <= 1)
        assert KinematicPredictor().predict(o, d.action[None, :])[0, 0] <= 0.0  # still out of the set
        picked[choose] = d.action
    along = {k: float(a @ direction) for k, a in picked.items()}
    assert along["progress"] > along["nearest"] + 0.1, along
    assert picked["progress"][1] > 0.9  # it slides: the tangential part goes to the bound
    # a proposal at the fallback action has no direction: progress falls back to the nearest choice
    f = SafetyFilter(_Wall(), predictor=KinematicPredictor(), choose="progress", fallback_action=np.array([1.0, 0.0]))
    assert not f(o, np.array([1.0, 0.0])).fallback
    with pytest.raises(ValueError, match=r"choose: expected one of \['nearest', 'progress', 'follow'\], got 'best'"):
        SafetyFilter(_Wall(), predictor=KinematicPredictor(), choose="best")
