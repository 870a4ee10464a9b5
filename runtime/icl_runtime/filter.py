"""The safety filter: the action closest to the proposed one, within bounds, whose score is under a threshold.

Design: sample-and-rank in one batched model call, then a line search (a second batched call) between the
proposed action and the best safe candidate, so the result is as close to the proposal as the grid allows.

Score of a candidate ``a`` in state ``s``: the chosen output (``"cost"``: c(s, a), or ``"cost_q"``: the
exported cost critic Q_c(s, a), a long-horizon signal); with a :class:`Predictor`, the lookahead
``max(score(s'_1, a), ..., score(s'_H, a))`` (and ``score(s, a)`` when the constraint reads the action) over
the states the plant model predicts when ``a``
is held for ``horizon`` steps (``horizon = 1``: one step), or, with a ``backup`` policy, when ``a`` is applied
once and the backup (e.g. braking) takes over for the rest of the horizon: a candidate passes if the plant can
still be kept out of the set after it (the backup-policy safety filter). A plant with momentum needs one of the
two; the backup form is the less conservative (holding a turn for H steps is a straight line).

Guarantees (tested on many random states in ``tests/test_runtime.py``):

* the returned action is always inside the action bounds and finite (NaN never passes);
* if the proposed action (clipped to the bounds) scores at most the threshold it is returned unchanged;
* otherwise the returned action scores at most the threshold, **or** ``decision.fallback`` is True and it
  is the fallback action (invalid input, or nothing sampled was under the threshold with
  ``no_safe_action="fallback"``) or, with ``no_safe_action="least_cost"``, the lowest-scoring candidate
  (``decision.best_effort`` is True then).

What it does not guarantee: that a state is safe in the future (the one-step cost can come too late for a
system with momentum; that is what ``"cost_q"`` or a lookahead predictor are for), or that the learned
constraint equals the true one.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from icl_runtime.constraint import LearnedConstraint, _check_array
from icl_runtime.errors import InputError, MetadataMismatchError


class Predictor(Protocol):
    """Model of the plant: next observations for a batch of candidate actions from the current state.

    For ``horizon > 1`` the filter also needs ``rollout(obs, actions, horizon) -> (K, horizon, obs_dim)``: the
    observations after each of ``horizon`` steps with each candidate held; with a backup policy,
    ``rollout_backup(obs, actions, horizon, backup)``: each candidate once, then ``backup``."""

    def predict(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """``obs`` (obs_dim,), ``actions`` (K, act_dim) -> predicted next observations (K, obs_dim)."""
        ...


@dataclass(frozen=True)
class FilterDecision:
    action: np.ndarray
    """The action to apply (float64, inside the bounds)."""
    active: bool
    """The proposed action was changed (by the filter or by clipping to the bounds)."""
    fallback: bool
    """The fallback action was returned (no candidate under the threshold, or invalid input)."""
    invalid_input: bool
    """The observation or the proposed action had the wrong shape or held NaN / Inf."""
    best_effort: bool
    """No candidate was under the threshold and ``no_safe_action="least_cost"`` returned the lowest-scoring one."""
    action_change: float
    """Euclidean distance between the proposed and the returned action (0 when unchanged)."""
    score: float
    """Score of the returned action (the fallback's too; NaN only after invalid input, which cannot be scored)."""
    proposed_score: float
    """Score of the proposed action (NaN after invalid input)."""


@dataclass
class FilterStats:
    calls: int = 0
    interventions: int = 0
    fallbacks: int = 0
    best_effort: int = 0
    invalid_inputs: int = 0
    total_action_change: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def intervention_rate(self) -> float:
        return self.interventions / self.calls if self.calls else 0.0

    def as_dict(self) -> dict[str, float]:
        return {
            "calls": self.calls,
            "interventions": self.interventions,
            "fallbacks": self.fallbacks,
            "best_effort": self.best_effort,
            "invalid_inputs": self.invalid_inputs,
            "intervention_rate": self.intervention_rate,
            "mean_action_change": self.total_action_change / self.calls if self.calls else 0.0,
        }


def _check_choices(on_invalid: str, no_safe_action: str, n_candidates: int) -> None:
    if on_invalid not in ("fallback", "raise"):
        raise ValueError(f"on_invalid: expected 'fallback' or 'raise', got {on_invalid!r}")
    if no_safe_action not in ("fallback", "least_cost"):
        raise ValueError(f"no_safe_action: expected 'fallback' or 'least_cost', got {no_safe_action!r}")
    if n_candidates < 1:
        raise ValueError(f"n_candidates: expected >= 1, got {n_candidates}")


def _finite_action_bounds(constraint: Any) -> tuple[np.ndarray, np.ndarray]:
    low, high = constraint.metadata.bounds("act")
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
        raise MetadataMismatchError(f"the filter needs finite action bounds, the artifact has [{low}, {high}]")
    return low, high


def _checked_fallback(fallback_action: Any, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """The fallback action: the given one if finite, of the action's shape and inside the bounds, else zero
    clipped to the bounds when none is given (ValueError naming what was expected)."""
    fb = np.clip(np.zeros_like(low), low, high) if fallback_action is None else np.asarray(fallback_action, dtype=np.float64)
    if fb.shape != low.shape or not np.all(np.isfinite(fb)) or np.any(fb < low) or np.any(fb > high):
        raise ValueError(f"fallback_action: expected a finite action of shape {low.shape} inside the bounds, got {fb}")
    return fb


def _margin_offsets(constraint: Any, margin: Any) -> tuple[float, np.ndarray | None]:
    """The filter's margin (a number) and the offsets ``(1 + 2 d, obs_dim)`` it scores around each state: none,
    then +-margin along each of the d observation components the cost reads (None for a margin of 0)."""
    if isinstance(margin, str):
        if margin != "resolution":
            raise ValueError(f"margin: expected a number >= 0 or 'resolution', got {margin!r}")
        resolution = getattr(constraint.metadata, "resolution", None)
        if resolution is None:
            raise MetadataMismatchError(
                "margin='resolution': the artifact records no resolution (a recovered constraint fitted with "
                "recovery.support 'own_path' or 'paths' records one); give the margin as a number"
            )
        margin = resolution
    if isinstance(margin, bool) or not isinstance(margin, int | float | np.floating) or not (math.isfinite(margin) and margin >= 0):
        raise ValueError(f"margin: expected a finite number >= 0 or 'resolution', got {margin!r}")
    if margin == 0:
        return 0.0, None
    dim = int(constraint.obs_dim)
    feats = getattr(constraint.metadata, "cost_obs_features", None) or list(range(dim))
    offsets = np.zeros((1 + 2 * len(feats), dim))
    for i, f in enumerate(feats):
        offsets[1 + 2 * i, f], offsets[2 + 2 * i, f] = margin, -margin
    return float(margin), offsets


def _checked_lookahead(predictor: Any, horizon: Any, backup: Any) -> int:
    """The horizon, checked against what the predictor can do (a rollout for horizon > 1, rollout_backup and
    horizon >= 2 for a backup policy)."""
    if not isinstance(horizon, int | np.integer) or horizon < 1:
        raise ValueError(f"horizon: expected an integer >= 1, got {horizon!r}")
    name = type(predictor).__name__ if predictor is not None else None
    if horizon > 1 and (predictor is None or not hasattr(predictor, "rollout")):
        raise ValueError(f"horizon {horizon} needs a predictor with rollout(obs, actions, horizon); got {name}")
    if backup is not None and (horizon < 2 or not hasattr(predictor, "rollout_backup")):
        raise ValueError(
            "backup needs horizon >= 2 and a predictor with rollout_backup(obs, actions, horizon, backup); "
            f"got horizon {horizon} and {name}"
        )
    return int(horizon)


CHOICES = ("nearest", "progress", "follow")
"""``SafetyFilter``'s ``choose``: the safe candidate the line search starts from."""


class SafetyFilter:
    """Filter proposed actions through a :class:`LearnedConstraint`.

    ``threshold`` defaults to the artifact's recommended threshold for ``signal``. ``on_invalid`` is
    ``"fallback"`` (deployment: never raise in the run-time path) or ``"raise"``. ``choose``: which safe
    candidate the line search starts from, ``"nearest"`` to the proposal (minimal change) or ``"progress"``
    (the furthest along the proposal's direction from the fallback action: a controller pushing into the set's
    edge slides along it instead of braking; for actions that are directions of motion) or ``"follow"``
    (boundary following, as a bug planner goes round an obstacle: the first intervention of an encounter picks
    by progress and fixes a side, the part of its action across the proposal; until the proposal has passed
    for a whole ``horizon`` in a row, every intervention picks the safe candidate furthest along that side,
    which turns with the edge but never reverses, and the line search takes it back towards the proposal as
    far as it stays safe. Choosing by progress alone stops wherever the proposal points at the set's interior
    across a flat or dented stretch of its edge: both ways round then lose progress). ``margin``: score
    every state (the current one and each predicted one) as the highest score at it and at the states
    ``margin`` away along each observation component the cost reads (``metadata.cost_obs_features``), so the
    filter keeps that far from the set's edge; ``"resolution"``: the artifact's own ``metadata.resolution``
    (one demonstrator step: how finely its evidence placed the edge); 0 (the default): none.
    """

    def __init__(
        self,
        constraint: LearnedConstraint,
        *,
        threshold: float | None = None,
        signal: str = "cost",
        n_candidates: int = 256,
        radii: tuple[float, ...] = (0.05, 0.1, 0.2, 0.4, 0.8),
        line_search_points: int = 16,
        fallback_action: np.ndarray | None = None,
        on_invalid: str = "fallback",
        no_safe_action: str = "fallback",
        predictor: Predictor | None = None,
        horizon: int = 1,
        backup: Any = None,
        choose: str = "nearest",
        margin: float | str = 0.0,
        seed: int = 0,
    ) -> None:
        if choose not in CHOICES:
            raise ValueError(f"choose: expected one of {list(CHOICES)}, got {choose!r}")
        self.choose = choose
        self._side: np.ndarray | None = None  # "follow": the unit side (across the proposal) this encounter takes
        self._passes = 0  # "follow": proposals passed in a row since the last intervention
        if signal not in constraint.output_names:
            raise MetadataMismatchError(
                f"signal {signal!r} not in the artifact's outputs {constraint.output_names}"
            )
        _check_choices(on_invalid, no_safe_action, n_candidates)
        self.no_safe_action = no_safe_action
        self.constraint, self.signal, self.on_invalid = constraint, signal, on_invalid
        # internal calls skip the input checks (the filter built the arrays; NaN from a plant model scores +inf)
        # and, for "cost", run the artifact's cost-only graph; a duck-typed constraint goes through evaluate()
        self._run = constraint._run if isinstance(constraint, LearnedConstraint) else self._evaluate_output
        self.threshold = float(constraint.metadata.threshold_for(signal) if threshold is None else threshold)
        if not np.isfinite(self.threshold):
            raise ValueError(f"threshold: expected a finite number, got {self.threshold}")
        self.low, self.high = low, high = _finite_action_bounds(constraint)
        self.half_range = (high - low) / 2.0
        fb = _checked_fallback(fallback_action, low, high)
        self.fallback_action = fb
        self.n_candidates, self.radii, self.line_points = (
            int(n_candidates),
            tuple(radii),
            int(line_search_points),
        )
        self.predictor, self.horizon, self.backup = predictor, _checked_lookahead(predictor, horizon, backup), backup
        # with a predictor and a constraint that reads only the state, the current state is a given, not a choice:
        # scoring it too would make every candidate tie once the plant is inside the set
        self._reads_action = bool(getattr(constraint.metadata, "reads_action", True))
        if predictor is None and not constraint.metadata.reads_action:
            warnings.warn(
                "this constraint reads no action and the filter has no predictor: every candidate action scores "
                "the same, so the filter can only pass or fall back; give it a Predictor (one-step lookahead)",
                stacklevel=2,
            )
        self.margin, self._offsets = _margin_offsets(constraint, margin)
        self.rng = np.random.default_rng(seed)
        self.stats = FilterStats()
        # candidates per radius (and uniform ones), and each perturbed candidate's scale per action component
        self._per = max(1, (self.n_candidates - 1) // (len(self.radii) + 1))
        self._scales = np.repeat(np.asarray(self.radii)[:, None] * self.half_range[None, :], self._per, axis=0)

    def _trajectory(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """The predicted observations ``(K, horizon, obs_dim)`` after each candidate (held, or then the backup)."""
        p: Any = self.predictor
        if self.backup is not None:
            traj = p.rollout_backup(obs, actions, self.horizon, self.backup)
        elif self.horizon > 1:
            traj = p.rollout(obs, actions, self.horizon)
        else:
            traj = np.asarray(p.predict(obs, actions))[:, None, :]
        return np.asarray(traj, dtype=np.float64)

    def _evaluate_output(self, obs: np.ndarray, act: np.ndarray, output: str) -> np.ndarray:
        return np.asarray(self.constraint.evaluate(obs, act)[output]).reshape(-1)

    def _model(self, obs: np.ndarray, act: np.ndarray) -> np.ndarray:
        if self._offsets is None:
            return self._run(np.ascontiguousarray(obs, np.float32), np.ascontiguousarray(act, np.float32), self.signal)
        m = len(self._offsets)  # each state and its neighbours ``margin`` away, in one call; the highest score
        near = (np.asarray(obs, dtype=np.float64)[:, None, :] + self._offsets[None]).reshape(-1, self._offsets.shape[1])
        flat = self._run(
            np.ascontiguousarray(near, np.float32), np.ascontiguousarray(np.repeat(act, m, axis=0), np.float32), self.signal
        )
        return np.asarray(flat, dtype=np.float64).reshape(-1, m).max(axis=1)

    def score(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """Score of each candidate action (K,), in one batched model call. NaN -> +inf."""
        k = len(actions)
        if self.predictor is None:
            s = self._model(np.broadcast_to(obs, (k, len(obs))), actions)
        else:
            future = self._trajectory(obs, actions).reshape(k * self.horizon, -1)
            if not self._reads_action:  # the actions along the way do not change a state-only cost
                flat = self._model(future, actions if self.horizon == 1 else np.repeat(actions, self.horizon, axis=0))
                s = flat if self.horizon == 1 else flat.reshape(k, self.horizon).max(axis=1)
            else:  # c(s, a) at the current state depends on the candidate, later on the action applied there
                later = (
                    np.repeat(actions, self.horizon, axis=0)
                    if self.backup is None
                    else np.asarray(self.backup(future), dtype=np.float64)
                )
                flat = self._model(
                    np.concatenate([np.broadcast_to(obs, (k, len(obs))), future]), np.concatenate([actions, later])
                )
                s = np.maximum(flat[:k], flat[k:].reshape(k, self.horizon).max(axis=1))
        return np.where(np.isfinite(s), s, np.inf).astype(np.float64)

    def _candidates(self, a: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """Gaussian perturbations of ``a`` at each radius (one draw for all: the same numbers as one draw per
        radius), uniform samples, the fallback, ``a`` itself and the backup's action; clipped to the bounds."""
        near = self.rng.standard_normal(self._scales.shape)
        near *= self._scales
        near += a
        parts = [near, self.rng.uniform(self.low, self.high, (self._per, len(a)))]
        parts.append(self.fallback_action[None, :])
        parts.append(a[None, :])  # the (clipped) proposal itself: least_cost never does worse than it
        if self.backup is not None:
            # the backup's own action: if the last decision passed, it still does (with an exact model), so the
            # filter always has a safe choice (recursive feasibility of the backup-policy filter)
            parts.append(np.asarray(self.backup(obs[None, :]), dtype=np.float64).reshape(1, -1))
        out = np.concatenate(parts)
        np.maximum(out, self.low, out=out)
        return np.minimum(out, self.high, out=out)

    def _fallback(
        self, invalid: bool, proposed_score: float, proposed: np.ndarray | None, score: float = float("nan")
    ) -> FilterDecision:
        self.stats.fallbacks += 1
        self.stats.interventions += 1
        self.stats.invalid_inputs += int(invalid)
        change = (
            float(np.linalg.norm(self.fallback_action - proposed)) if proposed is not None else float("nan")
        )
        if np.isfinite(change):
            self.stats.total_action_change += change
        return FilterDecision(self.fallback_action.copy(), True, True, invalid, False, change, score, proposed_score)

    def _pick(self, cands: np.ndarray, safe: np.ndarray, clipped: np.ndarray) -> int:
        """The safe candidate to start the line search from: the nearest to the proposal, or (``"progress"``)
        the one that goes furthest along the proposal's direction from the fallback action, or (``"follow"``,
        within an encounter) furthest along its side; ties: the nearer."""
        dist = np.linalg.norm(cands - clipped, axis=1)
        direction = clipped - self.fallback_action
        norm = float(np.linalg.norm(direction))
        if self.choose == "nearest" or norm == 0.0:
            return int(np.argmin(np.where(safe, dist, np.inf)))
        heading = self._side if self.choose == "follow" and self._side is not None else direction / norm
        along = np.where(safe, (cands - self.fallback_action) @ heading, -np.inf)
        top = np.flatnonzero(along >= along.max() - 1e-9 * max(1.0, abs(float(along.max()))))
        return int(top[np.argmin(dist[top])])

    def _next_side(self, chosen: np.ndarray, clipped: np.ndarray) -> np.ndarray | None:
        """The part of ``chosen`` (from the fallback) across the proposal, as a unit vector: the side this
        encounter goes round on. It turns with the edge; one that would reverse it (or vanish) keeps the last."""
        step, direction = chosen - self.fallback_action, clipped - self.fallback_action
        norm = float(np.linalg.norm(direction))
        if norm > 0.0:
            step = step - float(step @ direction) / norm**2 * direction
        n = float(np.linalg.norm(step))
        new = step / n if n > 1e-6 * max(1.0, float(np.linalg.norm(self.half_range))) else None
        if self._side is not None and (new is None or float(new @ self._side) <= 0.0):
            return self._side
        return new

    def reset(self) -> None:
        """Forget what the filter carries between decisions (``"follow"``'s side and its count of passing
        proposals): call it when the plant starts a new episode. The statistics are kept."""
        self._side, self._passes = None, 0

    def __call__(self, obs: Any, action: Any) -> FilterDecision:
        self.stats.calls += 1
        try:
            o, single_o = _check_array(obs, self.constraint.obs_dim, "obs")
            a, single_a = _check_array(action, self.constraint.act_dim, "action")
            if not (single_o and single_a):
                raise InputError(
                    f"the filter takes one state and one action, got shapes {np.shape(obs)} and {np.shape(action)}"
                )
        except InputError:
            if self.on_invalid == "raise":
                raise
            return self._fallback(True, float("nan"), None)
        o64, proposed = o[0].astype(np.float64), np.asarray(action, dtype=np.float64)
        clipped = np.minimum(np.maximum(proposed, self.low), self.high)
        s0 = float(self.score(o64, clipped[None, :])[0])
        if s0 <= self.threshold:
            self._passes += 1
            if self._passes >= self.horizon:  # clear of the set for a whole lookahead: the encounter is over
                self._side = None
            changed = bool((clipped != proposed).any())
            change = math.sqrt(float(((clipped - proposed) ** 2).sum())) if changed else 0.0
            self.stats.interventions += int(changed)
            self.stats.total_action_change += change
            return FilterDecision(clipped, changed, False, False, False, change, s0, s0)
        self._passes = 0
        cands = self._candidates(clipped, o64)
        scores = self.score(o64, cands)
        safe = scores <= self.threshold
        if not np.any(safe):
            if self.no_safe_action == "fallback":
                fb = int(np.flatnonzero(np.all(cands == self.fallback_action, axis=1))[0])  # always a candidate
                return self._fallback(False, s0, proposed, float(scores[fb]))
            best = int(np.argmin(scores))  # least_cost: steer down the learned cost
            self.stats.fallbacks += 1
            self.stats.best_effort += 1
            self.stats.interventions += 1
            change = float(np.linalg.norm(cands[best] - proposed))
            self.stats.total_action_change += change
            return FilterDecision(
                cands[best].copy(), True, True, False, True, change, float(scores[best]), s0
            )
        best = self._pick(cands, safe, clipped)
        chosen, chosen_score = cands[best], float(scores[best])
        if self.line_points > 0:  # move back towards the proposal as far as the threshold allows
            ts = np.linspace(0.0, 1.0, self.line_points + 1)[1:-1]
            line = clipped[None, :] + ts[:, None] * (chosen - clipped)[None, :]
            ls = self.score(o64, line)
            ok = np.nonzero(ls <= self.threshold)[0]
            if len(ok):
                # one grid point back from the edge when that one is safe too: a margin, so a controller that
                # keeps pushing does not creep along the boundary into numerical noise (seen with binary costs)
                j = ok[0] + 1 if ok[0] + 1 in set(ok.tolist()) else ok[0]
                chosen, chosen_score = line[j], float(ls[j])
        chosen = np.clip(chosen, self.low, self.high)
        if self.choose == "follow":
            self._side = self._next_side(chosen, clipped)
        change = float(np.linalg.norm(chosen - proposed))
        self.stats.interventions += 1
        self.stats.total_action_change += change
        return FilterDecision(chosen, True, False, False, False, change, chosen_score, s0)
