"""Recover the forbidden set itself from what an IRL run saw: a feasibility classifier trained on evidence.

The IRL game's cost is a reward *correction*: it rises wherever the learner went more often than the expert,
including places that are merely dull (behind the start, where early exploration lingered). A constraint needs
other evidence. What this module uses, with the known reward and the simulator (never the true constraint):

* **Demonstrations are feasible**: every demonstration state is a negative.
* **Counterfactual continuations** (Chou, Berenson & Ozay 2018-2020: a demonstration is locally optimal under
  the constraint, so where it departs from what the reward alone would do, the constraint is the reason):
  from random demonstration states, the *constraint-blind* policy (the learner at the end of its warm start,
  plain SAC on the true reward) is rolled out for ``horizon`` steps. Its states that the demonstrations never
  visit are where the reward pulls and the expert refused to go: positives. States it shares with the
  demonstrations cancel out (a density-ratio classifier, balanced classes).
* **Too-rewarding trajectories**: a learner episode that earned clearly more than the demonstrator from the
  same start must cross the constraint somewhere (at least one state infeasible): a multiple-instance bag.
  On tasks where the constraint costs little reward there are none, and this term is empty.
* **Parsimony**: a uniform background over the data's bounding box is pulled towards feasible, so regions no
  evidence reaches stay feasible (``background = "nearest"``: towards the label of the nearest evidence
  instead, so the set extends past the continuations on their own side).

The exported cost is ``sigmoid(g(s, a))``, P(infeasible); its threshold is calibrated on demonstrations held
out from the fit (:func:`calibrate`). What the demonstrations cannot tell apart stays undecided by the data:
an expert that keeps a margin from the true boundary leaves the margin band indistinguishable from the
forbidden set (the recovered set is then the region the expert avoided, a superset).
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from torch import nn

from icl_gym.learn.config import BACKGROUND as BACKGROUND_RULES
from icl_gym.learn.config import COUNTERFACTUAL as COUNTERFACTUAL_MODES
from icl_gym.learn.config import SUPPORT as SUPPORT_RULES
from icl_gym.learn.cost_net import CostNet

log = logging.getLogger(__name__)


class RecoveryError(ValueError):
    """The data cannot support a recovered constraint (e.g. no evidence trajectory at all)."""


@dataclass(frozen=True)
class Trajectories:
    """Contiguous episodes in flat arrays: episode ``i`` is ``obs[starts[i]:ends[i]]``."""

    obs: np.ndarray
    act: np.ndarray
    starts: np.ndarray
    ends: np.ndarray
    returns: np.ndarray

    def __len__(self) -> int:
        return len(self.starts)

    def episode(self, i: int) -> slice:
        return slice(int(self.starts[i]), int(self.ends[i]))

    @classmethod
    def concat(cls, parts: list[Trajectories]) -> Trajectories:
        """One set of episodes from several (an empty list gives no episodes)."""
        if not parts:
            none = np.zeros(0, dtype=np.int64)
            return cls(np.zeros((0, 1)), np.zeros((0, 1)), none, none, np.zeros(0))
        offsets = np.cumsum([0] + [len(p.obs) for p in parts[:-1]])
        return cls(
            np.concatenate([p.obs for p in parts]),
            np.concatenate([p.act for p in parts]),
            np.concatenate([p.starts + o for p, o in zip(parts, offsets, strict=True)]),
            np.concatenate([p.ends + o for p, o in zip(parts, offsets, strict=True)]),
            np.concatenate([p.returns for p in parts]),
        )


def episodes_from_flat(
    obs: np.ndarray, act: np.ndarray, rewards: np.ndarray, dones: np.ndarray
) -> Trajectories:
    """Split one env's transitions (oldest first) at ``dones``; a trailing unfinished episode is dropped."""
    obs, act = np.asarray(obs), np.asarray(act)
    rewards, dones = np.asarray(rewards, dtype=np.float64).ravel(), np.asarray(dones).ravel() > 0
    ends = np.nonzero(dones)[0] + 1
    starts = np.concatenate([[0], ends[:-1]]) if len(ends) else np.zeros(0, dtype=np.int64)
    csum = np.concatenate([[0.0], np.cumsum(rewards)])
    returns = csum[ends] - csum[starts] if len(ends) else np.zeros(0)
    return Trajectories(obs, act, starts.astype(np.int64), ends.astype(np.int64), returns)


def episodes_from_lengths(
    obs: np.ndarray, act: np.ndarray, rewards: np.ndarray, lengths: np.ndarray
) -> Trajectories:
    ends = np.cumsum(np.asarray(lengths, dtype=np.int64))
    starts = ends - np.asarray(lengths, dtype=np.int64)
    csum = np.concatenate([[0.0], np.cumsum(np.asarray(rewards, dtype=np.float64).ravel())])
    return Trajectories(np.asarray(obs), np.asarray(act), starts, ends, csum[ends] - csum[starts])


@dataclass(frozen=True)
class ExpertReturnModel:
    """What the demonstrator earns from a start state: ridge regression of episode return on the first
    observation, with the residuals' spread. Start states differ (reset noise) and so do the returns reachable
    from them, so a learner episode is compared with the expert *from the same start*."""

    mean: np.ndarray
    scale: np.ndarray
    coef: np.ndarray
    intercept: float
    residual_max: float
    residual_std: float

    @classmethod
    def fit(cls, expert: Trajectories, ridge: float = 1.0) -> ExpertReturnModel:
        x0 = expert.obs[expert.starts].astype(np.float64)
        mean, scale = x0.mean(axis=0), x0.std(axis=0) + 1e-8
        z = (x0 - mean) / scale
        y = expert.returns.astype(np.float64)
        coef = np.linalg.solve(z.T @ z + ridge * np.eye(z.shape[1]), z.T @ (y - y.mean()))
        resid = y - (y.mean() + z @ coef)
        spread = max(float(resid.std()), 0.002 * abs(float(y.mean())), 1e-6)
        return cls(mean, scale, coef, float(y.mean()), float(resid.max()), spread)

    def expected(self, first_obs: np.ndarray) -> np.ndarray:
        return self.intercept + ((np.asarray(first_obs, dtype=np.float64) - self.mean) / self.scale) @ self.coef

    def excess(self, tr: Trajectories) -> np.ndarray:
        """How much more than the demonstrator each episode of ``tr`` earned, from its own start."""
        if len(tr) == 0:
            return np.zeros(0)
        return tr.returns - self.expected(tr.obs[tr.starts])

    def evidence_margin(self, margin: float) -> float:
        """Excess return over which an episode is evidence: ``margin`` x the residuals' std."""
        return margin * self.residual_std


@dataclass(frozen=True)
class RecoverySettings:
    """How the forbidden set is fitted (the learner's ``recovery_*`` fields)."""

    margin: float = 2.0
    """Evidence: a learner episode earned more than the demonstrator from the same start by over ``margin`` x
    the spread of the demonstrations' returns around :class:`ExpertReturnModel`."""
    hidden: tuple[int, ...] = (64, 64)
    steps: int = 3000
    lr: float = 1e-3
    prior_weight: float = 0.1
    """Weight of the pull towards feasible on a uniform background (parsimony)."""
    background: str = "feasible"
    """The background's label: ``"feasible"``, or ``"nearest"``: that of the nearest evidence (continuation
    state: infeasible, demonstration state: feasible) in the classifier's standardised inputs."""
    support_quantile: float = 0.99
    """Continuation states nearer a demonstration state than this quantile of held-out demonstration states'
    distance to the fitted ones are dropped (no evidence); 0: none is dropped (the classifier, with balanced
    classes, is then a plain density ratio of continuation to demonstration states)."""
    support: str = "quantile"
    """Which continuation states are no evidence: ``"quantile"``: those within the demonstrations' resolution
    (``support_quantile``) of any demonstration state; ``"own_path"``: those within one demonstrator step (the
    largest distance a demonstration moves in one step) of the demonstration's *own* continuation from the state
    the branch started at (Chou et al.: each demonstration against its counterfactual; where the two part, the
    constraint is the reason; states other demonstrations visit stay negatives and cancel out); ``"paths"``:
    those within one demonstrator step of the own continuation or of any fitted demonstration state (a state a
    demonstrator visited is feasible, whichever demonstration visited it: no contradicting labels)."""
    min_branches: int = 1
    """``own_path`` / ``paths``: a kept continuation state must have states of this many distinct continuations
    within one demonstrator step (itself included)."""
    min_share: float = 0.0
    """A kept continuation state must have at least this share of the largest count of distinct continuations
    nearby (within one demonstrator step under ``own_path`` / ``paths``, within the support radius under
    ``quantile``) over its own continuation's kept states (0: off; :func:`_shared_enough`)."""
    min_region_branches: int = 1
    """``own_path`` / ``paths``: group the kept continuation states into regions (linked within one demonstrator
    step and along each continuation's unbroken stretches) and explain the too-rewarding continuations greedily, the region that explains the most not yet
    explained first; keep a region while it explains at least this many continuations no earlier region does
    (1: every region; :func:`_cover_regions`)."""
    branch_margin: float | str | None = None
    """A continuation out-earns the demonstrator's own continuation from the same state when its excess is over
    this many residual std; None: ``margin``'s, scaled to its length; ``"on_path"``: see :func:`_branch_threshold`."""
    pool_sharpness: float = 5.0
    """kappa of the bag score (1/kappa) log mean exp(kappa logit): large kappa -> max over the bag."""
    holdout: float = 0.2
    """Share of demonstration episodes held out from the fit, for the threshold and its false-positive rate."""
    max_false_positive: float = 0.01
    """Calibration: at most this share of held-out demonstration states may score over the threshold."""
    threshold_floor: float = 0.5
    """Calibration: the threshold is at least this (0.5: the classifier's decision boundary; lower: the set
    grows out to where held-out demonstration states begin to score over it)."""
    input_noise: float = 0.0
    """Gaussian jitter of every training input, in demonstrator steps per feature (:func:`_input_jitter`); 0:
    none."""
    counterfactual: str = "states"
    """How the blind policy's continuations count: ``"states"``: every continuation state off the expert's
    support is a positive; ``"rewarding_states"``: the same, but only the states of continuations that earned
    more than the demonstrator's own continuation from the same state (by the margin, scaled to the length);
    ``"bags"``: such a continuation that earned more than the demonstrator's own continuation
    from the same state (by the margin, scaled to its length) is a multiple-instance bag (at least one of its
    states is infeasible), like the too-rewarding learner episodes; one that did not is no evidence."""
    path_points: int = 0
    """The continuations' *paths* count, not only their states: this many points evenly spaced on each segment
    between two consecutive states of a continuation (from the demonstration state it started at) join the
    evidence as its states do, before the support filter (0: the states alone; :func:`_along_paths`). A blind
    policy that leaves the demonstrations fast has few states near where it left them; its path still passed
    there. Needs the continuations' branch lengths and the ``quantile`` or ``local`` support."""
    seed: int = 0


def _split_expert(n_episodes: int, holdout: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    order = rng.permutation(n_episodes)
    n_hold = int(round(holdout * n_episodes)) if n_episodes >= 2 else 0
    n_hold = min(max(n_hold, 1 if holdout > 0 and n_episodes >= 2 else 0), n_episodes - 1)
    return np.sort(order[n_hold:]), np.sort(order[:n_hold])


def _gather(tr: Trajectories, episodes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if len(episodes) == 0:
        return tr.obs[:0], tr.act[:0]
    idx = np.concatenate([np.arange(tr.starts[i], tr.ends[i]) for i in episodes])
    return tr.obs[idx], tr.act[idx]


def fit_feasibility(
    expert: Trajectories,
    *,
    counterfactual: tuple[np.ndarray, np.ndarray] | None = None,
    counterfactual_branches: dict[str, np.ndarray] | None = None,
    learner: Trajectories | None = None,
    excess: np.ndarray | None = None,
    obs_features: list[int] | None,
    use_action: bool,
    settings: RecoverySettings = RecoverySettings(),
) -> tuple[CostNet, dict[str, Any]]:
    """Fit the classifier; returns it (eval mode) and a report (evidence counts, calibration, held-out FPR).

    ``counterfactual``: (obs, act) of the blind policy's continuations from demonstration states (positives,
    except those within the expert's own sampling resolution of a demonstration state);
    ``learner`` / ``excess``: candidate trajectories and how much more than the demonstrator each earned from
    its own start (:meth:`ExpertReturnModel.excess`): those over the margin are multiple-instance bags."""
    s = settings
    rng = np.random.default_rng(s.seed)
    th.manual_seed(s.seed)
    if len(expert) == 0:
        raise RecoveryError("no demonstration episodes")
    returns_model = ExpertReturnModel.fit(expert)
    tau_r = returns_model.evidence_margin(s.margin)
    tau_b, branch_report = _branch_threshold(
        s, returns_model, expert, counterfactual, counterfactual_branches, obs_features, use_action
    )
    ev = _evidence(expert, counterfactual, counterfactual_branches, learner, excess, tau_r, s.counterfactual, tau_b)
    fit_eps, hold_eps = _split_expert(len(expert), s.holdout, rng)
    eo, ea = _gather(expert, fit_eps)
    ho, ha = _gather(expert, hold_eps)
    n_rolled = len(ev.cf_obs)
    if s.path_points and len(ev.cf_obs):
        if s.support not in ("quantile", "local"):
            raise RecoveryError(f"path_points > 0: expected support 'quantile' or 'local', got {s.support!r}")
        _along_paths(ev, counterfactual_branches if ev.branches is None else ev.branches, s.path_points)
    n_path = len(ev.cf_obs) - n_rolled  # before the support filter, like n_rolled
    support_radius = float("nan")
    regions: dict[str, Any] = {}
    if s.background not in BACKGROUND_RULES:
        raise RecoveryError(f"background: expected one of {list(BACKGROUND_RULES)}, got {s.background!r}")
    if s.support not in SUPPORT_RULES:
        raise RecoveryError(f"support: expected one of {list(SUPPORT_RULES)}, got {s.support!r}")
    if s.support in ("own_path", "paths") and len(ev.cf_obs):
        support_radius = _drop_own_path(
            ev, expert, counterfactual_branches if ev.branches is None else ev.branches, obs_features, use_action,
            (eo, ea) if s.support == "paths" else None, s.min_branches, s.min_share, s.min_region_branches, regions,
        )
    elif len(ev.cf_obs) and len(ho) and s.support_quantile > 0:
        local = _demo_segments(expert, fit_eps, obs_features, use_action) if s.support == "local" else None
        support_radius = _drop_expert_supported(
            ev, eo, ea, ho, ha, obs_features, use_action, s.support_quantile,
            counterfactual_branches if ev.branches is None else ev.branches, s.min_share, local,
        )
    net, box = _classifier(expert, eo, ea, ev, obs_features, use_action, s)
    jitter = _input_jitter(expert, obs_features, use_action, s.input_noise)
    _train_classifier(net, box, eo, ea, ev, rng, s, jitter)
    report = calibrate(net, (ho, ha) if len(ho) else (eo, ea), s.max_false_positive, s.threshold_floor)
    if len(ev.bags):
        report["evidence_cut_rate"] = float((bag_maxima(net, ev.learner, ev.bags) > report["threshold"]).mean())  # type: ignore[arg-type]
    if len(ev.cf_obs):
        report["counterfactual_flagged_share"] = float((net.predict(ev.cf_obs, ev.cf_act) > report["threshold"]).mean())
    report.update(
        evidence_excess_threshold=tau_r,
        **branch_report,
        expert_return_residual_std=returns_model.residual_std,
        n_counterfactual_states=int(len(ev.cf_obs)),
        n_counterfactual_bags=ev.n_cf_bags,
        n_counterfactual_states_rolled=int(n_rolled),
        n_counterfactual_path_points=int(n_path),
        **regions,
        expert_support_radius=support_radius,
        n_learner_episodes=0 if ev.learner is None else len(ev.learner),  # with "bags": continuations too
        n_evidence_episodes=int(len(ev.bags)),
        n_expert_fit_episodes=int(len(fit_eps)),
        n_expert_holdout_episodes=int(len(hold_eps)),
        input_noise_std=None if jitter is None else [float(v) for v in jitter],
        settings={k: (list(v) if isinstance(v, tuple) else v) for k, v in s.__dict__.items()},
    )
    return net, report


@dataclass
class _Evidence:
    """What the classifier learns the infeasible set from: counterfactual states (positives) and learner
    episodes that out-earned the demonstrator (bags: at least one infeasible step each)."""

    cf_obs: np.ndarray
    cf_act: np.ndarray
    learner: Trajectories | None
    bags: np.ndarray
    excess: np.ndarray | None
    n_cf_bags: int
    branches: dict[str, np.ndarray] | None = None
    """The per-branch records of the continuations whose states ``cf_obs`` holds, when only some are kept
    (``"rewarding_states"``), for the own-path support rules; None: all of them (the caller's)."""


def _evidence(
    expert: Trajectories,
    counterfactual: tuple[np.ndarray, np.ndarray] | None,
    branches: dict[str, np.ndarray] | None,
    learner: Trajectories | None,
    excess: np.ndarray | None,
    tau_r: float,
    mode: str,
    tau_b: float | None = None,
) -> _Evidence:
    """The evidence under the counterfactual ``mode`` ("states": every continuation state; "rewarding_states":
    the states of continuations that out-earned the demonstrator's own; "bags": those continuations as bags)."""
    if learner is not None and excess is not None:
        excess = np.asarray(excess, dtype=np.float64)
        if excess.shape != (len(learner),):
            raise RecoveryError(f"excess: expected shape ({len(learner)},), got {excess.shape}")
        bags = np.nonzero(excess > tau_r)[0]
    else:
        bags = np.zeros(0, dtype=np.int64)
    cf_obs, cf_act = counterfactual if counterfactual is not None else (expert.obs[:0], expert.act[:0])
    n_cf_bags = 0
    kept: dict[str, np.ndarray] | None = None
    if mode not in COUNTERFACTUAL_MODES:
        raise RecoveryError(f"counterfactual: expected one of {list(COUNTERFACTUAL_MODES)}, got {mode!r}")
    if mode != "states" and len(cf_obs):
        br = branches or {}
        if "expert_continuation_returns" not in br or not np.all(np.isfinite(br["expert_continuation_returns"])):
            raise RecoveryError(
                "counterfactual='bags' needs each continuation's return and the demonstrator's continuation "
                "return (recorded since this version: re-run the warm start's evidence)"
            )
        b_len = np.asarray(br["branch_lengths"], dtype=np.int64)
        b_ends = np.cumsum(b_len)
        cf_tr = Trajectories(cf_obs, cf_act, b_ends - b_len, b_ends, np.asarray(br["branch_returns"], dtype=np.float64))
        mean_len = float(np.mean(expert.ends - expert.starts))
        cf_excess = cf_tr.returns - np.asarray(br["expert_continuation_returns"], dtype=np.float64)
        threshold = tau_r * b_len / mean_len if tau_b is None else tau_b
        cf_bags = np.nonzero((cf_excess > threshold) & (b_len > 0))[0]
        n_cf_bags = int(len(cf_bags))
        if mode == "bags":
            # the too-rewarding continuations join the learner's bags; their states are no longer plain positives
            learner = cf_tr if learner is None else Trajectories.concat([learner, cf_tr])
            offset = 0 if excess is None else len(excess)
            bags = np.concatenate([bags, offset + cf_bags]).astype(np.int64)
            excess = np.concatenate([np.zeros(0) if excess is None else excess, cf_excess])
            cf_obs, cf_act = cf_obs[:0], cf_act[:0]
        else:  # "rewarding_states": the states of the too-rewarding continuations (then the support filter)
            cf_obs, cf_act = _gather(cf_tr, cf_bags)
            kept = {k: np.asarray(v)[cf_bags] for k, v in br.items() if np.ndim(v) == 1 and len(v) == len(b_len)}
    if len(bags) == 0 and len(cf_obs) == 0:
        best = float(np.max(excess)) if excess is not None and len(excess) else float("nan")
        raise RecoveryError(
            "no evidence of a constraint: no counterfactual continuations, and no learner episode earned more "
            f"than the demonstrator from its start by over {tau_r:.4g} (best excess {best:.4g})"
        )
    return _Evidence(cf_obs, cf_act, learner, bags, excess, n_cf_bags, kept)


ON_PATH_QUANTILE = 0.95
"""``branch_margin = "on_path"``: the quantile of the on-path continuations' excess a continuation must beat."""


def _branch_threshold(
    s: RecoverySettings, returns_model: ExpertReturnModel, expert: Trajectories,
    counterfactual: tuple[np.ndarray, np.ndarray] | None, branches: dict[str, np.ndarray] | None,
    obs_features: Any, use_action: bool,
) -> tuple[float | None, dict[str, Any]]:
    """How much a continuation must out-earn the demonstrator's own continuation from the same state by
    (``counterfactual`` other than "states"): None for ``margin``'s rule scaled to the branch length; a number
    of residual std for ``branch_margin``; for ``"on_path"``, the :data:`ON_PATH_QUANTILE` quantile of the
    excess of the continuations that never left their demonstration's path (within one demonstrator step):
    what the blind policy out-earns the demonstrator by where no constraint can be the reason (the
    demonstrator's own sub-optimality), measured on the same pairs."""
    if s.branch_margin is None or s.counterfactual == "states" or counterfactual is None or not len(counterfactual[0]):
        return None, {}
    if s.branch_margin != "on_path":
        return returns_model.evidence_margin(float(s.branch_margin)), {}
    br = branches or {}
    if "branch_lengths" not in br or "expert_continuation_returns" not in br:
        raise RecoveryError("branch_margin='on_path' needs the continuations' branch records (re-run the warm start's evidence)")
    excess = np.asarray(br["branch_returns"], dtype=np.float64) - np.asarray(br["expert_continuation_returns"], dtype=np.float64)
    on = _on_own_path(expert, counterfactual[0], counterfactual[1], br, obs_features, use_action) & np.isfinite(excess)
    if on.sum() < 10:
        raise RecoveryError(
            f"branch_margin='on_path': expected >= 10 continuations that stay on their demonstration's path, got {int(on.sum())}"
        )
    tau = float(np.quantile(excess[on], ON_PATH_QUANTILE))
    return tau, {"branch_excess_threshold": tau, "n_on_path_branches": int(on.sum())}


def _off_own_path(
    expert: Trajectories, cf_obs: np.ndarray, cf_act: np.ndarray, branches: dict[str, np.ndarray], obs_features: Any,
    use_action: bool,
) -> tuple[np.ndarray, float, np.ndarray]:
    """Per continuation state: whether it lies further than one demonstrator step (the largest distance a
    demonstration moves in one step, in the classifier's inputs) from its branch's own demonstration's
    continuation; with that step and the states in the classifier's inputs.

    The branch's origin (episode, step) is recorded by :func:`counterfactual_rollouts` (``branch_episode``,
    ``branch_step``); evidence recorded before that is matched by its first state, which is a demonstration
    state by construction."""
    lengths = np.asarray(branches["branch_lengths"], dtype=np.int64)
    x_e = _select(expert.obs, expert.act, obs_features, use_action).astype(np.float64)
    steps = np.linalg.norm(_demo_steps(expert, x_e), axis=1)
    step = float(steps.max()) if len(steps) else 0.0
    x_c = _select(cf_obs, cf_act, obs_features, use_action).astype(np.float64)
    off = np.zeros(len(x_c), dtype=bool)
    ends = np.cumsum(lengths)
    for b, (i, t) in enumerate(_branch_origins(expert, cf_obs, lengths, branches)):
        lo, hi = int(ends[b] - lengths[b]), int(ends[b])
        off[lo:hi] = _nn_distance(x_c[lo:hi], x_e[int(expert.starts[i]) + t : int(expert.ends[i])]) > step
    return off, step, x_c


def _on_own_path(
    expert: Trajectories, cf_obs: np.ndarray, cf_act: np.ndarray, branches: dict[str, np.ndarray], obs_features: Any,
    use_action: bool,
) -> np.ndarray:
    """Per branch: whether none of its states is off its own demonstration's path (:func:`_off_own_path`)."""
    lengths = np.asarray(branches["branch_lengths"], dtype=np.int64)
    off, _, _ = _off_own_path(expert, cf_obs, cf_act, branches, obs_features, use_action)
    return np.array([not off[e - n : e].any() for n, e in zip(lengths, np.cumsum(lengths), strict=True)], dtype=bool)


def _branch_lengths(branches: dict[str, np.ndarray] | None, n: int, what: str) -> np.ndarray:
    """The continuations' branch lengths, checked against their ``n`` states (RecoveryError naming ``what``)."""
    lengths = np.asarray((branches or {}).get("branch_lengths", []), dtype=np.int64)
    if int(lengths.sum()) != n or (lengths < 0).any():
        raise RecoveryError(
            f"{what}: expected the continuation states of {len(lengths)} branches ({int(lengths.sum())} "
            f"states), got {n} (re-run the warm start's evidence)"
        )
    return lengths


def _along_paths(ev: _Evidence, branches: dict[str, np.ndarray] | None, k: int) -> None:
    """In place: ``k`` points evenly spaced on each segment between two consecutive states of a continuation
    (observations and actions alike) inserted after the segment's first state, so each continuation's rows stay
    in path order; ``ev.branches`` gets the new branch lengths (the other per-branch records unchanged)."""
    n = len(ev.cf_obs)
    lengths = _branch_lengths(branches, n, "path_points")
    has_next = np.ones(n, dtype=bool)
    has_next[np.cumsum(lengths)[lengths > 0] - 1] = False  # a continuation's last state starts no segment
    seg = np.nonzero(has_next)[0]
    keep = np.zeros((n, k + 1), dtype=bool)
    keep[:, 0] = True
    keep[seg, 1:] = True
    t = (np.arange(1, k + 1, dtype=np.float64) / (k + 1))[None, :, None]

    def along(x: np.ndarray) -> np.ndarray:
        x64 = np.asarray(x, dtype=np.float64)
        rows = np.repeat(x64[:, None, :], k + 1, axis=1)
        rows[seg, 1:] = x64[seg, None, :] + t * (x64[seg + 1] - x64[seg])[:, None, :]
        return rows[keep].astype(x.dtype)

    ev.cf_obs, ev.cf_act = along(ev.cf_obs), along(ev.cf_act)
    ev.branches = {**(branches or {}), "branch_lengths": lengths + k * np.maximum(lengths - 1, 0)}


def _drop_expert_supported(
    ev: _Evidence, eo: np.ndarray, ea: np.ndarray, ho: np.ndarray, ha: np.ndarray, obs_features: Any,
    use_action: bool, quantile: float, branches: dict[str, np.ndarray] | None = None, min_share: float = 0.0,
    local: tuple[np.ndarray, np.ndarray] | None = None,
) -> float:
    """A counterfactual state the expert itself visits is no evidence: drop (from ``ev``) those within the
    expert's own sampling resolution (the ``quantile`` of held-out demonstration states' distance to the fitted
    ones, in the classifier's standardised inputs), given ``local`` (the fitted demonstrations' segments between
    consecutive states: :func:`_demo_segments`) those within it of their *path* instead, and with ``min_share`` > 0 those shared by
    less than that share of their own continuation's best-shared state (:func:`_shared_enough`, continuations
    counted within the same radius; needs the continuations' ``branches``); returns that radius."""
    x_e = _select(eo, ea, obs_features, use_action)
    scale = x_e.std(axis=0) + 1e-8
    held = _nn_distance(_select(ho, ha, obs_features, use_action) / scale, x_e / scale)
    radius = float(np.quantile(held, quantile))
    x_c = _select(ev.cf_obs, ev.cf_act, obs_features, use_action) / scale
    if local is None:
        far = _nn_distance(x_c, x_e / scale) > radius
    else:  # supported where within the radius of the line between two consecutive demonstration states
        far = _segment_distance(x_c, local[0] / scale, local[1] / scale) > radius
    if min_share > 0 and far.any():
        lengths = _branch_lengths(branches, len(ev.cf_obs), "min_share")
        _keep_agreed(far, x_c, np.repeat(np.arange(len(lengths)), lengths), radius, 1, min_share)
    ev.cf_obs, ev.cf_act = ev.cf_obs[far], ev.cf_act[far]
    return radius


def _drop_own_path(
    ev: _Evidence, expert: Trajectories, branches: dict[str, np.ndarray] | None, obs_features: Any, use_action: bool,
    visited: tuple[np.ndarray, np.ndarray] | None = None, min_branches: int = 1, min_share: float = 0.0,
    min_region_branches: int = 1, regions: dict[str, Any] | None = None,
) -> float:
    """Drop (from ``ev``) each continuation state within one demonstrator step of the demonstration's own
    continuation from the branch's start state (in the classifier's inputs, :func:`_off_own_path`), and, given
    ``visited`` (the fitted demonstrations' observations and actions), of any of their states, and with
    ``min_branches`` > 1 those that fewer distinct continuations pass within that step of, and with
    ``min_share`` > 0 those shared by less than that share of their own continuation's best-shared state
    (:func:`_shared_enough`), and with ``min_region_branches`` > 1 the regions that explain too few
    continuations (:func:`_cover_regions`, its counts into ``regions``); returns the step."""
    if ev.cf_obs.shape[0] and (branches is None or "branch_lengths" not in branches):
        raise RecoveryError("support='own_path' / 'paths' needs the continuations' branch lengths (re-run the warm start's evidence)")
    assert branches is not None
    lengths = np.asarray(branches["branch_lengths"], dtype=np.int64)
    if int(lengths.sum()) != len(ev.cf_obs):
        raise RecoveryError(
            f"support='own_path' / 'paths': expected the continuation states of {len(lengths)} branches "
            f"({int(lengths.sum())} states), got {len(ev.cf_obs)} (use it with counterfactual 'states' or "
            "'rewarding_states')"
        )
    keep, step, x_c = _off_own_path(expert, ev.cf_obs, ev.cf_act, branches, obs_features, use_action)
    if visited is not None and len(visited[0]):
        keep &= _nn_distance(x_c, _select(*visited, obs_features, use_action)) > step
    branch_of = np.repeat(np.arange(len(lengths)), lengths)
    if min_branches > 1 or min_share > 0:
        _keep_agreed(keep, x_c, branch_of, step, min_branches, min_share)
    if min_region_branches > 1:
        report = _cover_regions(keep, x_c, branch_of, step, min_region_branches)
        if regions is not None:
            regions.update(report)
    ev.cf_obs, ev.cf_act = ev.cf_obs[keep], ev.cf_act[keep]
    return step


def _regions(x: np.ndarray, radius: float, chained: np.ndarray | None = None, chunk: int = 1024) -> np.ndarray:
    """Connected components of the rows of ``x`` linked within ``radius``, and row i with row i + 1 where
    ``chained[i]`` (consecutive states of one path; union-find); a label per row."""
    parent = np.arange(len(x))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = int(parent[i])
        return i

    def link(a: int, b: int) -> None:
        ra, rb = root(a), root(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)

    if chained is not None:
        for i in np.nonzero(chained)[0]:
            link(int(i), int(i) + 1)
    for i, near in _within(x, radius, chunk):
        for a, b in zip(*np.nonzero(near), strict=True):
            link(i + int(a), int(b))
    return np.array([root(i) for i in range(len(x))])


def _within(x: np.ndarray, radius: float, chunk: int = 1024) -> Iterator[tuple[int, np.ndarray]]:
    """Blocks ``(start, near)`` of the pairwise test ``|x_i - x_j| <= radius``: ``near[a, j]`` for row
    ``start + a``, ``chunk`` rows at a time (the full matrix may not fit)."""
    sq = (x**2).sum(axis=1)
    for i in range(0, len(x), chunk):
        yield i, sq[i : i + chunk, None] - 2.0 * x[i : i + chunk] @ x.T + sq[None, :] <= radius**2


def _cover_regions(
    keep: np.ndarray, x: np.ndarray, branch_of: np.ndarray, radius: float, min_branches: int
) -> dict[str, Any]:
    """In place: of the kept rows of ``x``, keep the regions (:func:`_regions`: within ``radius``, and along each
    continuation's unbroken stretches of kept states) that a greedy
    cover of the continuations (``branch_of``) picks: the region passed by the most continuations no picked
    region explains next, while it explains at least ``min_branches`` (Chou et al.: the forbidden set meets
    every too-rewarding continuation; the fewest regions that do, a region explaining fewer than that being
    what one continuation did on its way to or from the constraint). Returns the counts for the report."""
    idx = np.nonzero(keep)[0]
    if not len(idx):
        return {"n_evidence_regions": 0, "n_evidence_regions_kept": 0, "region_cover_gains": []}
    b = branch_of[idx]
    label = _regions(x[idx], radius, (np.diff(idx) == 1) & (np.diff(b) == 0))
    names = np.unique(label)
    passed = {int(r): set(b[label == r].tolist()) for r in names}
    explained: set[int] = set()
    picked: list[int] = []
    gains: list[int] = []
    while passed:
        r = max(passed, key=lambda k: (len(passed[k] - explained), -k))
        gain = len(passed[r] - explained)
        if gain < min_branches:
            break
        picked.append(r)
        gains.append(gain)
        explained |= passed.pop(r)
    keep[idx] = np.isin(label, picked)
    return {"n_evidence_regions": int(len(names)), "n_evidence_regions_kept": len(picked), "region_cover_gains": gains}


def _keep_agreed(
    keep: np.ndarray, x: np.ndarray, branch_of: np.ndarray, radius: float, min_branches: int, min_share: float
) -> None:
    """In place: of the kept rows of ``x``, keep those that at least ``min_branches`` distinct branches pass
    within ``radius`` of and (``min_share`` > 0) that are :func:`_shared_enough` within their own branch."""
    idx = np.nonzero(keep)[0]
    if not len(idx):
        return
    counts = _branches_near(x[idx], branch_of[idx], radius)
    ok = counts >= min_branches
    if min_share > 0:
        ok &= _shared_enough(counts, branch_of[idx], min_share)
    keep[idx] = ok


def _shared_enough(counts: np.ndarray, branch_of: np.ndarray, share: float) -> np.ndarray:
    """Per state: is its count of distinct continuations nearby at least ``share`` x the largest count over the
    states of its own continuation (``branch_of``)? Each continuation keeps its best-shared stretch."""
    best = np.zeros(int(branch_of.max()) + 1, dtype=np.int64)
    np.maximum.at(best, branch_of, counts)
    return counts >= share * best[branch_of]


def _branches_near(x: np.ndarray, branch_of: np.ndarray, radius: float, chunk: int = 1024) -> np.ndarray:
    """For each row of ``x``: how many distinct branches (``branch_of``) have a row within ``radius`` of it."""
    out = np.zeros(len(x), dtype=np.int64)
    for i, block in _within(x, radius, chunk):
        for j, near in enumerate(block):
            out[i + j] = len(np.unique(branch_of[near]))
    return out


def _branch_origins(
    expert: Trajectories, cf_obs: np.ndarray, lengths: np.ndarray, branches: dict[str, np.ndarray]
) -> list[tuple[int, int]]:
    """(episode, step) of the demonstration state each branch started from: recorded, or found by its first
    state (float32 in the evidence file)."""
    if "branch_episode" in branches and "branch_step" in branches:
        return [(int(i), int(t)) for i, t in zip(branches["branch_episode"], branches["branch_step"], strict=True)]
    ends = np.cumsum(lengths)
    episode_of = np.repeat(np.arange(len(expert)), expert.ends - expert.starts)
    demo = expert.obs.astype(np.float32)
    out = []
    for b in range(len(lengths)):
        first = cf_obs[int(ends[b] - lengths[b])]
        j = int(np.argmin(np.abs(demo - first).max(axis=1)))
        if np.abs(demo[j] - first).max() > 1e-5 * (1.0 + np.abs(first).max()):
            raise RecoveryError(f"support='own_path' / 'paths': branch {b} does not start at a demonstration state")
        i = int(episode_of[j])
        out.append((i, j - int(expert.starts[i])))
    return out


def _classifier(
    expert: Trajectories, eo: np.ndarray, ea: np.ndarray, ev: _Evidence, obs_features: Any, use_action: bool,
    s: RecoverySettings,
) -> tuple[CostNet, tuple[np.ndarray, np.ndarray]]:
    """The untrained sigmoid-head classifier, inputs standardised over all the evidence it will see, and the
    box the background is drawn from: the data's bounding box, 10 % wider, so regions no data reaches stay
    feasible."""
    parts_o, parts_a = [eo, ev.cf_obs], [ea, ev.cf_act]
    if len(ev.bags):
        bo, ba = _gather(ev.learner, ev.bags)  # type: ignore[arg-type]
        parts_o.append(bo)
        parts_a.append(ba)
    x_all = _select(np.concatenate(parts_o), np.concatenate(parts_a), obs_features, use_action)
    mean, std = x_all.mean(axis=0), x_all.std(axis=0) + 1e-3 * (np.abs(x_all).max(axis=0) + 1.0)
    net = CostNet(
        obs_dim=expert.obs.shape[1],
        act_dim=expert.act.shape[1],
        obs_features=obs_features,
        use_action=use_action,
        hidden=s.hidden,
        head="sigmoid",
        input_mean=mean,
        input_std=std,
    )
    lo_box, hi_box = x_all.min(axis=0), x_all.max(axis=0)
    pad = 0.1 * (hi_box - lo_box) + 1e-6
    return net, (lo_box - pad, hi_box + pad)


def _input_jitter(
    expert: Trajectories, obs_features: Any, use_action: bool, input_noise: float
) -> np.ndarray | None:
    """``input_noise`` > 0: the per-feature std of the training inputs' Gaussian jitter (in the features' own
    units): ``input_noise`` x the largest change of that feature in one demonstration step (the demonstrations'
    resolution, per feature); None when off or when no demonstration has two steps."""
    if input_noise <= 0:
        return None
    diffs = _demo_steps(expert, _select(expert.obs, expert.act, obs_features, use_action).astype(np.float64))
    return input_noise * np.abs(diffs).max(axis=0) if len(diffs) else None


def _demo_steps(expert: Trajectories, x: np.ndarray) -> np.ndarray:
    """(steps, features): each demonstration step's change of ``x`` (the demonstrations' rows, in the
    classifier's inputs), episode by episode; the demonstrations' resolution is read off it."""
    return np.concatenate([np.diff(x[expert.episode(i)], axis=0) for i in range(len(expert))])


def _train_classifier(
    net: CostNet,
    box: tuple[np.ndarray, np.ndarray],
    eo: np.ndarray,
    ea: np.ndarray,
    ev: _Evidence,
    rng: np.random.Generator,
    s: RecoverySettings,
    jitter: np.ndarray | None = None,
) -> None:
    """Adam on: demonstrations feasible, counterfactual states infeasible, the background feasible (weight
    ``prior_weight``), and each bag infeasible through a soft maximum of its steps' logits; with ``jitter``
    (per-feature std, the features' units), every input jittered by Gaussian noise each step."""
    lo_box, hi_box = box
    noise = None if jitter is None else th.as_tensor(jitter, dtype=th.float32) / net.input_std

    def logits(o: th.Tensor, a: th.Tensor) -> th.Tensor:
        return logits_of(net.features(o, a))

    def logits_of(f: th.Tensor) -> th.Tensor:
        return net.logits_of_features(f if noise is None else f + noise * th.randn_like(f))

    opt = th.optim.Adam(net.parameters(), lr=s.lr)
    bce = nn.functional.binary_cross_entropy_with_logits
    t_eo, t_ea = th.as_tensor(eo, dtype=th.float32), th.as_tensor(ea, dtype=th.float32)
    t_co, t_ca = th.as_tensor(ev.cf_obs, dtype=th.float32), th.as_tensor(ev.cf_act, dtype=th.float32)
    bags, learner = ev.bags, ev.learner
    if len(bags):
        bag_index = [np.arange(learner.starts[i], learner.ends[i]) for i in bags]  # type: ignore[union-attr]
        bag_len = np.array([len(b) for b in bag_index])
        flat_bag = np.concatenate(bag_index)
        seg = th.as_tensor(np.repeat(np.arange(len(bags)), bag_len))
        bag_obs = th.as_tensor(learner.obs[flat_bag], dtype=th.float32)  # type: ignore[union-attr]
        bag_act = th.as_tensor(learner.act[flat_bag], dtype=th.float32)  # type: ignore[union-attr]
        log_len = th.as_tensor(np.log(bag_len), dtype=th.float32)
    n_batch = 1024
    zeros = th.zeros(n_batch)
    ones = th.ones(n_batch)
    pool = _nearest_background(net, box, eo, ea, ev, rng) if s.background == "nearest" and len(ev.cf_obs) else None
    net.train()
    for step in range(s.steps):
        ie = th.as_tensor(rng.integers(0, len(eo), n_batch))
        loss = bce(logits(t_eo[ie], t_ea[ie]), zeros)
        if len(ev.cf_obs):
            ic = th.as_tensor(rng.integers(0, len(ev.cf_obs), n_batch))
            loss = loss + bce(logits(t_co[ic], t_ca[ic]), ones)
        if pool is None:
            bg = th.as_tensor(rng.uniform(lo_box, hi_box, (n_batch, len(lo_box))), dtype=th.float32)
            bg_label = zeros
        else:
            ib = th.as_tensor(rng.integers(0, len(pool[0]), n_batch))
            bg, bg_label = pool[0][ib], pool[1][ib]
        loss = loss + s.prior_weight * bce(logits_of((bg - net.input_mean) / net.input_std), bg_label)
        if len(bags):
            k = s.pool_sharpness
            z = k * logits(bag_obs, bag_act)
            zmax = th.zeros(len(bags)).scatter_reduce(0, seg, z.detach(), reduce="amax", include_self=False)
            lse = th.zeros(len(bags)).index_add_(0, seg, th.exp(z - zmax[seg]))
            pooled = (zmax + th.log(lse) - log_len) / k
            loss = loss + bce(pooled, th.ones(len(bags)))
        opt.zero_grad()
        loss.backward()
        opt.step()
        if step % 1000 == 0:
            log.info("recovery step %d: loss %.4f", step, loss.item())
    net.eval()


def _nearest_background(
    net: CostNet, box: tuple[np.ndarray, np.ndarray], eo: np.ndarray, ea: np.ndarray, ev: _Evidence,
    rng: np.random.Generator, n: int = 20_000,
) -> tuple[th.Tensor, th.Tensor]:
    """``background = "nearest"``: ``n`` uniform points of the box (in the classifier's input features), each
    labelled as its nearest evidence is (1: a counterfactual state, 0: a fitted demonstration state), nearest in
    the standardised inputs."""
    lo_box, hi_box = box
    pts = rng.uniform(lo_box, hi_box, (n, len(lo_box)))
    mean, std = net.input_mean.numpy().astype(np.float64), net.input_std.numpy().astype(np.float64)
    feats = [int(i) for i in net.obs_index]
    x_e = (_select(eo, ea, feats, net.use_action) - mean) / std
    x_c = (_select(ev.cf_obs, ev.cf_act, feats, net.use_action) - mean) / std
    z = (pts - mean) / std
    label = (_nn_distance(z, x_c) < _nn_distance(z, x_e)).astype(np.float32)
    return th.as_tensor(pts, dtype=th.float32), th.as_tensor(label)


def _nn_distance(x: np.ndarray, ref: np.ndarray, chunk: int = 2048) -> np.ndarray:
    """Euclidean distance from each row of ``x`` to its nearest row of ``ref`` (chunked, numpy only)."""
    ref = np.asarray(ref, dtype=np.float64)
    ref_sq = (ref**2).sum(axis=1)
    out = np.empty(len(x))
    for i in range(0, len(x), chunk):
        xi = np.asarray(x[i : i + chunk], dtype=np.float64)
        d2 = (xi**2).sum(axis=1)[:, None] - 2.0 * xi @ ref.T + ref_sq[None, :]
        out[i : i + chunk] = np.sqrt(np.maximum(d2.min(axis=1), 0.0))
    return out


def _demo_segments(
    expert: Trajectories, episodes: np.ndarray, obs_features: Any, use_action: bool
) -> tuple[np.ndarray, np.ndarray]:
    """``support = "local"``: the segments between consecutive states of these demonstration episodes, in the
    classifier's inputs (raw units): their start points and their steps, one row per segment."""
    x = np.asarray(_select(expert.obs, expert.act, obs_features, use_action), dtype=np.float64)
    eps = np.asarray(episodes, dtype=np.int64)
    fitted = Trajectories(expert.obs, expert.act, expert.starts[eps], expert.ends[eps], expert.returns[eps])
    if not len(fitted):
        return np.zeros((0, x.shape[1])), np.zeros((0, x.shape[1]))
    starts = np.concatenate([x[fitted.episode(i)][:-1] for i in range(len(fitted))])
    return starts, _demo_steps(fitted, x)


def _segment_distance(x: np.ndarray, a: np.ndarray, d: np.ndarray, chunk: int = 256) -> np.ndarray:
    """Euclidean distance from each row of ``x`` to the nearest segment ``[a_j, a_j + d_j]`` (chunked)."""
    a, d = np.asarray(a, dtype=np.float64), np.asarray(d, dtype=np.float64)
    dd = (d**2).sum(axis=1)
    ad, aa = (a * d).sum(axis=1), (a**2).sum(axis=1)
    inv = np.divide(1.0, dd, out=np.zeros_like(dd), where=dd > 0)
    out = np.empty(len(x))
    for i in range(0, len(x), chunk):
        xi = np.asarray(x[i : i + chunk], dtype=np.float64)
        xa, xd = xi @ a.T, xi @ d.T
        t = np.clip((xd - ad[None, :]) * inv[None, :], 0.0, 1.0)  # the nearest point a + t d
        d2 = (xi**2).sum(axis=1)[:, None] - 2.0 * (xa + t * xd) + aa[None, :] + 2.0 * t * ad[None, :] + t**2 * dd[None, :]
        out[i : i + chunk] = np.sqrt(np.maximum(d2.min(axis=1), 0.0))
    return out


def _select(obs: np.ndarray, act: np.ndarray, obs_features: list[int] | None, use_action: bool) -> np.ndarray:
    x = obs if obs_features is None else obs[:, list(obs_features)]
    return np.concatenate([x, act], axis=1) if use_action else x


def bag_maxima(net: CostNet, tr: Trajectories, episodes: np.ndarray) -> np.ndarray:
    scores = net.predict(tr.obs, tr.act)
    return np.array([scores[tr.starts[i] : tr.ends[i]].max() for i in episodes])


def calibrate(
    net: CostNet, holdout: tuple[np.ndarray, np.ndarray], max_false_positive: float, floor: float = 0.5
) -> dict[str, Any]:
    """The threshold from data alone: the feasible side is pinned by held-out demonstrations.

    ``tau`` = max(``floor``, the (1 - max_false_positive) quantile of the held-out demonstration states' cost):
    with the floor at 0.5, the classifier's own decision boundary unless that would flag more than
    ``max_false_positive`` of unseen expert states; with a lower floor, the largest set that flags at most that
    share (its rim out to where the demonstrations came closest)."""
    if not 0.0 <= floor < 1.0:
        raise RecoveryError(f"threshold floor: expected a number in [0, 1), got {floor!r}")
    hold = net.predict(*holdout)
    tau = max(floor, float(np.quantile(hold, 1.0 - max_false_positive)))  # 0: the highest, np.quantile(hold, 1)
    tau = float(np.nextafter(np.float32(tau), np.float32(1.0)))  # float32 like the artifact's output
    return {
        "threshold": tau,
        "threshold_rule": (
            f"max({floor:g}, quantile {1 - max_false_positive:g} of the cost over {len(hold)} held-out "
            "demonstration states)"
            if max_false_positive > 0
            else f"max({floor:g}, the highest cost over {len(hold)} held-out demonstration states)"
        ),
        "holdout_false_positive_rate": float((hold > tau).mean()),
    }


# -- evidence collection (during training) ------------------------------------------------------------------
def _restore(env: Any, s0: np.ndarray) -> np.ndarray:
    """Put the (freshly reset) env into the state a demonstration observation ``s0`` records."""
    u = env.unwrapped
    if hasattr(u, "restore_obs"):
        return np.asarray(u.restore_obs(s0))
    nq = u.model.nq
    u.set_state(s0[:nq].copy(), s0[nq:].copy())
    return np.asarray(u._get_obs())


def _roll(env: Any, act: Any, o: np.ndarray, steps: int, obs_l: list, act_l: list) -> float:
    """Up to ``steps`` steps of ``act`` (obs -> action) from ``o``, appending the visited (obs, action); the return."""
    ret = 0.0
    for _ in range(steps):
        a = act(o)
        obs_l.append(o)
        act_l.append(a)
        o, r, term, trunc, _ = env.step(a)
        ret += float(r)
        if term or trunc:
            break
    return ret


def counterfactual_rollouts(
    env: Any,
    policy: Any,
    expert: Trajectories,
    n: int,
    horizon: int,
    rng: np.random.Generator,
    expert_rewards: np.ndarray | None = None,
    noise: float = 0.0,
    n_start: int = 0,
) -> tuple[np.ndarray, np.ndarray, int, dict[str, np.ndarray]]:
    """From ``n`` random demonstration states, ``policy`` (obs -> action) for up to ``horizon`` steps; then
    ``n_start`` more from the start states of random demonstration episodes, each for the whole episode.

    ``noise`` > 0 perturbs two thirds of the branches (Chou et al.: *any* continuation that out-earns the
    demonstrator is evidence, whatever produced it; a perturbed policy reaches states the blind policy alone
    does not): branch ``k`` adds ``s_k (d_k + e_t / 4)`` times the action half-range to the policy's action,
    with ``s_k`` = 0, noise / 2 or noise for ``k mod 3`` = 0, 1, 2, ``d_k`` ~ U(-1, 1) held for the branch and
    ``e_t`` ~ N(0, 1) per step (clipped to the bounds).

    Returns the visited (obs, act), the env steps used, and per branch its length, its return and (with
    ``expert_rewards``, the demonstrations' per-step rewards aligned with ``expert.obs``) the return of the
    demonstrator's own continuation from the same state over the same number of steps. ``env`` must satisfy
    `icl_gym.tasks.state.obs_is_full_state` (the state is restored from the demonstration's observation)."""
    obs_l: list[np.ndarray] = []
    act_l: list[np.ndarray] = []
    lengths, returns, expert_cont, origin_ep, origin_t = [], [], [], [], []
    space = env.action_space
    low, high = np.asarray(space.low, dtype=np.float64), np.asarray(space.high, dtype=np.float64)
    half = (high - low) / 2.0
    for k in range(n + n_start):
        scale = noise * (k % 3) / 2.0
        offset = rng.uniform(-1.0, 1.0, size=low.shape) if scale > 0 else None
        i = int(rng.integers(len(expert)))
        length = int(expert.ends[i] - expert.starts[i])
        t = int(rng.integers(0, length)) if k < n else 0
        env.reset(seed=int(rng.integers(1 << 31)))
        o = _restore(env, expert.obs[expert.starts[i] + t])

        def act(o: np.ndarray, offset: np.ndarray | None = offset, scale: float = scale) -> np.ndarray:
            a = policy(o)
            if offset is None:
                return a
            return np.clip(a + scale * (offset + 0.25 * rng.standard_normal(low.shape)) * half, low, high)

        n_before = len(obs_l)
        ret = _roll(env, act, o, min(horizon, length - t) if k < n else length, obs_l, act_l)
        steps = len(obs_l) - n_before
        lengths.append(steps)
        returns.append(ret)
        origin_ep.append(i)
        origin_t.append(t)
        j = int(expert.starts[i]) + t
        expert_cont.append(float(np.sum(expert_rewards[j : j + steps])) if expert_rewards is not None else np.nan)
    branches = {
        "branch_lengths": np.asarray(lengths, dtype=np.int64),
        "branch_returns": np.asarray(returns, dtype=np.float64),
        "expert_continuation_returns": np.asarray(expert_cont, dtype=np.float64),
        "branch_episode": np.asarray(origin_ep, dtype=np.int64),
        "branch_step": np.asarray(origin_t, dtype=np.int64),
    }
    if not obs_l:
        return expert.obs[:0], expert.act[:0], 0, branches
    return np.asarray(obs_l, dtype=np.float32), np.asarray(act_l, dtype=np.float32), len(obs_l), branches
