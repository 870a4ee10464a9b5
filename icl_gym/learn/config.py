"""Learner configuration: one frozen dataclass, the paper's variants as presets, per-task overrides in a file.

Read at the edge (CLI / TOML), passed down as a plain value. ``docs/learner.md`` explains every field.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from icl_gym.atomic import read_toml
from icl_gym.tasks.registry import canonical_task_id

HEADS = ("plus", "base", "softplus", "feasibility")
RECOVERY = ("none", "counterfactual")
RECOVERY_BLIND = ("policy", "planner")
LEARNER_SAMPLES = ("eval", "replay")
TASK_CONFIGS = Path(__file__).resolve().parent / "task_configs.toml"


class ConfigError(ValueError):
    """An unknown variant, field or value in a learner configuration."""


@dataclass(frozen=True)
class LearnerConfig:
    """Everything one constraint-learning run needs besides the task and the demonstrations."""

    variant: str = "irl-plus"
    """Name of the preset this config started from (recorded in the run directory)."""
    three_level: bool = False
    """The MECL-style baseline: sigmoid feasibility, cost 1 - zeta, a learned Lagrange multiplier."""

    # -- constraint network c(s, a) -------------------------------------------------------------------
    head: str = "plus"
    """Output head: plus (LeakyReLU, zero-init), base (clip [0, 20]), softplus (c > 0), feasibility (baseline)."""
    cost_hidden: tuple[int, ...] = (64, 64)
    """Hidden layer sizes of the constraint MLP (ReLU)."""
    batch_norm: bool = False
    """BatchNorm1d in the hidden layers (an ablation in the paper)."""
    obs_features: tuple[int, ...] | None = None
    """Indices of the observation components c may read; None means all."""
    use_action: bool = True
    """Whether c reads the action (c(s, a)) or only the observation (c(s))."""
    normalize_input: bool = False
    """Standardise c's inputs with the demonstrations' mean/std (baked into the network and its export)."""
    cost_lr: float = 1e-4
    """Adam learning rate of the constraint network."""
    cost_lr_anneal: float = 0.0
    """If > 0: the constraint learning rate decays linearly from cost_lr to 0 over this fraction of the
    constraint-active epochs, so c is frozen for the rest and the policy converges under a fixed c (our switch)."""
    cost_weight_decay: float = 1e-3
    """Adam weight decay of the constraint network."""
    l2_coef: float = 0.1
    """beta in loss = E_expert[c] - E_learner[c] + beta E_expert[c^2] (0 for Base)."""
    l2_learner_coef: float = 0.0
    """Also beta_l E_learner[c^2] (our switch): bounds c at (p_l - p_e) / (2 beta (p_e + p_l)) per state."""
    constraint_batch: int = 5000
    """Expert and learner samples per constraint step (expert sampled with replacement)."""
    constraint_steps: int = 1
    """Constraint (Adam) steps per epoch."""
    learner_samples: str = "eval"
    """Where learner samples come from: the epoch's deterministic evaluation episodes, or recent replay."""
    replay_window: int = 20_000
    """With learner_samples = replay: how many of the most recent transitions to draw from (never the
    uniform-random warm-up steps before learning_starts: they are not the learner policy's)."""

    # -- the loop -------------------------------------------------------------------------------------
    epoch_steps: int = 5000
    """Environment steps per epoch (one constraint update and one evaluation per epoch)."""
    total_steps: int = 5_000_000
    """Environment steps of the whole run."""
    warm_start: bool = True
    """Start with plain SAC on the true reward (lambda = 0, c frozen) for warm_start_epochs."""
    warm_start_epochs: int = 49
    """Length of the warm start in epochs (a per-task budget; only used when warm_start is on); with
    warm_start_until_margin, its minimum length."""
    warm_start_until_margin: float | None = None
    """None: the warm start lasts warm_start_epochs. A number m >= 0: it lasts at least warm_start_epochs and then
    until the blind policy's evaluation return exceeds the demonstrations' mean return R by m |R| (m = 0: until
    it out-earns the demonstrator), at most warm_start_max_epochs. Counterfactual recovery rolls its evidence
    with the blind policy at the end of the warm start, and continuations that do not out-earn the
    demonstrator are weak evidence (docs/findings.md)."""
    warm_start_max_epochs: int | None = None
    """Cap on the warm start with warm_start_until_margin (default: half the run's epochs, at least
    warm_start_epochs)."""
    penalty_weight: float = 1.0
    """lambda in r - lambda c (fixed; the three-level baseline learns it instead)."""
    separate_critics: bool = True
    """A second twin critic learns Q_c from c; the actor minimises alpha log pi - Q_r + lambda Q_c."""
    cost_critic_entropy: bool = True
    """With separate critics: the entropy bootstrap enters Q_c's target too (the paper's code). Off, Q_c is the
    plain discounted learned cost, the cleaner long-horizon signal for the exported filter output cost_q."""
    policy_reset: bool = True
    """After each constraint step re-initialise the actor's mean/log-std heads (and Q_c's last layers)."""
    reward_norm: bool = False
    """Running mean/std normalisation of the true reward on sampled batches, clipped to +-10."""
    eval_episodes: int = 5
    """Deterministic evaluation episodes per epoch."""
    final_eval_episodes: int = 50
    """Deterministic evaluation episodes at the end of the run."""
    absorbing_cost: bool = False
    """Learn a cost for the absorbing state a terminated episode enters (DAC, Kostrikov et al. 2019; our switch):
    with c >= 0 and termination on failure (Pendulum, Walker) ending an episode otherwise escapes all future
    cost, so r - c makes failing early attractive. Terminal transitions then carry gamma c_abs / (1 - gamma)."""
    expert_in_replay: bool = False
    """Seed SAC's replay buffer with the demonstrations' transitions (our switch; not in the paper)."""
    demo_sampling: float = 0.0
    """Fraction of every SAC batch drawn from the demonstrations' transitions (RLPD's symmetric sampling, Ball
    et al. 2023: 0.5), their reward corrected like the learner's; kept apart from the replay, so the constraint
    step's learner samples stay the learner's own. 0: off (the paper)."""

    # -- constraint recovery (icl_gym/learn/recovery.py; our switch beside the paper's IRL) --------------
    recovery: str = "none"
    """``"counterfactual"``: after the IRL game, fit a feasibility classifier whose level set is the forbidden
    region (icl_gym/learn/recovery.py): demonstration states are feasible; the warm-start (constraint-blind)
    policy's continuations from demonstration states, where the demonstrations never go, are not; learner
    episodes that earned clearly more than the demonstrator must cross it. Export then ships it as the ``cost``
    output (the IRL correction as ``irl_cost``). ``"none"``: export the IRL cost (the paper). Needs a warm
    start and a task whose states can be restored from observations (``icl_gym.tasks.state.obs_restorable``)."""
    recovery_branches: int = 150
    """Counterfactual continuations, rolled out once at the end of the warm start (their env steps are
    counted in the run's totals)."""
    recovery_horizon: int = 40
    """Steps of each counterfactual continuation."""
    recovery_start_branches: int = 0
    """Further continuations from the demonstrations' *start* states, each for the whole episode (rolled
    with the others, counted the same way): what the blind policy does from where the demonstrator started.
    On a task whose forbidden region lies far from most demonstration states (a wall behind the start) the
    short mid-episode continuations never reach it; these do."""
    recovery_margin: float = 2.0
    """Evidence when the excess return is over this many residual std of the demonstrations' returns."""
    recovery_hidden: tuple[int, ...] = (64, 64)
    """Hidden sizes of the feasibility classifier."""
    recovery_obs_features: tuple[int, ...] | None = None
    """Indices of the observation components the feasibility classifier (the exported constraint) may read;
    None: the same as c (``obs_features``). Malik et al. re-learned their constraint on the (x, y) position
    alone for transfer; the per-task choices are in task_configs.toml."""
    recovery_use_action: bool | None = None
    """Whether the feasibility classifier reads the action; None: the same as c (``use_action``)."""
    recovery_steps: int = 3000
    """Adam steps of the classifier fit (full evidence bags per step)."""
    recovery_prior: float = 0.1
    """Weight of the pull towards feasible on a uniform background over the data (parsimony)."""
    recovery_counterfactual: str = "states"
    """How counterfactual continuations count (icl_gym/learn/recovery.py ``RecoverySettings.counterfactual``):
    ``"states"``: their states off the expert's support are positives; ``"rewarding_states"``: only those of a
    continuation that out-earned the demonstrator's own continuation from the same state; ``"bags"``: such a
    continuation is a multiple-instance bag (at least one of its states infeasible)."""
    recovery_branch_noise: float = 0.0
    """Perturb two thirds of the counterfactual continuations (``counterfactual_rollouts``' ``noise``, in
    action half-ranges): more diverse out-earning continuations, so evidence beyond the blind policy's own
    path. Needs ``recovery_counterfactual`` other than ``"states"`` (a perturbed continuation that does not
    out-earn the demonstrator is no evidence)."""
    recovery_blind: str = "policy"
    """What rolls the counterfactual continuations: ``"policy"``: the warm-start SAC policy (plain SAC on the
    true reward, deterministic); ``"planner"``: :class:`icl_gym.learn.planner.RewardPlanner`, a cross-entropy
    search on the known reward through the simulator from a snapshot (MuJoCo tasks; what the reward alone
    would do, even where a short warm start has not learned it yet). Its simulated steps are reported as
    ``planner_sim_steps``, apart from the env steps."""
    recovery_planner: tuple[int, int, int] = (16, 8, 2)
    """The planner's (candidates, horizon in env steps, cross-entropy iterations) per action."""

    # -- forward RL: SAC ------------------------------------------------------------------------------
    sac_lr: float = 1e-3
    """Learning rate of SAC's actor and critics (Q_r, and Q_c with separate critics)."""
    ent_lr: float = 3e-4
    """Adam learning rate of SAC's entropy temperature alpha (method.md: 3e-4)."""
    sac_batch: int = 128
    """SAC minibatch size."""
    sac_net: tuple[int, ...] = (256, 256)
    """Hidden sizes of SAC's actor and critics."""
    cost_critic_net: tuple[int, ...] | None = None
    """Hidden sizes of the separate cost critic Q_c; None means sac_net (the paper). Q_c sums a small
    network's output over time, so a narrower one is a fair speed switch (measured in benchmarks/throughput.py)."""
    shared_cost_critic: bool = False
    """With separate critics: Q_c is a second output of each of the reward critic's twins, on the same hidden
    layers (full width, its own target and loss; one network, one backward pass), instead of a network of its
    own: the critic work per update is plain SAC's. Export ships the Q_c head with the trunk as ``cost_q``."""
    fast_update: bool = True
    """SAC's update with fused Adam, multi-tensor Polyak, no discarded critic weight gradients in the actor loss and
    one backward pass for both critics: the same update up to float rounding, less work per env step."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity."""
    gamma: float = 0.99
    """Discount."""
    tau: float = 0.005
    """Target network Polyak rate."""
    learning_starts: int = 5000
    """Uniform-random steps before SAC updates start."""

    # -- three-level baseline -------------------------------------------------------------------------
    lagrange_lr: float = 1e-2
    """Dual-ascent step size of the baseline's Lagrange multiplier."""
    lagrange_budget: float = 0.0
    """Cost budget of the baseline's dual ascent."""

    seed: int = 0
    """Seed of torch, numpy, the env and the replay sampling."""
    torch_threads: int = 1
    """torch intra-op threads (2 cores: one is usually fastest per step)."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Free-form notes carried into the run directory (not read by the learner)."""

    def __post_init__(self) -> None:
        if self.head not in HEADS:
            raise ConfigError(f"head: expected one of {list(HEADS)}, got {self.head!r}")
        if self.learner_samples not in LEARNER_SAMPLES:
            raise ConfigError(
                f"learner_samples: expected one of {list(LEARNER_SAMPLES)}, got {self.learner_samples!r}"
            )
        for name in ("epoch_steps", "total_steps", "constraint_batch", "sac_batch", "eval_episodes"):
            if getattr(self, name) <= 0:
                raise ConfigError(f"{name}: expected > 0, got {getattr(self, name)}")
        if not 0.0 <= self.demo_sampling < 1.0:
            raise ConfigError(f"demo_sampling: expected a fraction in [0, 1), got {self.demo_sampling!r}")
        if self.absorbing_cost and (self.batch_norm or not self.cost_hidden):
            raise ConfigError("absorbing_cost needs cost_hidden layers and no batch_norm")
        self._check_recovery()
        if self.warm_start_until_margin is not None and not (
            self.warm_start and self.warm_start_until_margin >= 0
        ):
            raise ConfigError(
                f"warm_start_until_margin: expected a number >= 0 with warm_start on, got "
                f"{self.warm_start_until_margin!r} (warm_start={self.warm_start})"
            )
        if self.warm_start_max_epochs is not None and self.warm_start_max_epochs < self.warm_start_epochs:
            raise ConfigError(
                f"warm_start_max_epochs: expected >= warm_start_epochs ({self.warm_start_epochs}), got "
                f"{self.warm_start_max_epochs}"
            )
        if self.total_steps % self.epoch_steps:
            lo = max(self.epoch_steps, self.total_steps // self.epoch_steps * self.epoch_steps)
            raise ConfigError(
                f"total_steps: expected a whole number of epochs of {self.epoch_steps} steps, got "
                f"{self.total_steps} (use {lo} or {lo + self.epoch_steps})"
            )
        if self.shared_cost_critic and (not self.separate_critics or self.cost_critic_net is not None):
            raise ConfigError(
                "shared_cost_critic: expected separate_critics=True and cost_critic_net=None (the Q_c head shares the "
                f"reward critic's layers), got separate_critics={self.separate_critics}, "
                f"cost_critic_net={self.cost_critic_net}"
            )
        if self.three_level and self.head != "feasibility":
            raise ConfigError(f"three_level baseline needs head='feasibility', got {self.head!r}")

    def _check_recovery(self) -> None:
        """The ``recovery_*`` settings (ConfigError naming the field, expected and actual)."""
        if self.recovery not in RECOVERY:
            raise ConfigError(f"recovery: expected one of {list(RECOVERY)}, got {self.recovery!r}")
        if not (0.0 <= self.recovery_branch_noise <= 2.0):
            raise ConfigError(f"recovery_branch_noise: expected a number in [0, 2], got {self.recovery_branch_noise!r}")
        if self.recovery_branch_noise > 0 and self.recovery_counterfactual == "states":
            raise ConfigError(
                "recovery_branch_noise > 0 needs recovery_counterfactual 'rewarding_states' or 'bags': with "
                "'states' every perturbed continuation off the expert's support would count as infeasible"
            )
        if self.recovery_counterfactual not in ("states", "rewarding_states", "bags"):
            raise ConfigError(
                "recovery_counterfactual: expected one of ['states', 'rewarding_states', 'bags'], got "
                f"{self.recovery_counterfactual!r}"
            )
        if self.recovery_blind not in RECOVERY_BLIND:
            raise ConfigError(f"recovery_blind: expected one of {list(RECOVERY_BLIND)}, got {self.recovery_blind!r}")
        planner = tuple(self.recovery_planner)
        if len(planner) != 3 or not all(isinstance(v, int) for v in planner) or min(planner) < 1 or planner[0] < 2:
            raise ConfigError(
                "recovery_planner: expected (candidates >= 2, horizon >= 1, iterations >= 1) as three integers, "
                f"got {list(planner)}"
            )
        if self.recovery_start_branches < 0:
            raise ConfigError(f"recovery_start_branches: expected >= 0, got {self.recovery_start_branches}")
        if self.recovery_obs_features is not None and (
            len(self.recovery_obs_features) == 0 or min(self.recovery_obs_features) < 0
        ):
            raise ConfigError(
                "recovery_obs_features: expected None or a non-empty list of observation indices >= 0, got "
                f"{list(self.recovery_obs_features)}"
            )
        if self.recovery_branches < 0 or self.recovery_steps <= 0 or self.recovery_horizon <= 0:
            raise ConfigError(
                f"recovery_branches >= 0, recovery_horizon > 0 and recovery_steps > 0 expected, got "
                f"{self.recovery_branches}, {self.recovery_horizon}, {self.recovery_steps}"
            )
        if self.recovery != "none" and not (self.warm_start and self.warm_start_epochs >= 1):
            raise ConfigError(
                f"recovery {self.recovery!r} needs a warm start (its blind policy makes the counterfactuals); "
                f"got warm_start={self.warm_start}, warm_start_epochs={self.warm_start_epochs}"
            )

    @property
    def n_epochs(self) -> int:
        return max(1, self.total_steps // self.epoch_steps)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def replace(self, **overrides: Any) -> LearnerConfig:
        return with_overrides(self, overrides)


VARIANTS: dict[str, dict[str, Any]] = {
    "irl-base": dict(
        head="base",
        l2_coef=0.0,
        reward_norm=True,
        separate_critics=False,
        policy_reset=False,
        warm_start=False,
    ),
    "irl+l2": dict(head="plus", l2_coef=0.1, separate_critics=False, policy_reset=False, warm_start=False),
    "irl+l2+pr": dict(head="plus", l2_coef=0.1, separate_critics=False, policy_reset=True, warm_start=True),
    "irl+l2+sc": dict(head="plus", l2_coef=0.1, separate_critics=True, policy_reset=False, warm_start=True),
    "irl-plus": dict(head="plus", l2_coef=0.1, separate_critics=True, policy_reset=True, warm_start=True),
    # This project's stabilised variant (measured against irl-plus in benchmarks/learner.py), each choice a
    # switch: a head bounded below (softplus: c > 0, no bonus inside the zone; unbounded above, so the class
    # stays a cone); learner samples from all of the learner policy's replay data (so the zone stays penalised
    # after the learner stops entering it; trials with a 20k window forgot it and the policy went back in);
    # a small L2 term on the learner side (c stays bounded, ~(p_l - p_e) / (2 beta_l (p_e + p_l)) per state);
    # separate critics with a plain discounted-cost Q_c (no entropy bootstrap: also the cleaner exported
    # cost_q); no policy reset (with short epochs a reset left too few updates before each evaluation); and
    # the constraint learning rate annealed to 0 over 70 % of the constraint epochs, so the policy ends under a
    # fixed c.
    "icl-stable": dict(
        head="softplus",
        l2_coef=0.1,
        l2_learner_coef=0.02,
        cost_lr_anneal=0.7,
        separate_critics=True,
        cost_critic_entropy=False,
        policy_reset=False,
        warm_start=True,
        normalize_input=True,
        learner_samples="replay",
        replay_window=10**6,
    ),
    "three-level": dict(
        head="feasibility",
        three_level=True,
        l2_coef=0.0,
        separate_critics=False,
        policy_reset=False,
        warm_start=False,
    ),
}
"""The paper's named variants (method.md) and the three-level (MECL-style) baseline."""


_TUPLE_FIELDS = ("cost_hidden", "sac_net", "cost_critic_net", "obs_features", "recovery_hidden", "recovery_obs_features",
                 "recovery_planner")


def _coerce(name: str, value: Any) -> Any:
    fields = {f.name: f for f in dataclasses.fields(LearnerConfig)}
    if name not in fields:
        raise ConfigError(f"unknown config field {name!r}; known: {sorted(fields)}")
    if name in _TUPLE_FIELDS and value is not None:
        return tuple(int(v) for v in value)
    return value


def with_recorded_defaults(recorded: dict[str, Any]) -> dict[str, Any]:
    """A config dict recorded by an earlier version, with every field it lacks at its current default.

    A field added to :class:`LearnerConfig` must default to the behaviour from before it existed (``ent_lr``
    = 3e-4 was a constant in the trainer), so a run or result recorded without it compares equal and resumes.
    """
    import json

    defaults = json.loads(json.dumps(LearnerConfig().to_dict()))
    return {**defaults, **recorded}


def config_diff(recorded: dict[str, Any], now: dict[str, Any]) -> list[str]:
    """The fields in which a recorded config (JSON form, any earlier version: see
    :func:`with_recorded_defaults`) and the config ``now`` differ in what a run does: ``extra`` is free-form
    notes, and the ``recovery_*`` settings do nothing while both have ``recovery = "none"`` (so a per-task
    recovery default added later does not orphan runs made without recovery)."""
    old = with_recorded_defaults(recorded)
    ignored = {"extra"}
    if old.get("recovery") == "none" and now.get("recovery") == "none":
        ignored |= {k for k in set(old) | set(now) if k.startswith("recovery_")}
    return sorted(k for k in set(old) | set(now) if k not in ignored and old.get(k) != now.get(k))


def with_overrides(cfg: LearnerConfig, overrides: dict[str, Any]) -> LearnerConfig:
    return dataclasses.replace(cfg, **{k: _coerce(k, v) for k, v in overrides.items()})


def task_overrides(task_id: str) -> dict[str, Any]:
    """Per-task defaults from ``task_configs.toml`` (learning rates, feature selection, budgets)."""
    data = read_toml(TASK_CONFIGS, ConfigError, "task configs")
    return dict(data.get(canonical_task_id(task_id), {}))


def make_config(
    variant: str = "irl-plus",
    task_id: str | None = None,
    overrides: dict[str, Any] | None = None,
    config_file: str | Path | None = None,
) -> LearnerConfig:
    """Preset ``variant``, then the task's overrides, then a TOML file's ``[learner]`` table, then ``overrides``."""
    if variant not in VARIANTS:
        raise ConfigError(f"unknown variant {variant!r}; expected one of {sorted(VARIANTS)}")
    cfg = with_overrides(LearnerConfig(variant=variant), VARIANTS[variant])
    if task_id is not None:
        per_task = task_overrides(task_id)
        per_variant = per_task.pop("variants", {}).get(variant, {})
        cfg = with_overrides(cfg, {**per_task, **per_variant})
    if config_file is not None:
        table = read_toml(config_file, ConfigError, "config file")
        cfg = with_overrides(cfg, table.get("learner", table))
    return with_overrides(cfg, overrides or {})
