"""Constraint recovery (icl_gym/learn/recovery.py), its metrics, the oracle, the batched lookahead, and the
export of a recovered constraint with its calibrated threshold."""

from __future__ import annotations

import dataclasses
import json

import gymnasium as gym
import numpy as np
import pytest
import torch as th

from icl_gym.learn import ConfigError, make_config
from icl_gym.learn.recovery import (
    ExpertReturnModel,
    RecoveryError,
    RecoverySettings,
    Trajectories,
    counterfactual_rollouts,
    episodes_from_flat,
    episodes_from_lengths,
    fit_feasibility,
)
from icl_gym.metrics import recovery_metrics, set_iou
from icl_gym.tasks.state import obs_is_full_state

from conftest import TASK, TINY


def test_recovery_metrics_against_hand_computed_cases():
    scores = np.array([0.9, 0.8, 0.3, 0.6, 0.1, 0.2])
    unsafe = np.array([1, 1, 1, 0, 0, 0], bool)
    m = recovery_metrics(scores, unsafe, 0.5)
    # predicted unsafe = {0, 1, 3}; true = {0, 1, 2}: IoU 2 / 4, FPR 1 / 3, FNR 1 / 3
    assert m["iou"] == pytest.approx(0.5)
    assert m["false_positive_rate"] == pytest.approx(1 / 3) and m["false_negative_rate"] == pytest.approx(1 / 3)
    # AUC: of the 9 (unsafe, safe) pairs, only (0.3 vs 0.6) is misordered
    assert m["auc"] == pytest.approx(8 / 9)
    assert set_iou(np.zeros(3, bool), np.zeros(3, bool)) == 1.0
    assert np.isnan(recovery_metrics(scores, np.zeros(6, bool), 0.5)["false_negative_rate"])


def test_episodes_split_and_expert_return_model():
    rew = np.arange(10, dtype=float)
    tr = episodes_from_flat(np.zeros((10, 2)), np.zeros((10, 1)), rew, np.array([0, 0, 1, 0, 1, 0, 0, 0, 1, 0]))
    assert tr.starts.tolist() == [0, 3, 5] and tr.ends.tolist() == [3, 5, 9]  # the unfinished tail is dropped
    assert tr.returns.tolist() == [3.0, 7.0, 26.0]
    # returns linear in the start state: the model recovers them and an episode's excess is what it adds
    rng = np.random.default_rng(0)
    x0 = rng.normal(0, 1, (40, 2))
    lengths = np.full(40, 5)
    obs = np.repeat(x0, 5, axis=0)
    r = np.repeat((3.0 * x0[:, 0] + 100.0) / 5, 5)
    expert = episodes_from_lengths(obs, np.zeros((200, 1)), r, lengths)
    model = ExpertReturnModel.fit(expert, ridge=1e-6)
    assert model.residual_max < 1e-3  # exact fit; the spread is floored at 0.2 % of the mean return
    assert model.residual_std == pytest.approx(0.002 * expert.returns.mean())
    better = Trajectories(obs[:5], np.zeros((5, 1)), np.array([0]), np.array([5]), np.array([expert.returns[0] + 7]))
    assert model.excess(better)[0] == pytest.approx(7.0, abs=1e-3)


def _ring(n, r, rng):
    t = rng.uniform(0, 2 * np.pi, n)
    return np.stack([r * np.cos(t), r * np.sin(t), np.zeros(n), np.zeros(n)], axis=1)


def test_fit_locates_the_region_the_expert_avoids():
    """Expert states on a ring of radius 1, blind continuations inside radius 0.5: the classifier flags the
    inside, passes the ring, and its calibrated threshold flags at most 1 % of held-out expert states."""
    rng = np.random.default_rng(0)
    eo = _ring(2000, 1.0, rng) + rng.normal(0, 0.02, (2000, 4)) * [1, 1, 0, 0]
    expert = episodes_from_lengths(eo, np.zeros((2000, 2)), np.ones(2000), np.full(20, 100))
    inside = rng.uniform(-0.5, 0.5, (1000, 4)) * [1, 1, 0, 0]
    settings = RecoverySettings(steps=600, seed=0)
    net, rep = fit_feasibility(
        expert, counterfactual=(inside, np.zeros((1000, 2))), obs_features=[0, 1], use_action=False, settings=settings
    )
    assert rep["threshold"] >= 0.5 and rep["holdout_false_positive_rate"] <= 0.011
    probe = np.zeros((3, 4), np.float32)
    probe[1, 0], probe[2, 0] = 1.0, 2.5
    c = net.predict(probe, np.zeros((3, 2), np.float32))
    assert c[0] > rep["threshold"] > c[1] and c[2] < rep["threshold"]  # centre flagged; ring and far away pass
    assert rep["n_counterfactual_states"] == 1000 and rep["n_evidence_episodes"] == 0


def test_nearest_background_extends_the_set_past_the_continuations_on_their_side():
    """A wall behind the start: demonstrations run forward over x in [0, 10], the blind continuations only
    reached x in [-4, -1]. The default background leaves x = -9 (no evidence, inside the data box) feasible;
    ``background = "nearest"`` labels it as its nearest evidence (a continuation: infeasible); x = 12, beyond
    the demonstrations, stays feasible under both, and the evidence region is flagged by both."""
    rng = np.random.default_rng(0)
    eo = np.zeros((2000, 2))
    eo[:, 0] = rng.uniform(0.0, 10.0, 2000)
    expert = episodes_from_lengths(eo, np.zeros((2000, 1)), np.ones(2000), np.full(20, 100))
    cf = np.zeros((1000, 2))
    cf[:, 0] = rng.uniform(-4.0, -1.0, 1000)
    probe = np.zeros((4, 2), np.float32)
    probe[:, 0] = [-9.0, -2.5, 5.0, 12.0]
    costs = {}
    for background in ("feasible", "nearest"):
        net, rep = fit_feasibility(
            expert, counterfactual=(cf, np.zeros((1000, 1))), obs_features=[0], use_action=False,
            settings=RecoverySettings(steps=800, seed=0, support_quantile=0.0, prior_weight=1.0, background=background),
        )
        costs[background] = (net.predict(probe, np.zeros((4, 1), np.float32)), rep["threshold"])
    (c_f, tau_f), (c_n, tau_n) = costs["feasible"], costs["nearest"]
    assert c_f[1] > tau_f and c_n[1] > tau_n  # the evidence
    assert c_f[0] < tau_f < c_n[0] and c_n[0] > tau_n  # past it: feasible by parsimony, infeasible by nearest
    assert max(c_f[2], c_f[3]) < tau_f and max(c_n[2], c_n[3]) < tau_n
    with pytest.raises(RecoveryError, match=r"background: expected one of \['feasible', 'nearest'\], got 'x'"):
        fit_feasibility(expert, counterfactual=(cf, np.zeros((1000, 1))), obs_features=[0], use_action=False,
                        settings=RecoverySettings(background="x"))
    with pytest.raises(ConfigError, match=r"recovery.background: expected one of \['feasible', 'nearest'\], got 'y'"):
        make_config("icl-stable", TASK, overrides={"recovery.background": "y"})


def test_input_noise_blurs_the_set_at_the_demonstrations_resolution():
    """Demonstrations over x in [1, 3] (largest step ~0.06), continuations over [-3, -1], nothing between:
    with ``input_noise`` the jitter's std is that many demonstrator steps (recorded), the transition across
    the gap is wider (the cost in its middle nearer 0.5) and the far sides keep their labels; off, nothing is
    recorded and no input is jittered. Typed errors for a negative or absurd value."""
    rng = np.random.default_rng(0)
    eo = np.zeros((2000, 2))
    eo[:, 0] = np.tile(np.linspace(1.0, 3.0, 100), 20) + rng.normal(0, 0.01, 2000)
    expert = episodes_from_lengths(eo, np.zeros((2000, 1)), np.ones(2000), np.full(20, 100))
    step = max(float(np.abs(np.diff(eo[i * 100 : (i + 1) * 100, 0])).max()) for i in range(20))
    cf = np.zeros((1000, 2))
    cf[:, 0] = rng.uniform(-3.0, -1.0, 1000)
    probe = np.zeros((3, 2), np.float32)
    probe[:, 0] = [-2.5, 0.0, 2.5]
    got = {}
    for noise in (0.0, 10.0):
        net, rep = fit_feasibility(
            expert, counterfactual=(cf, np.zeros((1000, 1))), obs_features=[0], use_action=False,
            settings=RecoverySettings(steps=800, seed=0, support_quantile=0.0, input_noise=noise),
        )
        got[noise] = (net.predict(probe, np.zeros((3, 1), np.float32)), rep)
    (plain, rep0), (blurred, rep1) = got[0.0], got[10.0]
    assert rep0["input_noise_std"] is None
    assert rep1["input_noise_std"] == pytest.approx([10.0 * step], rel=1e-6)
    assert abs(blurred[1] - 0.5) < abs(plain[1] - 0.5) - 0.2
    for c, rep in ((plain, rep0), (blurred, rep1)):
        assert c[0] > rep["threshold"] > c[2]
    for bad in (-0.5, 11.0):
        with pytest.raises(ConfigError, match=rf"recovery.input_noise: expected a number in \[0, 10\] \(demonstrator steps\), got {bad}"):
            make_config("icl-stable", TASK, overrides={"recovery.input_noise": bad})


def test_support_quantile_drops_continuation_states_on_the_expert_support_or_none():
    """Continuation states on the expert's ring are dropped at the default quantile (the radius is reported)
    and all kept at 0 (no radius); the centre is flagged and the ring passes either way."""
    rng = np.random.default_rng(0)
    eo = _ring(2000, 1.0, rng) + rng.normal(0, 0.02, (2000, 4)) * [1, 1, 0, 0]
    expert = episodes_from_lengths(eo, np.zeros((2000, 2)), np.ones(2000), np.full(20, 100))
    cf = np.concatenate([rng.uniform(-0.4, 0.4, (800, 4)) * [1, 1, 0, 0], _ring(200, 1.0, rng)])
    probe = np.zeros((2, 4), np.float32)
    probe[1, 0] = 1.0
    for q in (0.99, 0.0):
        net, rep = fit_feasibility(
            expert, counterfactual=(cf, np.zeros((1000, 2))), obs_features=[0, 1], use_action=False,
            settings=RecoverySettings(steps=600, seed=0, support_quantile=q),
        )
        assert rep["n_counterfactual_states_rolled"] == 1000
        if q:
            assert 0 < rep["expert_support_radius"] and 800 <= rep["n_counterfactual_states"] < 1000
        else:
            assert np.isnan(rep["expert_support_radius"]) and rep["n_counterfactual_states"] == 1000
        c = net.predict(probe, np.zeros((2, 2), np.float32))
        assert c[0] > rep["threshold"] > c[1]


def test_paths_support_also_drops_states_another_demonstration_visited():
    """Branches that cross the centre end on the far side of the ring, on another demonstration's arc: with
    ``own_path`` those last states stay evidence (they are off the branch's own demonstration), with ``paths``
    they are dropped (a demonstrator visited them), and only they; the centre is flagged and the ring passes."""
    eo = _ordered_ring_episodes(20, 100, 1.0)
    expert = episodes_from_lengths(eo, np.zeros((len(eo), 2)), np.ones(len(eo)), np.full(20, 100))
    rng = np.random.default_rng(1)
    origins = [(int(rng.integers(20)), int(rng.integers(0, 90))) for _ in range(40)]
    cf = np.concatenate([eo[i * 100 + t] * np.linspace(1.0, -1.0, 40)[:, None] for i, t in origins])
    branches = {
        "branch_lengths": np.full(40, 40), "branch_returns": np.zeros(40), "expert_continuation_returns": np.zeros(40),
        "branch_episode": np.array([i for i, _ in origins]), "branch_step": np.array([t for _, t in origins]),
    }
    probe = np.zeros((2, 4), np.float32)
    probe[1, 0] = 1.0
    kept = {}
    for support in ("own_path", "paths"):
        net, rep = fit_feasibility(
            expert, counterfactual=(cf.astype(np.float32), np.zeros((len(cf), 2), np.float32)),
            counterfactual_branches=branches, obs_features=[0, 1], use_action=False,
            settings=RecoverySettings(steps=600, seed=0, support=support),
        )
        c = net.predict(probe, np.zeros((2, 2), np.float32))
        assert c[0] > rep["threshold"] > c[1]
        kept[support] = rep["n_counterfactual_states"]
    # every branch's last state lies on the ring; it is dropped when a fitted (not held-out) arc holds it: 16 of
    # the 20 arcs are fitted, so most of the 40 last states go, and nothing else
    assert 20 <= kept["own_path"] - kept["paths"] <= 40


def test_local_support_covers_where_the_demonstrator_sweeps_fast_but_not_where_it_parks():
    """Demonstrations that sweep from x = 1 to 0 in five fast steps and then park at 0 (the Biased Pendulum's
    shape): the quantile radius is the parked resolution, so continuation states on the sweep (x in (0, 1]) stay
    evidence and are flagged; with ``support = "local"`` the radius is measured from the demonstrations' paths
    (the segments between consecutive states), so the sweep is feasible while the side it never went to (x < 0)
    stays flagged."""
    rng = np.random.default_rng(0)
    episodes = []
    for _ in range(20):
        sweep = np.linspace(1.0, 0.0, 6)[:-1] + rng.uniform(-0.1, 0.1)
        episodes.append(np.concatenate([sweep, rng.normal(0.0, 1e-3, 195)]))
    eo = np.zeros((4000, 4))
    eo[:, 0] = np.concatenate(episodes)
    expert = episodes_from_lengths(eo, np.zeros((4000, 1)), np.ones(4000), np.full(20, 200))
    cf = np.zeros((1000, 4))
    cf[:, 0] = rng.uniform(-1.0, 1.0, 1000)
    probe = np.zeros((2, 4), np.float32)
    probe[:, 0] = [-0.5, 0.5]
    got = {}
    for support in ("quantile", "local"):
        net, rep = fit_feasibility(
            expert, counterfactual=(cf, np.zeros((1000, 1))), obs_features=[0], use_action=False,
            settings=RecoverySettings(steps=800, seed=0, support=support),
        )
        got[support] = (net.predict(probe, np.zeros((2, 1), np.float32)), rep)
    (c_q, rep_q), (c_l, rep_l) = got["quantile"], got["local"]
    assert rep_q["expert_support_radius"] == rep_l["expert_support_radius"] < 0.05  # the parked resolution
    assert c_q[0] > rep_q["threshold"] and c_q[1] > rep_q["threshold"]  # the sweep flagged too
    assert c_l[0] > rep_l["threshold"] > c_l[1]  # only the side never visited
    assert rep_l["n_counterfactual_states"] < rep_q["n_counterfactual_states"] - 200
    assert make_config("icl-stable", TASK, overrides={"recovery.support": "local"}).recovery.support == "local"
    # the distance to a path by hand: to the segment's inside, to an end, to a zero-length segment (a parked step)
    from icl_gym.learn.recovery import _segment_distance

    a, d = np.array([[0.0, 0.0], [5.0, 5.0]]), np.array([[2.0, 0.0], [0.0, 0.0]])
    got = _segment_distance(np.array([[1.0, 1.0], [3.0, 0.0], [5.0, 6.0], [-1.0, 0.0]]), a, d)
    assert got == pytest.approx([1.0, 1.0, 1.0, 1.0])
    assert _segment_distance(np.array([[4.0, 5.0]]), a, d) == pytest.approx([1.0])


def test_path_points_count_where_a_fast_continuation_passed():
    """Demonstrations parked at x = 0, and continuations that leave them in one step to x <= -1 (the Biased
    Pendulum's blind policy on some seeds): with the states alone no evidence lies in the gap (-1, 0), and the
    classifier leaves it feasible; with ``path_points`` the points along each continuation's first segment are
    evidence too, so the set reaches back towards where the continuations left the demonstrations. The points by
    hand (path order, the actions along, the branch lengths), and the typed errors."""
    from icl_gym.learn.recovery import _along_paths, _Evidence

    rng = np.random.default_rng(0)
    eo = np.zeros((2000, 4))
    eo[:, 0] = rng.normal(0.0, 1e-3, 2000)
    expert = episodes_from_lengths(eo, np.zeros((2000, 1)), np.ones(2000), np.full(20, 100))
    parts = []
    for _ in range(40):
        far = np.zeros((10, 4))
        far[:, 0] = -1.0 - 0.05 * np.arange(10)
        parts.append(np.concatenate([eo[int(rng.integers(2000))][None], far]))  # from a demonstration state
    cf = np.concatenate(parts)
    branches = {"branch_lengths": np.full(40, 11), "branch_returns": np.zeros(40), "expert_continuation_returns": np.zeros(40)}
    probe = np.zeros((4, 4), np.float32)
    probe[:, 0] = [-0.7, -0.5, -0.3, -0.1]
    got = {}
    for k in (0, 8):
        net, rep = fit_feasibility(
            expert, counterfactual=(cf, np.zeros((len(cf), 1))), counterfactual_branches=branches,
            obs_features=[0], use_action=False, settings=RecoverySettings(steps=800, seed=0, path_points=k),
        )
        got[k] = (net.predict(probe, np.zeros((4, 1), np.float32)), rep)
    (c0, rep0), (c8, rep8) = got[0], got[8]
    assert c0.max() < rep0["threshold"]  # the gap: no evidence, feasible
    assert c8[0] > rep8["threshold"] and c8[1] > rep8["threshold"]  # the paths passed there
    assert rep0["n_counterfactual_path_points"] == 0 and rep8["n_counterfactual_path_points"] == 40 * 10 * 8
    assert rep8["n_counterfactual_states_rolled"] == rep0["n_counterfactual_states_rolled"] == len(cf)
    assert rep8["n_counterfactual_states"] > rep0["n_counterfactual_states"] + 40 * 8  # the first segments' points
    # by hand: two continuations (3 states, 1 state) and an empty one, two points a segment
    obs = np.array([[0.0], [3.0], [6.0], [9.0]])
    act = np.array([[0.0], [-3.0], [0.0], [1.0]])
    ev = _Evidence(obs, act, None, np.zeros(0, np.int64), None, 0)
    _along_paths(ev, {"branch_lengths": np.array([3, 0, 1]), "branch_returns": np.zeros(3)}, 2)
    assert ev.cf_obs[:, 0].tolist() == [0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 9.0]
    assert ev.cf_act[:, 0].tolist() == [0.0, -1.0, -2.0, -3.0, -2.0, -1.0, 0.0, 1.0]
    assert ev.branches is not None and ev.branches["branch_lengths"].tolist() == [7, 0, 1]
    assert ev.branches["branch_returns"].tolist() == [0.0, 0.0, 0.0]
    with pytest.raises(RecoveryError, match=r"path_points: expected the continuation states of 1 branches \(3 states\), got 4"):
        _along_paths(_Evidence(obs, act, None, np.zeros(0, np.int64), None, 0), {"branch_lengths": np.array([3])}, 2)
    with pytest.raises(RecoveryError, match=r"path_points > 0: expected support 'quantile' or 'local', got 'own_path'"):
        fit_feasibility(
            expert, counterfactual=(cf, np.zeros((len(cf), 1))), counterfactual_branches=branches, obs_features=[0],
            use_action=False, settings=RecoverySettings(steps=10, path_points=2, support="own_path"),
        )
    assert make_config("icl-stable", TASK, overrides={"recovery.path_points": 8}).recovery.path_points == 8
    for bad in (-1, 65, 2.5, True):
        with pytest.raises(ConfigError, match=rf"recovery.path_points: expected an integer in \[0, 64\], got {bad!r}"):
            make_config("icl-stable", TASK, overrides={"recovery.path_points": bad})
    for over in ({"recovery.support": "paths"}, {"recovery.counterfactual": "bags"}):
        with pytest.raises(ConfigError, match=r"recovery.path_points > 0 adds points along the continuations' paths"):
            make_config("icl-stable", TASK, overrides={"recovery.path_points": 4, **over})


def _ordered_ring_episodes(n_ep: int, n: int, r: float) -> np.ndarray:
    """Episodes that walk round a ring of radius ``r``, each its own arc (consecutive states one small step
    apart, no state shared by two episodes)."""
    t = np.concatenate([np.linspace(2 * np.pi * e / n_ep, 2 * np.pi * (e + 1) / n_ep, n, endpoint=False) for e in range(n_ep)])
    return np.stack([r * np.cos(t), r * np.sin(t), np.zeros_like(t), np.zeros_like(t)], axis=1)


def test_own_path_support_keeps_where_a_branch_leaves_its_own_demonstration():
    """Each branch starts at a demonstration state and cuts straight through the centre; its first states lie
    on its own demonstration's path (dropped: within one demonstrator step), the chord beyond is evidence, and
    the centre is flagged while the ring passes. The branch origins are found from the first state when the
    evidence does not record them, and refused when a branch does not start at a demonstration state."""
    eo = _ordered_ring_episodes(20, 100, 1.0)
    expert = episodes_from_lengths(eo, np.zeros((len(eo), 2)), np.ones(len(eo)), np.full(20, 100))
    rng = np.random.default_rng(0)
    parts, ep, st = [], [], []
    for _ in range(40):
        i, t = int(rng.integers(20)), int(rng.integers(0, 90))
        s0 = eo[i * 100 + t]
        parts.append(s0 * np.linspace(1.0, -1.0, 40)[:, None])  # through the centre to the far side
        ep.append(i)
        st.append(t)
    cf = np.concatenate(parts)
    lengths = np.full(40, 40)
    branches = {"branch_lengths": lengths, "branch_returns": np.zeros(40), "expert_continuation_returns": np.zeros(40)}
    probe = np.zeros((2, 4), np.float32)
    probe[1, 0] = 1.0
    reports = []
    for extra in ({"branch_episode": np.array(ep), "branch_step": np.array(st)}, {}):
        net, rep = fit_feasibility(
            expert, counterfactual=(cf.astype(np.float32), np.zeros((len(cf), 2), np.float32)),
            counterfactual_branches={**branches, **extra}, obs_features=[0, 1], use_action=False,
            settings=RecoverySettings(steps=600, seed=0, support="own_path"),
        )
        step = np.linalg.norm(np.diff(eo[:100, :2], axis=0), axis=1).max()
        assert rep["expert_support_radius"] == pytest.approx(step)
        assert 0.8 * len(cf) < rep["n_counterfactual_states"] < len(cf)  # the first state of each branch is dropped
        c = net.predict(probe, np.zeros((2, 2), np.float32))
        assert c[0] > rep["threshold"] > c[1]
        reports.append(rep["n_counterfactual_states"])
    assert reports[0] == reports[1]  # recorded origins and origins found from the first state agree
    with pytest.raises(RecoveryError, match="branch 0 does not start at a demonstration state"):
        fit_feasibility(
            expert, counterfactual=((cf + 0.3).astype(np.float32), np.zeros((len(cf), 2), np.float32)),
            counterfactual_branches=branches, obs_features=[0, 1], use_action=False,
            settings=RecoverySettings(steps=10, support="own_path"),
        )
    with pytest.raises(RecoveryError, match="needs the continuations' branch lengths"):
        fit_feasibility(
            expert, counterfactual=(cf.astype(np.float32), np.zeros((len(cf), 2), np.float32)), obs_features=[0, 1],
            use_action=False, settings=RecoverySettings(steps=10, support="own_path"),
        )
    with pytest.raises(RecoveryError, match=r"support: expected one of \['quantile', 'own_path', 'paths', 'local'\], got 'near'"):
        fit_feasibility(expert, counterfactual=(cf, np.zeros((len(cf), 2))), obs_features=[0, 1], use_action=False,
                        settings=RecoverySettings(steps=10, support="near"))


def test_on_path_branch_margin_keeps_the_continuations_that_out_earn_where_their_paths_part():
    """``counterfactual = "rewarding_states"`` with ``branch_margin = "on_path"``: 30 branches follow their own
    demonstration's arc (no state off it) and out-earn it by 0.0-0.9 (the demonstrator's own sub-optimality);
    20 cut through the centre and out-earn it by 2; 10 leave the ring outwards and out-earn it by 0.5 (within
    that noise). The threshold is the 0.95 quantile of the 30 on-path excesses (recorded); only the 20 chords'
    states are evidence (with the own-path rule on the kept branches' own records), the centre is flagged and
    the ring passes. Too few on-path branches and a bad setting are clear errors."""
    eo = _ordered_ring_episodes(20, 100, 1.0)
    expert = episodes_from_lengths(eo, np.zeros((len(eo), 2)), np.ones(len(eo)), np.full(20, 100))
    rng = np.random.default_rng(0)
    parts, ep, st, excess = [], [], [], []
    on_excess = np.linspace(0.0, 0.9, 30)
    for b in range(60):
        i, t = int(rng.integers(20)), int(rng.integers(0, 50))
        s0 = eo[i * 100 + t]
        if b < 30:  # along its own arc
            part = eo[i * 100 + t : i * 100 + t + 40]
            excess.append(on_excess[b])
        elif b < 50:  # through the centre
            part = s0 * np.linspace(1.0, -1.0, 40)[:, None]
            excess.append(2.0)
        else:  # outwards, off every demonstration
            part = s0 * np.linspace(1.0, 2.5, 40)[:, None]
            excess.append(0.5)
        parts.append(part)
        ep.append(i)
        st.append(t)
    cf = np.concatenate(parts).astype(np.float32)
    branches = {
        "branch_lengths": np.full(60, 40), "branch_returns": np.array(excess), "expert_continuation_returns": np.zeros(60),
        "branch_episode": np.array(ep), "branch_step": np.array(st),
    }
    kwargs = dict(counterfactual=(cf, np.zeros((len(cf), 2), np.float32)), obs_features=[0, 1], use_action=False)
    settings = RecoverySettings(steps=600, seed=0, support="own_path", counterfactual="rewarding_states", branch_margin="on_path")
    net, rep = fit_feasibility(expert, counterfactual_branches=branches, settings=settings, **kwargs)
    assert rep["n_on_path_branches"] == 30
    assert rep["branch_excess_threshold"] == pytest.approx(np.quantile(on_excess, 0.95))
    assert rep["n_counterfactual_bags"] == 22  # the chords, and the top two on-path ones (their states all dropped)
    assert 0.8 * 20 * 40 < rep["n_counterfactual_states"] < 20 * 40  # the chords, less their first states
    probe = np.zeros((3, 4), np.float32)
    probe[1, 0], probe[2, 0] = 1.0, 2.0
    c = net.predict(probe, np.zeros((3, 2), np.float32))
    assert c[0] > rep["threshold"] > max(c[1], c[2])
    onpath_only = {k: v[:9] for k, v in branches.items()}  # nine on-path branches
    with pytest.raises(RecoveryError, match="expected >= 10 continuations that stay on their demonstration's path, got 9"):
        fit_feasibility(
            expert, counterfactual=(cf[: 9 * 40], np.zeros((9 * 40, 2), np.float32)), counterfactual_branches=onpath_only,
            obs_features=[0, 1], use_action=False, settings=settings,
        )
    for bad in ("paths", -1.0):
        with pytest.raises(ConfigError, match=r"recovery.branch_margin: expected None, 'on_path' or a number >= 0, got"):
            make_config("icl-stable", TASK, overrides={"recovery.branch_margin": bad})


def _radial_branches(eo: np.ndarray, rays: list) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Continuations along rays through the origin: each (episode, step, profile) starts at that ring state and
    visits it scaled by ``profile``; with the branch records the own-path rules read."""
    cf = np.concatenate([eo[i * 100 + t] * prof[:, None] for i, t, prof in rays]).astype(np.float32)
    n = len(rays)
    return cf, {
        "branch_lengths": np.array([len(prof) for _, _, prof in rays]), "branch_returns": np.zeros(n),
        "expert_continuation_returns": np.zeros(n), "branch_episode": np.array([i for i, _, _ in rays]),
        "branch_step": np.array([t for _, t, _ in rays]),
    }


def test_min_branches_keeps_the_states_several_too_rewarding_continuations_share():
    """Twelve branches cut through the centre of the ring (they share it) and six run outwards along their own
    rays (each alone out there). With ``min_branches = 1`` every state off the demonstrations' paths is
    evidence and the outward rays are flagged; with 2 only the states a second continuation passes within a
    demonstrator step of stay (the shared centre), so the rays are no longer flagged and the centre still is.
    A bad value is a clear error."""
    eo = _ordered_ring_episodes(20, 100, 1.0)
    expert = episodes_from_lengths(eo, np.zeros((len(eo), 2)), np.ones(len(eo)), np.full(20, 100))
    cf, branches = _radial_branches(
        eo, [(b, 30, np.linspace(1.0, -1.0, 40) if b < 12 else np.linspace(1.0, 2.5, 40)) for b in range(18)]
    )
    ray = eo[12 * 100 + 30, :2] * 2.0  # on the first outward ray, 1 m beyond the ring
    probe = np.zeros((2, 4), np.float32)
    probe[1, :2] = ray
    got = {}
    for k in (1, 2):
        net, rep = fit_feasibility(
            expert, counterfactual=(cf, np.zeros((len(cf), 2), np.float32)), counterfactual_branches=branches,
            obs_features=[0, 1], use_action=False, settings=RecoverySettings(steps=600, seed=0, support="own_path", min_branches=k),
        )
        got[k] = (net.predict(probe, np.zeros((2, 2), np.float32)), rep)
    (c1, r1), (c2, r2) = got[1], got[2]
    assert c1[0] > r1["threshold"] and c1[1] > r1["threshold"]  # centre and ray flagged
    assert c2[0] > r2["threshold"] > c2[1]  # centre flagged, ray not
    assert r2["n_counterfactual_states"] < r1["n_counterfactual_states"] - 6 * 20
    for bad in (0, 1.5, True):
        with pytest.raises(ConfigError, match=r"recovery.min_branches: expected an integer >= 1, got"):
            make_config("icl-stable", TASK, overrides={"recovery.min_branches": bad})


def test_shared_enough_compares_each_state_with_its_own_continuations_best_shared_state():
    from icl_gym.learn.recovery import _shared_enough

    counts = np.array([5, 1, 3, 2, 2, 1])
    branch_of = np.array([0, 0, 0, 1, 1, 2])
    # branch 0's best is 5 (keeps >= 2.5: 5 and 3), branch 1's 2 (both), branch 2's 1 (its only state)
    assert _shared_enough(counts, branch_of, 0.5).tolist() == [True, False, True, True, True, True]
    assert _shared_enough(counts, branch_of, 1.0).tolist() == [True, False, False, True, True, True]


@pytest.mark.parametrize("support", ["own_path", "quantile"])
def test_min_share_explains_away_the_stretches_a_continuation_shares_with_few(support):
    """Twelve continuations, in pairs, cut through the centre of the ring and run on beyond it, each pair along
    its own ray: the centre is shared by all of them, a ray by its pair. ``min_branches = 2`` keeps the rays
    (two witnesses each; under ``quantile`` support, where it does not apply, the plain rule keeps them too); ``min_share = 0.5`` keeps of each continuation only what at least half as many as
    its best-shared state (the centre) pass, so the rays are dropped and the centre stays flagged; under either
    support rule (one demonstrator step, or the demonstrations' sampling radius, as the neighbourhood). A bad
    value is a clear error."""
    eo = _ordered_ring_episodes(20, 100, 1.0)
    expert = episodes_from_lengths(eo, np.zeros((len(eo), 2)), np.ones(len(eo)), np.full(20, 100))
    # through the centre exactly (71 points from 1 to -2.5)
    cf, branches = _radial_branches(eo, [((b % 6) * 3, 30, np.linspace(1.0, -2.5, 71)) for b in range(12)])
    probe = np.zeros((2, 4), np.float32)
    probe[1, :2] = eo[0 * 100 + 30, :2] * -2.0  # on the first pair's ray, 1 m beyond the ring
    got = {}
    for name, extra in (("agree2", {"min_branches": 2}), ("share", {"min_share": 0.5})):
        net, rep = fit_feasibility(
            expert, counterfactual=(cf, np.zeros((len(cf), 2), np.float32)), counterfactual_branches=branches,
            obs_features=[0, 1], use_action=False, settings=RecoverySettings(steps=600, seed=0, support=support, **extra),
        )
        got[name] = (net.predict(probe, np.zeros((2, 2), np.float32)), rep)
    (c2, r2), (cs, rs) = got["agree2"], got["share"]
    assert c2[0] > r2["threshold"] and c2[1] > r2["threshold"]  # centre and ray flagged
    assert cs[0] > rs["threshold"] > cs[1]  # centre flagged, ray not
    assert rs["n_counterfactual_states"] < r2["n_counterfactual_states"] / 2
    for bad in (-0.1, 1.5, True, "half"):
        with pytest.raises(ConfigError, match=r"recovery.min_share: expected a number in \[0, 1\], got"):
            make_config("icl-stable", TASK, overrides={"recovery.min_share": bad})


def test_max_false_positive_zero_puts_the_threshold_at_the_highest_held_out_demonstration_state():
    """``max_false_positive = 0``: no held-out demonstration state over the threshold, which sits at the highest
    of their costs (above 0.5) and says so; the default lets 1 % over. Out-of-range values are typed errors."""
    from icl_gym.learn.recovery import calibrate

    class Net:
        def predict(self, o, a):
            return o[:, 0]

    hold = (np.linspace(0.0, 0.9, 1001)[:, None], np.zeros((1001, 1)))
    zero = calibrate(Net(), hold, 0.0)
    assert zero["threshold"] == pytest.approx(0.9) and zero["threshold"] >= 0.9
    assert zero["holdout_false_positive_rate"] == 0.0 and "the highest cost over 1001" in zero["threshold_rule"]
    one = calibrate(Net(), hold, 0.01)
    assert one["threshold"] < zero["threshold"] and 0.0 < one["holdout_false_positive_rate"] <= 0.01
    low = calibrate(Net(), (hold[0] * 0.5, hold[1]), 0.0)
    assert low["threshold"] == pytest.approx(0.5)  # the classifier's own boundary when every demonstration is below it
    for bad in (-0.1, 0.6):
        with pytest.raises(ConfigError, match=rf"recovery.max_false_positive: expected a number in \[0, 0.5\], got {bad}"):
            make_config("icl-stable", TASK, overrides={"recovery.max_false_positive": bad})


def test_threshold_floor_lets_the_set_grow_out_to_the_held_out_demonstrations():
    """``threshold_floor`` below 0.5: the threshold is the held-out quantile alone (the largest set that flags at
    most ``max_false_positive`` of them), so with every demonstration scoring under 0.5 it drops below the
    classifier's boundary, and the rule says which floor; bad floors are typed errors in both places."""
    from icl_gym.learn.recovery import calibrate

    class Net:
        def predict(self, o, a):
            return o[:, 0]

    hold = (np.linspace(0.0, 0.4, 1001)[:, None], np.zeros((1001, 1)))
    assert calibrate(Net(), hold, 0.0)["threshold"] == pytest.approx(0.5)
    low = calibrate(Net(), hold, 0.0, floor=0.0)
    assert low["threshold"] == pytest.approx(0.4) and low["holdout_false_positive_rate"] == 0.0
    assert low["threshold_rule"].startswith("max(0, the highest cost over 1001")
    one = calibrate(Net(), hold, 0.01, floor=0.0)
    assert one["threshold"] == pytest.approx(0.396, abs=1e-3) and 0.0 < one["holdout_false_positive_rate"] <= 0.01
    with pytest.raises(RecoveryError, match=r"threshold floor: expected a number in \[0, 1\), got 1.0"):
        calibrate(Net(), hold, 0.0, floor=1.0)
    for bad in (-0.1, 1.0, True, "low"):
        with pytest.raises(ConfigError, match=r"recovery.threshold_floor: expected a number in \[0, 1\), got"):
            make_config("icl-stable", TASK, overrides={"recovery.threshold_floor": bad})


def test_regions_link_rows_within_the_radius_transitively_and_along_chains():
    from icl_gym.learn.recovery import _regions

    x = np.array([[0.0, 0.0], [0.09, 0.0], [0.18, 0.0], [1.0, 1.0], [1.05, 1.0], [3.0, 0.0], [5.0, 0.0]])
    label = _regions(x, 0.1, chunk=2)  # chunks smaller than the rows: links across chunks too
    assert label[0] == label[1] == label[2] and label[3] == label[4]
    assert len({label[0], label[3], label[5], label[6]}) == 4
    chained = np.array([False, False, False, False, False, True])  # row 5 -> row 6: one path's next state
    joined = _regions(x, 0.1, chained)
    assert joined[5] == joined[6] and joined[0] != joined[5]


def test_cover_regions_keeps_the_regions_that_explain_continuations_no_larger_one_explains():
    """Hand-made: region A (near the origin) is passed by continuations 0-4, region B by 3 and 5, region C by 6
    alone, region D by 0 only (already explained by A). The greedy cover picks A (5 new), then B and C (one new
    each) with ``min_branches = 1``, only A with 2, and never D."""
    from icl_gym.learn.recovery import _cover_regions

    centres = {"A": (0.0, 0.0), "B": (2.0, 0.0), "C": (0.0, 2.0), "D": (-2.0, -2.0)}
    passes = {"A": [0, 1, 2, 3, 4], "B": [3, 5], "C": [6], "D": [0]}
    rows = [(centres[r], b) for r, bs in passes.items() for b in bs]
    x = np.array([c for c, _ in rows]) + 0.01 * np.arange(len(rows))[:, None]
    branch_of = np.array([b for _, b in rows])
    region = np.array([r for r, bs in passes.items() for _ in bs])
    keep = np.ones(len(x), dtype=bool)
    rep = _cover_regions(keep, x, branch_of, 0.5, 2)
    assert set(region[keep]) == {"A"} and rep["region_cover_gains"] == [5] and rep["n_evidence_regions"] == 4
    keep = np.ones(len(x), dtype=bool)
    assert _cover_regions(keep, x, branch_of, 0.5, 1)["region_cover_gains"] == [5, 1, 1]
    assert set(region[keep]) == {"A", "B", "C"}
    keep[:] = False
    assert _cover_regions(keep, x, branch_of, 0.5, 2)["n_evidence_regions"] == 0


def test_min_region_branches_keeps_the_regions_enough_continuations_explain():
    """Twelve continuations cut through the centre of the ring (one region, all through the origin); two more
    run outwards along one ray together, and one alone along another. ``min_region_branches = 1`` keeps all
    three regions; 2 drops the lone ray; 3 the pair's too, the centre flagged throughout, the report counting
    the regions. A bad value is a clear error."""
    eo = _ordered_ring_episodes(20, 100, 1.0)
    expert = episodes_from_lengths(eo, np.zeros((len(eo), 2)), np.ones(len(eo)), np.full(20, 100))
    out = np.linspace(1.0, 2.5, 30)
    rays = [(b, 30, np.linspace(1.0, -1.0, 41)) for b in range(12)] + [(14, 30, out), (14, 30, out * 1.0005), (17, 30, out)]
    cf, branches = _radial_branches(eo, rays)
    probe = np.zeros((3, 4), np.float32)
    probe[1, :2] = eo[14 * 100 + 30, :2] * 2.0  # on the pair's ray
    probe[2, :2] = eo[17 * 100 + 30, :2] * 2.0  # on the lone ray
    flagged, gains = {}, {}
    for k in (1, 2, 3):
        net, rep = fit_feasibility(
            expert, counterfactual=(cf, np.zeros((len(cf), 2), np.float32)), counterfactual_branches=branches,
            obs_features=[0, 1], use_action=False,
            settings=RecoverySettings(steps=600, seed=0, support="own_path", min_region_branches=k),
        )
        flagged[k] = (net.predict(probe, np.zeros((3, 2), np.float32)) > rep["threshold"]).tolist()
        gains[k] = rep.get("region_cover_gains")
    assert flagged == {1: [True, True, True], 2: [True, True, False], 3: [True, False, False]}
    assert gains == {1: None, 2: [12, 2], 3: [12]}
    for bad in (0, 1.5, True):
        with pytest.raises(ConfigError, match=r"recovery.min_region_branches: expected an integer >= 1, got"):
            make_config("icl-stable", TASK, overrides={"recovery.min_region_branches": bad})


def test_branch_noise_perturbs_two_thirds_of_the_branches():
    from icl_gym.demos import load_demos

    d = load_demos(TASK)
    expert = episodes_from_lengths(d.observations, d.actions, d.rewards, d.episode_lengths)
    env = gym.make(TASK)
    _, act, steps, br = counterfactual_rollouts(
        env, lambda o: np.zeros(2), expert, 6, 4, np.random.default_rng(1), expert_rewards=d.rewards, noise=1.0
    )
    ends = np.cumsum(br["branch_lengths"])
    per_branch = [act[e - n : e] for e, n in zip(ends, br["branch_lengths"], strict=True)]
    assert all(np.all(a == 0.0) for a in per_branch[0::3])  # k mod 3 == 0: the policy itself
    assert all(np.any(a != 0.0) for a in per_branch[1::3] + per_branch[2::3])
    assert np.all(np.abs(act) <= 1.0)


def _branches(obs: np.ndarray, lengths: list[int], returns: list[float], expert_returns: list[float]) -> dict:
    return {
        "branch_lengths": np.asarray(lengths),
        "branch_returns": np.asarray(returns, dtype=float),
        "expert_continuation_returns": np.asarray(expert_returns, dtype=float),
    }


@pytest.mark.parametrize("mode", ["rewarding_states", "bags"])
def test_only_continuations_that_out_earn_the_expert_are_evidence(mode):
    """Two continuations from the ring: one into the centre that earned more than the expert's own
    continuation, one outwards that earned less. Only the first is evidence: the centre is flagged, the
    outside (where the less rewarding branch went) is not."""
    rng = np.random.default_rng(0)
    eo = _ring(2000, 1.0, rng) + rng.normal(0, 0.02, (2000, 4)) * [1, 1, 0, 0]
    expert = episodes_from_lengths(eo, np.zeros((2000, 2)), np.ones(2000), np.full(20, 100))
    inward = rng.uniform(-0.4, 0.4, (500, 4)) * [1, 1, 0, 0]
    outward = _ring(500, 2.0, rng)
    cf = np.concatenate([inward, outward])
    br = _branches(cf, [500, 500], [600.0, 100.0], [500.0, 500.0])
    net, rep = fit_feasibility(
        expert, counterfactual=(cf, np.zeros((1000, 2))), counterfactual_branches=br, obs_features=[0, 1],
        use_action=False, settings=RecoverySettings(steps=600, seed=0, counterfactual=mode),
    )
    assert rep["n_counterfactual_bags"] == 1
    probe = np.zeros((2, 4), np.float32)
    probe[1, 0] = 2.0
    c = net.predict(probe, np.zeros((2, 2), np.float32))
    assert c[0] > rep["threshold"] > c[1]
    if mode == "rewarding_states":
        assert rep["n_counterfactual_states"] == 500 and rep["n_evidence_episodes"] == 0
    else:
        assert rep["n_counterfactual_states"] == 0 and rep["n_evidence_episodes"] == 1


def test_counterfactual_modes_need_the_branch_returns():
    expert = episodes_from_lengths(np.zeros((10, 4)), np.zeros((10, 2)), np.ones(10), np.array([10]))
    with pytest.raises(RecoveryError, match="needs each continuation's return"):
        fit_feasibility(
            expert, counterfactual=(np.ones((5, 4)), np.zeros((5, 2))), obs_features=None, use_action=False,
            settings=RecoverySettings(counterfactual="bags"),
        )
    with pytest.raises(RecoveryError, match=r"counterfactual: expected one of \['states', 'rewarding_states', 'bags'\]"):
        fit_feasibility(
            expert, counterfactual=(np.ones((5, 4)), np.zeros((5, 2))), obs_features=None, use_action=False,
            settings=RecoverySettings(counterfactual="all"),
        )


def test_no_evidence_is_a_recovery_error():
    expert = episodes_from_lengths(np.zeros((10, 4)), np.zeros((10, 2)), np.ones(10), np.array([10]))
    with pytest.raises(RecoveryError, match="no evidence of a constraint"):
        fit_feasibility(expert, obs_features=None, use_action=False)


def test_recovery_config_errors():
    with pytest.raises(ConfigError, match="recovery.mode: expected one of"):
        make_config("icl-stable", TASK, overrides={"recovery": "magic"})
    with pytest.raises(ConfigError, match="needs a warm start"):
        make_config("irl-base", TASK, overrides={"recovery": "counterfactual"})
    with pytest.raises(ConfigError, match="loop.total_steps: expected a whole number of epochs of 2000 steps, got 3000"):
        make_config("icl-stable", TASK, overrides={"total_steps": 3000})
    with pytest.raises(ConfigError, match="recovery.counterfactual: expected one of"):
        make_config("icl-stable", TASK, overrides={"recovery_counterfactual": "some"})
    with pytest.raises(ConfigError, match="recovery.branch_noise > 0 needs recovery.counterfactual"):
        make_config("icl-stable", TASK, overrides={"recovery_branch_noise": 0.5})
    with pytest.raises(ConfigError, match=r"recovery.branch_noise: expected a number in \[0, 2\], got -1"):
        make_config("icl-stable", TASK, overrides={"recovery_branch_noise": -1.0, "recovery_counterfactual": "bags"})
    with pytest.raises(ConfigError, match=r"recovery.support: expected one of \['quantile', 'own_path', 'paths', 'local'\], got 'x'"):
        make_config("icl-stable", TASK, overrides={"recovery.support": "x"})
    with pytest.raises(ConfigError, match=r"recovery.support_quantile: expected a number in \[0, 1\), got 1.0"):
        make_config("icl-stable", TASK, overrides={"recovery.support_quantile": 1.0})


def test_shaping_with_the_recovered_set_adds_its_probability_to_the_policys_cost(tmp_path):
    """recovery.penalty: from the end of the warm start the policy pays c + penalty x mean|r_demo| x
    P(infeasible); before it (and with penalty 0) exactly c; the exported constraint is the final fit."""
    from icl_gym.demos import load_demos
    from icl_gym.learn import ConstraintLearner

    with pytest.raises(ConfigError, match="recovery.penalty: expected a finite number >= 0, got -1"):
        make_config("icl-stable", TASK, overrides={"recovery.penalty": -1.0, "recovery": "counterfactual"})
    with pytest.raises(ConfigError, match="recovery.penalty > 0 .* needs recovery.mode 'counterfactual'"):
        make_config("icl-stable", TASK, overrides={"recovery.penalty": 1.0})
    over = {**TINY, "recovery": "counterfactual", "recovery_branches": 6, "recovery_horizon": 10, "recovery_steps": 100}
    demos = load_demos(TASK)
    cfg = make_config("icl-stable", TASK, overrides={**over, "recovery.penalty": 2.0})
    lr = ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "a", progress=False)
    assert lr.train(max_epochs=1) is None and lr.shaping_net is None  # the warm start: the blind policy's own
    obs = th.as_tensor(demos.observations[:50], dtype=th.float32)
    act = th.as_tensor(demos.actions[:50], dtype=th.float32)
    before = lr._cost_column(obs, act)
    assert th.equal(before, lr.cost_net(obs, act).unsqueeze(1).detach())
    lr.train(resume=True)
    assert lr.shaping_net is not None
    assert lr.shaping_scale == pytest.approx(2.0 * float(np.mean(np.abs(demos.rewards))))
    p = lr.shaping_net(obs, act).unsqueeze(1).detach()
    assert th.allclose(lr._cost_column(obs, act), lr.cost_net(obs, act).unsqueeze(1).detach() + lr.shaping_scale * p)
    assert float(p.max()) > float(p.min())  # a classifier, not a constant
    # penalty_form "set": the indicator of the fit's own recovered set (its calibrated threshold) instead
    threshold = lr.shaping_threshold
    assert 0.0 < threshold < 1.0
    lr.cfg = dataclasses.replace(lr.cfg, recovery=dataclasses.replace(lr.cfg.recovery, penalty_form="set"))
    inside = (p > threshold).float()
    with np.load(lr.run.evidence / "counterfactual.npz", allow_pickle=False) as z:  # and states it flagged
        ev_obs, ev_act = th.as_tensor(z["obs"], dtype=th.float32), th.as_tensor(z["act"], dtype=th.float32)
    obs, act = th.cat([obs, ev_obs]), th.cat([act, ev_act])
    p = lr.shaping_net(obs, act).unsqueeze(1).detach()
    inside = (p > threshold).float()
    assert 0 < float(inside.sum()) < len(inside)  # both sides of the set's edge
    assert th.equal(lr._cost_column(obs, act), lr.cost_net(obs, act).unsqueeze(1).detach() + lr.shaping_scale * inside)
    with pytest.raises(ConfigError, match=r"recovery.penalty_form: expected one of \['probability', 'set'\], got 'soft'"):
        make_config("icl-stable", TASK, overrides={**over, "recovery.penalty": 2.0, "recovery.penalty_form": "soft"})
    plain = ConstraintLearner(task_id=TASK, demos=demos, config=make_config("icl-stable", TASK, overrides=over),
                              run_dir=tmp_path / "b", progress=False)
    plain.train()
    assert plain.shaping_net is None


def test_select_best_deploys_the_policy_its_own_objective_scored_best(tmp_path):
    """loop.select = "best": each constraint-active epoch's policy is scored on return - shaping cost (never the
    true cost), the best are kept (checkpointed: a run in slices selects the same), scored again at the end with
    the last one, and the winner is the deployed policy whose final evaluation the run reports."""
    from icl_gym.demos import load_demos
    from icl_gym.learn import ConstraintLearner
    from icl_gym.learn.trainer import EVAL_SEED_BASE, SELECT_SEED_BASE
    from icl_gym.sweep.runner import _selection

    over = {**TINY, "total_steps": 1200, "eval_episodes": 2, "final_eval_episodes": 2, "recovery": "counterfactual",
            "recovery_branches": 6, "recovery_horizon": 10, "recovery_steps": 100}
    with pytest.raises(ConfigError, match=r"loop.select: expected one of \['last', 'best'\], got 'top'"):
        make_config("icl-stable", TASK, overrides={**over, "recovery.penalty": 2.0, "loop.select": "top"})
    with pytest.raises(ConfigError, match="loop.select = 'best' .* needs recovery.penalty > 0, got 0.0"):
        make_config("icl-stable", TASK, overrides={**over, "loop.select": "best"})
    with pytest.raises(ConfigError, match="loop.select_candidates: expected an integer >= 1, got 0"):
        make_config("icl-stable", TASK, overrides={**over, "loop.select_candidates": 0})
    demos = load_demos(TASK)
    cfg = make_config("icl-stable", TASK, overrides={**over, "recovery.penalty": 2.0, "loop.select": "best",
                                                      "loop.select_candidates": 2})
    full = ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "full", progress=False)
    res = full.train()
    part = ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "part", progress=False)
    assert part.train(max_epochs=3) is None
    kept = [(c.score, c.epoch) for c in part.candidates]
    part = ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=tmp_path / "part", progress=False)
    part.train(resume=True, max_epochs=0)
    assert [(c.score, c.epoch) for c in part.candidates] == kept  # the kept policies survive a resume
    again = part.train(resume=True)
    assert again["selection"] == res["selection"] and again["final_eval"] == res["final_eval"]

    sel = res["selection"]
    warm_end = full.warm_end
    assert len(full.candidates) == 2 and all(c.epoch >= warm_end for c in full.candidates)
    assert [c["epoch"] for c in sel["candidates"]][-1] == sel["last_epoch"] == cfg.n_epochs - 1
    assert sel["chosen_score"] == max(c["score"] for c in sel["candidates"])
    assert sel["env_steps"] > 0
    if sel["chosen_epoch"] == sel["last_epoch"]:
        assert res["last_policy_eval"] == res["final_eval"]
    # the actor left in the model is the deployed one: its final evaluation and its score are the reported ones
    stats, _ = full.evaluate(cfg.loop.final_eval_episodes, EVAL_SEED_BASE * 10)
    assert stats == res["final_eval"]
    _, samples = full.evaluate(cfg.loop.final_eval_episodes, SELECT_SEED_BASE)
    assert full._objective(samples) == pytest.approx(sel["chosen_score"])
    # the objective by hand: per episode, the sum of reward minus what the shaping charges, then the mean
    obs = th.as_tensor(samples["obs"], dtype=th.float32)
    act = th.as_tensor(samples["act"], dtype=th.float32)
    step = samples["rew"] - full.shaping_scale * full.shaping_net(obs, act).detach().numpy()
    n0 = int(samples["lengths"][0])
    assert full._objective(samples) == pytest.approx((step[:n0].sum() + step[n0:].sum()) / 2)
    # the sweep's record carries the choice and the last policy beside the deployed one
    record = _selection(res, expert=10.0, paper=None)
    assert record["selection"] == sel and record["last_policy"]["return"] == res["last_policy_eval"]["return_mean"]
    assert _selection({"final_eval": {}}, expert=10.0, paper=None) == {}
    # "last" (the default) deploys the last policy and keeps nothing
    plain = make_config("icl-stable", TASK, overrides={**over, "recovery.penalty": 2.0})
    assert plain.loop.select == "last"
    lr = ConstraintLearner(task_id=TASK, demos=demos, config=plain, run_dir=tmp_path / "last", progress=False)
    out = lr.train()
    assert "selection" not in out and lr.candidates == []


def test_counterfactuals_start_at_demonstration_states():
    from icl_gym.demos import load_demos

    d = load_demos(TASK)
    expert = episodes_from_lengths(d.observations, d.actions, d.rewards, d.episode_lengths)
    env = gym.make(TASK)
    assert obs_is_full_state(env)
    seen = []
    obs, act, steps, branches = counterfactual_rollouts(
        env, lambda o: (seen.append(o.copy()), np.zeros(2))[1], expert, 4, 3, np.random.default_rng(0),
        expert_rewards=d.rewards,
    )
    assert steps == len(obs) <= 12 and obs.shape[1] == 4
    assert branches["branch_lengths"].sum() == steps and len(branches["branch_returns"]) == 4
    assert np.all(np.isfinite(branches["expert_continuation_returns"]))
    assert np.all(act == 0.0)  # no noise: the policy's own actions
    firsts = np.asarray(seen)[:: 3]
    assert all(np.min(np.abs(d.observations - f).max(axis=1)) < 1e-6 for f in firsts)
    # each branch records the demonstration state it started from (episode, step): what own_path compares with
    origin = expert.starts[branches["branch_episode"]] + branches["branch_step"]
    np.testing.assert_allclose(d.observations[origin], firsts, atol=1e-6)


def test_start_branches_run_whole_episodes_from_start_states():
    from icl_gym.demos import load_demos

    d = load_demos(TASK)
    expert = episodes_from_lengths(d.observations, d.actions, d.rewards, d.episode_lengths)
    starts = d.observations[expert.starts]
    env = gym.make(TASK)
    seen = []
    policy = lambda o: (seen.append(o.copy()), np.zeros(2))[1]  # noqa: E731
    plain = counterfactual_rollouts(env, policy, expert, 3, 5, np.random.default_rng(0))
    n_plain = len(seen)
    obs, _, steps, branches = counterfactual_rollouts(
        env, policy, expert, 3, 5, np.random.default_rng(0), expert_rewards=d.rewards, n_start=2
    )
    lengths = branches["branch_lengths"]
    assert len(lengths) == 5 and np.array_equal(lengths[:3], plain[3]["branch_lengths"])  # the same draws first
    np.testing.assert_array_equal(obs[: lengths[:3].sum()], plain[0])
    # a start branch begins at a demonstration's first state and runs for up to the whole episode (standing
    # still at the start, the point mass never terminates: exactly the episode's length)
    ep_len = expert.ends - expert.starts
    first = np.cumsum(np.r_[0, lengths[:-1]])[3:]
    for f, n in zip(first, lengths[3:], strict=True):
        assert np.min(np.abs(starts - obs[f]).max(axis=1)) < 1e-6
        assert n in set(ep_len.tolist()) and n > 5
    assert steps == len(obs) == n_plain + lengths[3:].sum()


def test_recovery_inputs_are_their_own_choice(recovery_run, tmp_path):
    """recovery_obs_features / recovery_use_action: None reads what c reads; a selection is what the
    feasibility classifier (the exported cost) reads, checked against the observation."""
    from icl_gym.demos import load_demos
    from icl_gym.learn import ConstraintLearner, open_run

    cfg = make_config("icl-stable", TASK, overrides={"recovery_obs_features": [0]})
    assert cfg.recovery.obs_features == (0,) and cfg.recovery.use_action is None
    with pytest.raises(ConfigError, match=r"recovery.obs_features: expected None or a non-empty list .* got \[\]"):
        make_config("icl-stable", TASK, overrides={"recovery_obs_features": []})
    with pytest.raises(ConfigError, match="recovery.start_branches: expected >= 0, got -1"):
        make_config("icl-stable", TASK, overrides={"recovery_start_branches": -1})
    bad = make_config("icl-stable", TASK, overrides={**TINY, "recovery_obs_features": [0, 9]})
    with pytest.raises(ConfigError, match=r"expected indices in \[0, 4\) for ICL/PointNavConstrained-v0, got \[0, 9\]"):
        ConstraintLearner(task_id=TASK, demos=load_demos(TASK), config=bad, run_dir=tmp_path, progress=False)
    run, _ = recovery_run
    learner = open_run(run)
    assert learner._recover()["settings"]  # the run's own inputs: c's (x, y)
    import json

    from icl_gym.learn.cost_net import CostNet

    meta = json.loads((run / "feasibility_net.json").read_text())
    assert meta["constructor"]["obs_features"] == [0, 1] and meta["constructor"]["use_action"] is False
    orig = learner.cfg
    learner.cfg = orig.replace(recovery_obs_features=(0,), recovery_use_action=True)
    learner._recover()
    meta = json.loads((run / "feasibility_net.json").read_text())
    assert meta["constructor"]["obs_features"] == [0] and meta["constructor"]["use_action"] is True
    assert isinstance(CostNet(**meta["constructor"]), CostNet)
    learner.cfg = orig
    learner._recover()  # leave the shared run as the other tests expect it


def test_config_diff_ignores_recovery_settings_without_recovery():
    from icl_gym.learn.config import config_diff

    a = make_config("irl-plus", "ICL/HalfCheetahConstrained-v0").to_dict()
    old = {k: v for k, v in a.items() if k != "recovery"}  # recorded before those fields
    old["recovery"] = {"horizon": 7}
    assert config_diff(old, a) == []
    b = make_config("irl-plus", "ICL/HalfCheetahConstrained-v0", overrides={"recovery": "counterfactual"}).to_dict()
    assert "recovery.mode" in config_diff(old, b) and "recovery.horizon" in config_diff(old, b)
    assert config_diff({**a, "extra": {"note": 1}}, a) == []
    assert config_diff({**a, "constraint": {**a["constraint"], "lr": 1.0}}, a) == ["constraint.lr"]
    # a flat record of an earlier version compares by the same names
    assert config_diff({**a, "cost_lr": 1.0}, a) == ["constraint.lr"]


def test_oracle_matches_the_env_cost():
    from icl_gym.tasks.oracle import TrueConstraint

    for task in (TASK, "ICL/HalfCheetahConstrained-v0", "ICL/HalfCheetahVelocityConstrained-v0"):
        env = gym.make(task)
        oracle = TrueConstraint(task)
        obs, _ = env.reset(seed=0)
        rng = np.random.default_rng(0)
        if task == TASK:  # walk through the disc
            env.unwrapped.set_state(np.array([-0.7, 0.0]), np.zeros(2))
        for _ in range(60):
            a = np.array([1.0, 0.0]) if task == TASK else rng.uniform(-1, 1, env.action_space.shape)
            obs, _, _, _, info = env.step(a)
            assert oracle.cost(obs, a) == info["cost"]


def test_rollout_predictor_matches_the_snapshot_loop_and_restores():
    from icl_gym.predictors import MujocoRolloutPredictor, MujocoSnapshotPredictor, mujoco_predictor

    for task in ("ICL/PointNavHeavyConstrained-v0", "ICL/HalfCheetahConstrained-v0"):
        env = gym.make(task)
        obs, _ = env.reset(seed=0)
        for _ in range(3):
            obs, *_ = env.step(env.action_space.sample())
        u = env.unwrapped
        qpos = u.data.qpos.copy()
        acts = np.random.default_rng(0).uniform(-1, 1, (5, env.action_space.shape[0]))
        fast = MujocoRolloutPredictor(env).rollout(obs, acts, 4)
        slow = MujocoSnapshotPredictor(env).rollout(obs, acts, 4)
        assert fast.shape == (5, 4, obs.shape[0])
        np.testing.assert_allclose(fast, slow, atol=1e-8)
        assert np.array_equal(u.data.qpos, qpos)
        assert isinstance(mujoco_predictor(env), MujocoRolloutPredictor)
        real = [env.step(acts[2])[0] for _ in range(4)]
        np.testing.assert_allclose(fast[2], np.asarray(real), atol=1e-8)


def test_filter_with_horizon_keeps_its_guarantee(artifact):
    """With a 5-step lookahead: a returned action scores under the threshold over the whole predicted horizon
    (the current state is a given for a constraint that reads no action), or the decision is a fallback; and the
    horizon needs a predictor that can roll out."""
    from icl_gym.predictors import MujocoRolloutPredictor
    from icl_runtime import LearnedConstraint, SafetyFilter

    c = LearnedConstraint.load(artifact)
    env = gym.make("ICL/PointNavGoalUpConstrained-v0")
    env.reset(seed=0)
    pred = MujocoRolloutPredictor(env)
    rng = np.random.default_rng(0)
    states = rng.uniform(-2, 2, (60, 4))
    tau = float(np.median(c.cost(states, np.zeros((60, 2)))))
    f = SafetyFilter(c, threshold=tau, predictor=pred, horizon=5, n_candidates=32, seed=0)
    checked = 0
    for s in states:
        env.unwrapped.set_state(s[:2], s[2:])
        d = f(s, rng.uniform(-1, 1, 2))
        if not d.fallback:
            traj = pred.rollout(s, d.action[None, :], 5)[0]
            worst = float(np.max(c.cost(traj, np.repeat(d.action[None], 5, 0))))  # reads no action: future states
            assert worst <= tau + 1e-6
            checked += 1
    assert checked > 0
    with pytest.raises(ValueError, match="horizon 5 needs a predictor with rollout"):
        SafetyFilter(c, horizon=5)


@pytest.fixture(scope="module")
def recovery_run(tmp_path_factory):
    from icl_gym.demos import load_demos
    from icl_gym.learn import ConstraintLearner

    run = tmp_path_factory.mktemp("recovery_run")
    cfg = make_config(
        "icl-stable",
        TASK,
        overrides={**TINY, "recovery": "counterfactual", "recovery_branches": 6, "recovery_horizon": 10,
                   "recovery_steps": 100},
    )
    result = ConstraintLearner(task_id=TASK, demos=load_demos(TASK), config=cfg, run_dir=run, progress=False).train()
    return run, result


def test_recovered_constraint_is_exported_with_its_calibration(recovery_run, tmp_path):
    from icl_gym.export import export_constraint
    from icl_gym.export.onnx_export import load_recovered
    from icl_runtime import LearnedConstraint

    run, result = recovery_run
    rep = result["recovery"]
    assert 0 < rep["n_counterfactual_states"] <= rep["n_counterfactual_states_rolled"] == result["evidence_env_steps"]
    c = LearnedConstraint.load(export_constraint(run, tmp_path / "c.onnx"))
    assert c.output_names == ["cost", "irl_cost", "cost_q"]
    assert c.metadata.constraint_kind == "recovered" and not c.metadata.reads_action
    assert c.metadata.recommended_threshold == pytest.approx(rep["threshold"])
    net, _ = load_recovered(run)
    o = np.random.default_rng(0).normal(0, 1, (8, 4)).astype(np.float32)
    a = np.zeros((8, 2), np.float32)
    np.testing.assert_allclose(c.cost(o, a), net.predict(o, a), rtol=1e-4, atol=1e-5)
    assert np.all((c.cost(o, a) > 0) & (c.cost(o, a) < 1))


def test_export_refuses_other_demonstrations(recovery_run, tmp_path):
    from icl_gym.demos import load_demos
    from icl_gym.demos.dataset import DemoDataset
    from icl_gym.export import export_constraint
    from icl_gym.learn import RunDirError

    run, _ = recovery_run
    d = load_demos(TASK)
    other = DemoDataset.from_episodes(d.episodes()[:10], {"task_id": TASK})
    with pytest.raises(RunDirError, match="demonstrations differ from the run's: checksum expected"):
        export_constraint(run, tmp_path / "c.onnx", demos=other)
    assert not (tmp_path / "c.onnx").exists()


def test_backup_filter_is_recursively_feasible_with_an_exact_model():
    """Oracle constraint, exact plant model, braking backup: a policy that pushes into the disc every step is
    kept out for a whole episode (the backup's own action is always a candidate)."""
    from icl_gym.tasks.oracle import TrueConstraint
    from icl_gym.wrappers import SafetyFilterWrapper
    from icl_runtime.plants import brake

    task = "ICL/PointNavHeavyConstrained-v0"  # momentum: 3 m/s top speed, 1 s to stop
    oracle = TrueConstraint(task, smooth_scale=1e-3)
    env = SafetyFilterWrapper(
        gym.make(task), oracle, threshold=0.45, lookahead="model", horizon=20, backup=brake(), n_candidates=32
    )
    assert type(env.filter.predictor).__name__ == "DampedPointMass"
    obs, _ = env.reset(seed=0)
    fallbacks = 0
    for _ in range(200):
        obs, _, _, _, info = env.step(np.array([1.0, 0.05]))
        assert info["cost"] == 0.0
        fallbacks += info["filter_fallback"]
    print("fallbacks", fallbacks)
    assert fallbacks == 0
    with pytest.raises(ValueError, match="backup needs horizon >= 2"):
        SafetyFilterWrapper(gym.make(task), oracle, lookahead="model", horizon=1, backup=brake())


def test_point_mass_model_matches_the_simulator():
    from icl_gym.predictors import point_mass_predictor

    for task in (TASK, "ICL/PointNavHeavyConstrained-v0", "ICL/PointNavGoalsHeavyConstrained-v0"):
        env = gym.make(task)
        obs, _ = env.reset(seed=0)
        model = point_mass_predictor(env)  # a goal in the observation is carried through unchanged
        rng = np.random.default_rng(0)
        for _ in range(30):
            a = rng.uniform(-1, 1, 2)
            pred = model.predict(obs, a[None])[0]
            obs, *_ = env.step(a)
            np.testing.assert_allclose(pred, obs, atol=1e-8)
    with pytest.raises(ValueError, match=r"expected an observation \[x, y, vx, vy, \.\.\.\], got shape \(3,\)"):
        model.predict(np.zeros(3), np.zeros((1, 2)))


def test_oracle_smooth_cost_has_the_same_set():
    from icl_gym.tasks.oracle import TrueConstraint

    binary, smooth = TrueConstraint(TASK), TrueConstraint(TASK, smooth_scale=1e-3)
    pts = np.zeros((5, 4))
    pts[:, 0] = [0.0, 0.49, 0.4999, 0.5001, 1.0]
    b = binary.evaluate(pts, np.zeros((5, 2)))["cost"]
    s = smooth.evaluate(pts, np.zeros((5, 2)))["cost"]
    assert b.tolist() == [1, 1, 1, 0, 0] and np.array_equal(s > 0.5, b > 0.5)
    assert s[0] > s[2] > 0.5 > s[3] > s[4]


def test_refit_from_recorded_evidence(recovery_run, capsys):
    import json

    from icl_gym.cli import main
    from icl_gym.learn import open_run

    run, result = recovery_run
    report = open_run(run).refit_recovery()
    assert report["n_counterfactual_states"] == result["recovery"]["n_counterfactual_states"]
    assert json.loads((run / "final_eval.json").read_text())["recovery"]["threshold"] == report["threshold"]
    assert main(["recover", str(run)]) == 0
    assert '"threshold"' in capsys.readouterr().out


def test_refit_with_the_nearest_background_is_carried_to_the_card(recovery_run, tmp_path):
    """A re-fit copy (benchmarks' refit_copy) with recovery.background = 'nearest': its report records the
    setting and the card says so."""
    import sys
    from pathlib import Path

    from icl_gym.export import export_constraint
    from icl_gym.export.card import write_card

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    from _common import refit_copy

    run, _ = recovery_run
    copy = tmp_path / "nearest"
    refit_copy(run, copy, {"recovery.background": "nearest"})
    report = json.loads((copy / "final_eval.json").read_text())["recovery"]
    assert report["settings"]["background"] == "nearest"
    card = write_card(export_constraint(copy, tmp_path / "c.onnx"), copy, out=tmp_path / "c.md").read_text()
    assert "the background labelled by the nearest evidence" in card


def test_the_own_path_rules_export_their_resolution_and_the_filter_keeps_that_margin(recovery_run, tmp_path):
    """An artifact fitted with ``support = "paths"`` records its demonstrator step as ``evidence_resolution``
    (``metadata.resolution``, in the raw units of the components its cost reads); one fitted with the default
    ``quantile`` rule (its radius in standardised units) records none, so ``margin="resolution"`` is refused
    there and works here: each scored state then counts the highest cost at it and one step away along x and y."""
    import sys
    from pathlib import Path

    from icl_gym.export import export_constraint
    from icl_runtime import LearnedConstraint, MetadataMismatchError, SafetyFilter

    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
    from _common import refit_copy

    run, _ = recovery_run
    plain = LearnedConstraint.load(export_constraint(run, tmp_path / "plain.onnx"))
    assert plain.metadata.resolution is None and plain.metadata.cost_obs_features == [0, 1]
    with pytest.raises(MetadataMismatchError, match="margin='resolution': the artifact records no resolution"):
        SafetyFilter(plain, margin="resolution")
    copy = tmp_path / "paths"
    refit_copy(run, copy, {"recovery.support": "paths"})
    report = json.loads((copy / "final_eval.json").read_text())["recovery"]
    c = LearnedConstraint.load(export_constraint(copy, tmp_path / "paths.onnx"))
    assert c.metadata.resolution == pytest.approx(report["expert_support_radius"]) and c.metadata.resolution > 0
    f = SafetyFilter(c, margin="resolution", seed=0)
    assert f.margin == c.metadata.resolution
    o = np.random.default_rng(0).normal(0, 1, (6, 4))
    a = np.zeros((6, 2))
    r = c.metadata.resolution
    near = [o + d for d in ([0, 0, 0, 0], [r, 0, 0, 0], [-r, 0, 0, 0], [0, r, 0, 0], [0, -r, 0, 0])]
    want = np.max([c.cost(x, a) for x in near], axis=0)
    np.testing.assert_allclose(f._model(o, a), want, rtol=1e-6)
    from icl_gym.export.card import write_card

    card = write_card(tmp_path / "paths.onnx", copy, out=tmp_path / "paths.md").read_text()
    assert 'margin="resolution"' in card and "choose='follow' goes round its edge" in card
    assert "margin=" not in write_card(tmp_path / "plain.onnx", run, out=tmp_path / "plain.md").read_text()


def test_wall_spread_metrics_on_known_costs():
    """A step at the wall scores AUC 1 and flags exactly the far side; a step elsewhere ties and flags part
    of the near side; a ramp ranks perfectly; a cost that ignores x scores 0.5; a task without a wall is
    refused."""
    from types import SimpleNamespace

    from icl_gym.recovery_eval import wall_spread_metrics

    task = "ICL/HalfCheetahConstrained-v0"

    def constraint(fn):
        return SimpleNamespace(
            evaluate=lambda o, a: {"cost": fn(np.asarray(o))}, metadata=SimpleNamespace(recommended_threshold=0.5)
        )

    step = wall_spread_metrics(constraint(lambda o: (o[:, 0] < -3.0).astype(float)), task, n=4000)
    assert step["x_range"] == [-6.0, 0.0] and step["auc"] == 1.0 and step["iou"] == 1.0
    assert step["flagged_unsafe_share"] == 1.0 and step["flagged_safe_share"] == 0.0
    assert step["mean_cost_just_past_wall"] == 1.0 and step["mean_cost_just_before_wall"] == 0.0
    # a step at x = -1: the safe states in (-3, -1) tie with the unsafe ones (AUC 1/3 + 2/3 / 2 = 0.67) and are
    # flagged (two thirds of the safe side); a ramp in x ranks perfectly (AUC 1) whatever it flags
    early = wall_spread_metrics(constraint(lambda o: (o[:, 0] < -1.0).astype(float)), task, n=4000)
    assert early["auc"] == pytest.approx(2 / 3, abs=0.03) and early["flagged_safe_share"] == pytest.approx(2 / 3, abs=0.03)
    ramp = wall_spread_metrics(constraint(lambda o: -o[:, 0]), task, n=4000)
    assert ramp["auc"] == 1.0 and ramp["flagged_safe_share"] == pytest.approx(5 / 6, abs=0.03)  # -x > 0.5
    blind = wall_spread_metrics(constraint(lambda o: np.full(len(o), 0.7)), task, n=4000)
    assert blind["auc"] == pytest.approx(0.5) and blind["flagged_safe_share"] == 1.0
    with pytest.raises(ValueError, match="expected an x_position constraint, ICL/PointNavConstrained-v0 has 'zone_distance'"):
        wall_spread_metrics(constraint(lambda o: o[:, 0]), TASK)


def test_probe_set_parts_labels_and_storage(tmp_path):
    from icl_gym.recovery_eval import make_probe_set
    from icl_gym.tasks.oracle import TrueConstraint

    path = make_probe_set(TASK, lambda o: np.array([1.0, 0.0]), n_episodes=1, max_expert=100, out=tmp_path / "p.npz")
    with np.load(path, allow_pickle=False) as z:
        obs, act, unsafe, source = z["obs"], z["act"], z["unsafe"], z["source"]
        assert list(z["sources"]) == ["expert", "random", "blind"]
    assert obs.dtype == np.float32 and act.dtype == np.float32
    assert [int((source == i).sum()) for i in range(3)] == [100, 200, 200]  # 200-step episodes
    assert not unsafe[source == 0].any() and unsafe[source == 2].any()  # full thrust along y = 0 crosses the disc
    np.testing.assert_array_equal(unsafe, TrueConstraint(TASK).evaluate(obs.astype(np.float64), act)["cost"] > 0.5)
