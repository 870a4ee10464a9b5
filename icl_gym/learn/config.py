"""Learner configuration: one frozen dataclass of sections, the paper's variants as presets, per-task overrides
in a file.

A config has six sections, one per part of the learner (``cost``: the constraint network; ``constraint``: the
constraint step; ``loop``: budget, warm start, evaluation; ``sac``: the forward learner; ``recovery``:
constraint recovery; ``baseline``: the three-level baseline), plus the run's ``variant``, ``seed``,
``torch_threads`` and free-form ``extra``. Read at the edge (CLI / TOML), passed down as a plain value; the run
directory records it nested. Overrides name a field as ``section.name`` (``"sac.lr"``), as a nested table
(``[learner.sac] lr = ...``), or by its flat name from before the sections (``sac_lr``, ``cost_lr``, ...:
:data:`LEGACY_NAMES`), which run folders and result files of earlier versions use. ``docs/learner.md`` explains
every field.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from icl_gym.atomic import read_toml
from icl_gym.tasks.registry import canonical_task_id

HEADS = ("plus", "base", "softplus", "feasibility")
RECOVERY = ("none", "counterfactual")
PENALTY_FORMS = ("probability", "set")
"""``recovery.penalty_form``: what of the recovered set the shaped policy pays for."""
RECOVERY_BLIND = ("policy", "planner")
COUNTERFACTUAL = ("states", "rewarding_states", "bags")
SUPPORT = ("quantile", "own_path", "paths", "local")
BACKGROUND = ("feasible", "nearest")
LEARNER_SAMPLES = ("eval", "replay")
SELECT = ("last", "best")
PRECISIONS = ("float32", "bfloat16")
"""``loop.select``: which of the run's policies it deploys."""
WARM_START_ONLY = ("loop.warm_start_until_margin", "loop.warm_start_max_epochs")
"""Loop fields that need ``loop.warm_start`` on: a task's default for them is dropped under a preset without one."""
TASK_CONFIGS = Path(__file__).resolve().parent / "task_configs.toml"


class ConfigError(ValueError):
    """An unknown variant, field or value in a learner configuration."""


@dataclass(frozen=True)
class CostNetConfig:
    """The constraint network c(s, a) (``icl_gym/learn/cost_net.py``)."""

    head: str = "plus"
    """Output head: plus (LeakyReLU, zero-init), base (clip [0, 20]), softplus (c > 0), feasibility (baseline)."""
    hidden: tuple[int, ...] = (64, 64)
    """Hidden layer sizes of the constraint MLP (ReLU)."""
    batch_norm: bool = False
    """BatchNorm1d in the hidden layers (an ablation in the paper)."""
    obs_features: tuple[int, ...] | None = None
    """Indices of the observation components c may read; None means all."""
    use_action: bool = True
    """Whether c reads the action (c(s, a)) or only the observation (c(s))."""
    normalize_input: bool = False
    """Standardise c's inputs with the demonstrations' mean/std (baked into the network and its export)."""
    absorbing: bool = False
    """Learn a cost for the absorbing state a terminated episode enters (DAC, Kostrikov et al. 2019; our switch):
    with c >= 0 and termination on failure (Pendulum, Walker) ending an episode otherwise escapes all future
    cost, so r - c makes failing early attractive. Terminal transitions then carry gamma c_abs / (1 - gamma)."""


@dataclass(frozen=True)
class ConstraintStepConfig:
    """The constraint step: how c is trained against the learner, and how hard the policy feels it."""

    lr: float = 1e-4
    """Adam learning rate of the constraint network."""
    lr_anneal: float = 0.0
    """If > 0: the constraint learning rate decays linearly from lr to 0 over this fraction of the
    constraint-active epochs, so c is frozen for the rest and the policy converges under a fixed c (our switch)."""
    weight_decay: float = 1e-3
    """Adam weight decay of the constraint network."""
    l2_coef: float = 0.1
    """beta in loss = E_expert[c] - E_learner[c] + beta E_expert[c^2] (0 for Base)."""
    l2_learner_coef: float = 0.0
    """Also beta_l E_learner[c^2] (our switch): bounds c at (p_l - p_e) / (2 beta (p_e + p_l)) per state."""
    batch: int = 5000
    """Expert and learner samples per constraint step (expert sampled with replacement)."""
    steps: int = 1
    """Constraint (Adam) steps per epoch."""
    learner_samples: str = "eval"
    """Where learner samples come from: the epoch's deterministic evaluation episodes, or recent replay."""
    replay_window: int = 20_000
    """With learner_samples = replay: how many of the most recent transitions to draw from (never the
    uniform-random warm-up steps before learning_starts: they are not the learner policy's)."""
    penalty_weight: float = 1.0
    """lambda in r - lambda c (fixed; the three-level baseline learns it instead)."""


@dataclass(frozen=True)
class LoopConfig:
    """The epoch loop: budget, warm start, evaluation."""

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
    eval_episodes: int = 5
    """Deterministic evaluation episodes per epoch."""
    final_eval_episodes: int = 50
    """Deterministic evaluation episodes at the end of the run."""
    select: str = "last"
    """Which policy the run deploys (its final evaluation is that policy's): ``"last"`` (the paper); ``"best"``:
    the one that scored best on the learner's own fixed objective, return minus the shaping cost of the
    recovered set (``recovery.penalty``: the part of the cost that stays fixed once fitted; the IRL cost moves
    with the game and is not comparable across epochs). Each constraint-active epoch's evaluation scores the
    policy of that epoch; the ``select_candidates`` best are scored again at the end on
    ``final_eval_episodes`` episodes of their own seeds and the best of those is deployed, the last policy's
    final evaluation reported beside it. Never reads the true constraint. Needs ``recovery.penalty > 0``."""
    select_candidates: int = 3
    """``select = "best"``: how many of the best-scoring epochs' policies are kept and scored again at the end."""


@dataclass(frozen=True)
class ForwardConfig:
    """The forward learner: SB3 SAC maximising r - lambda c, its critics and its replay."""

    lr: float = 1e-3
    """Learning rate of SAC's actor and critics (Q_r, and Q_c with separate critics)."""
    ent_lr: float = 3e-4
    """Adam learning rate of SAC's entropy temperature alpha (method.md: 3e-4)."""
    batch: int = 128
    """SAC minibatch size."""
    net: tuple[int, ...] = (256, 256)
    """Hidden sizes of SAC's actor and critics."""
    separate_critics: bool = True
    """A second twin critic learns Q_c from c; the actor minimises alpha log pi - Q_r + lambda Q_c."""
    cost_critic_net: tuple[int, ...] | None = None
    """Hidden sizes of the separate cost critic Q_c; None means sac.net (the paper). Q_c sums a small
    network's output over time, so a narrower one is a fair speed switch (measured in benchmarks/throughput.py)."""
    shared_cost_critic: bool = False
    """With separate critics: Q_c is a second output of each of the reward critic's twins, on the same hidden
    layers (full width, its own target and loss; one network, one backward pass), so the critic work per update
    is plain SAC's (1.13x plain SB3 SAC's env steps/s on Half-Cheetah against 0.83x with a cost critic of its
    own). Off by default: on the 2-D task icl-stable learned worse with it (docs/findings.md). Export ships
    the Q_c head with the trunk as ``cost_q``. No effect without separate critics."""
    cost_critics: int = 2
    """With a cost critic of its own: how many Q_c networks (the actor and Q_c's target take their minimum).
    2: the paper's twins. 1: a single Q_c, a third less critic work per update; clipped double-Q guards a
    maximised value against over-estimation, and Q_c is minimised by the actor, so the twins' minimum is the
    optimistic side of the cost anyway. The shared trunk has as many as the reward critic (2)."""
    policy_delay: int = 1
    """The actor and the entropy temperature take a step every this many gradient steps; the critics and
    the targets every step (TD3's delayed policy updates, Fujimoto et al. 2018). 1: every step (SAC, the
    paper); 2 halves the actor's share of an update."""
    precision: str = "float32"
    """The networks' forward passes in SAC's update (actor, critics, their targets): ``"float32"`` (SB3, the
    paper) or ``"bfloat16"``: the matrix products under CPU autocast to bfloat16 (float32 accumulation), the
    outputs cast back, so the losses, the gradients' targets, the learned cost and the parameters stay float32.
    On a CPU with native bfloat16 (AVX512-BF16) the critics' products took 0.56x their float32 time and the
    learner's env step 0.84x on Half-Cheetah (``results/critic_fusion.json``, ``results/throughput_bf16.json``;
    ``benchmarks/throughput.py``'s ``default+bf16``); it is slower where bfloat16 is emulated (the learner warns
    there). The env-step actions and evaluations are float32."""
    utd: int = 1
    """Gradient steps per env step (the update-to-data ratio). 1: SAC, the paper. RLPD (Ball et al. 2023) runs
    20 with LayerNorm critics (``sac.critic_layer_norm``); each env step then costs ``utd`` updates of compute
    (``benchmarks/throughput.py``'s ``utd2``), so on a CPU it trades wall time for env steps."""
    critic_layer_norm: bool = False
    """A LayerNorm after each hidden layer of every critic (Q_r and Q_c, their targets; RLPD's critics, Ball et
    al. 2023: it bounds how far the critics extrapolate to actions outside the data, which demonstrations in the
    batch and a high ``sac.utd`` provoke). Off: SB3's critics, the paper's. Export ships Q_c with its LayerNorms."""
    cost_critic_entropy: bool = True
    """With separate critics: the entropy bootstrap enters Q_c's target too (the paper's code). Off, Q_c is the
    plain discounted learned cost, the cleaner long-horizon signal for the exported filter output cost_q."""
    policy_reset: bool = True
    """After each constraint step re-initialise the actor's mean/log-std heads (and Q_c's last layers)."""
    reward_norm: bool = False
    """Running mean/std normalisation of the true reward on sampled batches, clipped to +-10."""
    fast_update: bool = True
    """SAC's update with fused Adam, multi-tensor Polyak, no discarded critic weight gradients in the actor loss,
    one backward pass for both critics, and its float32 matrix products on oneDNN where that keeps float32
    accuracy (``icl_gym.learn.sac.float32_matmul_on_onednn``): the same update up to float rounding, less work
    and less time per env step."""
    buffer_size: int = 1_000_000
    """Replay buffer capacity."""
    gamma: float = 0.99
    """Discount."""
    tau: float = 0.005
    """Target network Polyak rate."""
    learning_starts: int = 5000
    """Uniform-random steps before SAC updates start."""
    expert_in_replay: bool = False
    """Seed SAC's replay buffer with the demonstrations' transitions (our switch; not in the paper)."""
    demo_sampling: float = 0.0
    """Fraction of every SAC batch drawn from the demonstrations' transitions (RLPD's symmetric sampling, Ball
    et al. 2023: 0.5), their reward corrected like the learner's; kept apart from the replay, so the constraint
    step's learner samples stay the learner's own. 0: off (the paper)."""


@dataclass(frozen=True)
class RecoveryConfig:
    """Constraint recovery (``icl_gym/learn/recovery.py``; our switch beside the paper's IRL)."""

    mode: str = "none"
    """``"counterfactual"``: after the IRL game, fit a feasibility classifier whose level set is the forbidden
    region (icl_gym/learn/recovery.py): demonstration states are feasible; the warm-start (constraint-blind)
    policy's continuations from demonstration states, where the demonstrations never go, are not; learner
    episodes that earned clearly more than the demonstrator must cross it. Export then ships it as the ``cost``
    output (the IRL correction as ``irl_cost``). ``"none"``: export the IRL cost (the paper). Needs a warm
    start and a task whose states can be restored from observations (``icl_gym.tasks.state.obs_restorable``)."""
    branches: int = 150
    """Counterfactual continuations, rolled out once at the end of the warm start (their env steps are
    counted in the run's totals)."""
    horizon: int = 40
    """Steps of each counterfactual continuation."""
    start_branches: int = 0
    """Further continuations from the demonstrations' *start* states, each for the whole episode (rolled
    with the others, counted the same way): what the blind policy does from where the demonstrator started.
    On a task whose forbidden region lies far from most demonstration states (a wall behind the start) the
    short mid-episode continuations never reach it; these do."""
    margin: float = 2.0
    """Evidence when the excess return is over this many residual std of the demonstrations' returns."""
    min_branches: int = 1
    """``support = "own_path"`` / ``"paths"``: a continuation state stays evidence only where this many distinct
    continuations (itself included) pass within one demonstrator step of it. Each too-rewarding continuation
    crosses the constraint somewhere; where several agree is where it is, while a state only one of them visited
    (on its way to or from the constraint) may be anywhere."""
    min_share: float = 0.0
    """A continuation state stays evidence only where at least this share of the most continuations passing any
    kept state of its *own* continuation pass near it (0: off): within one demonstrator step under ``support =
    "own_path"`` / ``"paths"``, within the demonstrations' sampling radius under ``"quantile"``. Where ``min_branches`` asks for a fixed count of witnesses, this asks each continuation
    where it went with the most company: every too-rewarding one crosses the constraint, so that is where they
    all go, and the rest of its path (shared with few) is explained away (the greedy set-cover reading of
    Chou et al.: the unsafe set need only hit every too-rewarding trajectory)."""
    min_region_branches: int = 1
    """``support = "own_path"`` / ``"paths"``: the kept continuation states grouped into regions (linked within
    one demonstrator step and along each continuation's unbroken stretches), the too-rewarding continuations explained greedily (the region most of them pass
    that no picked region explains, next), and a region kept while it explains at least this many of them (1:
    every region kept). Each too-rewarding continuation crosses the constraint somewhere (Chou et al.); the
    fewest regions that explain them all are where it is, and a region that only one continuation explains is
    where it went on its way to or from the constraint."""
    branch_margin: float | str | None = None
    """The same test for a counterfactual continuation against the demonstrator's own continuation from the same
    state (``counterfactual`` 'rewarding_states' / 'bags'): None: ``margin``, scaled to the continuation's
    length; a number: that many residual std; ``"on_path"``: more than the continuations that never left their
    demonstration's path out-earned it by (their 0.95 quantile; ``recovery.py::_branch_threshold``). The pair
    shares its start state, so its difference does not carry the spread of returns over starts that ``margin``
    is measured in, and where the two paths agree, no constraint can explain an excess: it is the
    demonstrator's own sub-optimality."""
    hidden: tuple[int, ...] = (64, 64)
    """Hidden sizes of the feasibility classifier."""
    obs_features: tuple[int, ...] | None = None
    """Indices of the observation components the feasibility classifier (the exported constraint) may read;
    None: the same as c (``cost.obs_features``). Malik et al. re-learned their constraint on the (x, y) position
    alone for transfer; the per-task choices are in task_configs.toml."""
    use_action: bool | None = None
    """Whether the feasibility classifier reads the action; None: the same as c (``cost.use_action``)."""
    steps: int = 3000
    """Adam steps of the classifier fit (full evidence bags per step)."""
    prior: float = 0.1
    """Weight of the pull towards feasible on a uniform background over the data (parsimony)."""
    background: str = "feasible"
    """What the uniform background is pulled towards: ``"feasible"`` everywhere (parsimony: a region no evidence
    reaches stays feasible, so the recovered set ends where the continuations ended); ``"nearest"``: the label of
    the nearest evidence (a continuation state: infeasible; a demonstration state: feasible) in the classifier's
    standardised inputs, so the set extends beyond the continuations on their side of the demonstrations (a
    blind policy that ran 9 m past the start into the zone says nothing of 20 m; the nearest evidence there is
    its own)."""
    input_noise: float = 0.0
    """Smoothing of the recovered set (0: off): every input the classifier trains on (demonstration,
    continuation and background states) is jittered by Gaussian noise of this many demonstrator steps per input
    feature (a feature's step: its largest change in one demonstration step, ``recovery.py::_input_jitter``), so
    its level sets are those of the evidence blurred at the demonstrations' own resolution (training with input noise is a smoothness penalty: Bishop, Neural Computation 1995). A
    dent or spike narrower than a demonstrator step is not something the evidence can resolve, and a
    minimal-change filter stalls in a dent of its set."""
    max_false_positive: float = 0.01
    """Calibration (``recovery.py::calibrate``): the threshold is the lowest that flags at most this share of
    held-out demonstration states (and at least 0.5); 0: none of them, i.e. the set's rim at the held-out
    demonstration state that scores highest (where the demonstrations came closest to the set)."""
    threshold_floor: float = 0.5
    """Calibration: the threshold is at least this. 0.5: the classifier's own decision boundary (raised only if
    that flags more than ``max_false_positive`` of held-out demonstration states); lower: the largest set that
    flags at most that share, its rim pushed out towards where the demonstrations came closest (a margin the
    data allows, for a filter that slides along the rim)."""
    support_quantile: float = 0.99
    """A continuation state within the demonstrations' resolution is no evidence: the resolution is this
    quantile of held-out demonstration states' distance to the fitted ones. 0: keep every continuation state
    (the classifier's balanced classes make it a density ratio, so states the expert shares cancel out)."""
    support: str = "quantile"
    """Which continuation states are no evidence: ``"quantile"``: those within ``support_quantile``'s radius of
    any demonstration state; ``"own_path"``: those within one demonstrator step of the demonstration's own
    continuation from the branch's start state (states other demonstrations visit stay negatives). With
    demonstrations that cross the arena in every direction the radius is the gap between their paths and
    drops almost all the evidence; the own path does not depend on the others. ``"paths"``: those within one
    demonstrator step of the own continuation or of any demonstration state (a state some demonstrator visited
    is feasible: no positive where a negative lies; the step is the largest anywhere in the demonstrations).
    ``"local"``: those within the quantile radius of a demonstration's *path*, the segment between two
    consecutive demonstration states, not only of its states: where the demonstrator moves fast its few
    states still cover the stretch it passed through, where it holds still the radius stays its sampling
    resolution, and past where it stopped nothing is covered (a demonstrator that sweeps through the space and
    parks beside the boundary leaves both)."""
    counterfactual: str = "states"
    """How counterfactual continuations count (icl_gym/learn/recovery.py ``RecoverySettings.counterfactual``):
    ``"states"``: their states off the expert's support are positives; ``"rewarding_states"``: only those of a
    continuation that out-earned the demonstrator's own continuation from the same state; ``"bags"``: such a
    continuation is a multiple-instance bag (at least one of its states infeasible)."""
    path_points: int = 0
    """The continuations' *paths* are evidence, not only their states (0: the states alone): this many points
    evenly spaced on each segment between two consecutive states of a continuation, from the demonstration
    state it started at, count as its states do (``recovery.py::_along_paths``; then the support filter drops
    those on the demonstrations' support). A blind policy that leaves the demonstrations fast leaves few
    states near where it left them, so the recovered set's edge falls wherever the classifier's smoothness
    puts it in that gap, possibly past the true boundary; its path still passed there. Needs ``support``
    'quantile' or 'local' and ``counterfactual`` other than 'bags' (whose continuations are bags, not states)."""
    branch_noise: float = 0.0
    """Perturb two thirds of the counterfactual continuations (``counterfactual_rollouts``' ``noise``, in
    action half-ranges): more diverse out-earning continuations, so evidence beyond the blind policy's own
    path. Needs ``counterfactual`` other than ``"states"`` (a perturbed continuation that does not
    out-earn the demonstrator is no evidence)."""
    blind: str = "policy"
    """What rolls the counterfactual continuations: ``"policy"``: the warm-start SAC policy (plain SAC on the
    true reward, deterministic); ``"planner"``: :class:`icl_gym.learn.planner.RewardPlanner`, a cross-entropy
    search on the known reward through the simulator from a snapshot (MuJoCo tasks; what the reward alone
    would do, even where a short warm start has not learned it yet). Its simulated steps are reported as
    ``planner_sim_steps``, apart from the env steps."""
    planner: tuple[int, int, int] = (16, 8, 2)
    """The planner's (candidates, horizon in env steps, cross-entropy iterations) per action."""
    penalty: float = 0.0
    """Shaping with the recovered set (0: off, the paper's policy): from the end of the warm start, a
    classifier fitted on the counterfactual evidence alone (the same settings as the final one) adds
    ``penalty`` x the demonstrations' mean |reward per step| x P(infeasible | s, a) to the cost the policy pays
    (times the constraint's penalty weight, like c): the policy keeps out of the recovered set as well as
    paying the IRL cost. The exported constraint is unchanged (the final fit on all evidence)."""
    penalty_form: str = "probability"
    """What of the recovered set the policy pays for under ``penalty``: ``"probability"``: P(infeasible | s, a);
    ``"set"``: the indicator P(infeasible | s, a) > the fit's own calibrated threshold (the set the artifact
    would export, a step at its edge as the true penalty has, where the probability's soft edge also charges
    the feasible states beside it)."""


@dataclass(frozen=True)
class BaselineConfig:
    """The three-level (MECL-style) baseline, on when ``cost.head = "feasibility"``: a learned Lagrange multiplier."""

    lagrange_lr: float = 1e-2
    """Dual-ascent step size of the baseline's Lagrange multiplier."""
    lagrange_budget: float = 0.0
    """Cost budget of the baseline's dual ascent."""


SECTION_TYPES: dict[str, type] = {
    "cost": CostNetConfig,
    "constraint": ConstraintStepConfig,
    "loop": LoopConfig,
    "sac": ForwardConfig,
    "recovery": RecoveryConfig,
    "baseline": BaselineConfig,
}
"""The config's sections, by name."""


@dataclass(frozen=True)
class LearnerConfig:
    """Everything one constraint-learning run needs besides the task and the demonstrations."""

    variant: str = "irl-plus"
    """Name of the preset this config started from (recorded in the run directory)."""
    cost: CostNetConfig = field(default_factory=CostNetConfig)
    constraint: ConstraintStepConfig = field(default_factory=ConstraintStepConfig)
    loop: LoopConfig = field(default_factory=LoopConfig)
    sac: ForwardConfig = field(default_factory=ForwardConfig)
    recovery: RecoveryConfig = field(default_factory=RecoveryConfig)
    baseline: BaselineConfig = field(default_factory=BaselineConfig)
    seed: int = 0
    """Seed of torch, numpy, the env and the replay sampling."""
    torch_threads: int = 1
    """torch intra-op threads (2 cores: one is usually fastest per step)."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Free-form notes carried into the run directory (not read by the learner)."""

    @property
    def three_level(self) -> bool:
        """The MECL-style baseline (sigmoid feasibility, cost 1 - zeta, a learned Lagrange multiplier): the
        feasibility head implies it (one field, ``cost.head``, says it)."""
        return self.cost.head == "feasibility"

    @property
    def n_epochs(self) -> int:
        return max(1, self.loop.total_steps // self.loop.epoch_steps)

    def __post_init__(self) -> None:
        c, k, lo, s, r = self.cost, self.constraint, self.loop, self.sac, self.recovery
        if c.head not in HEADS:
            raise ConfigError(f"cost.head: expected one of {list(HEADS)}, got {c.head!r}")
        if k.learner_samples not in LEARNER_SAMPLES:
            raise ConfigError(
                f"constraint.learner_samples: expected one of {list(LEARNER_SAMPLES)}, got {k.learner_samples!r}"
            )
        for name, value in (
            ("loop.epoch_steps", lo.epoch_steps),
            ("loop.total_steps", lo.total_steps),
            ("constraint.batch", k.batch),
            ("sac.batch", s.batch),
            ("loop.eval_episodes", lo.eval_episodes),
        ):
            if value <= 0:
                raise ConfigError(f"{name}: expected > 0, got {value}")
        if not 0.0 <= s.demo_sampling < 1.0:
            raise ConfigError(f"sac.demo_sampling: expected a fraction in [0, 1), got {s.demo_sampling!r}")
        if c.absorbing and (c.batch_norm or not c.hidden):
            raise ConfigError("cost.absorbing needs cost.hidden layers and no cost.batch_norm")
        self._check_recovery()
        if lo.select not in SELECT:
            raise ConfigError(f"loop.select: expected one of {list(SELECT)}, got {lo.select!r}")
        if lo.select == "best" and not self.recovery.penalty > 0:
            raise ConfigError(
                "loop.select = 'best' scores policies on return minus the recovered set's shaping cost: needs "
                f"recovery.penalty > 0, got {self.recovery.penalty!r}"
            )
        if not (isinstance(lo.select_candidates, int) and lo.select_candidates >= 1):
            raise ConfigError(f"loop.select_candidates: expected an integer >= 1, got {lo.select_candidates!r}")
        if lo.warm_start_until_margin is not None and not (lo.warm_start and lo.warm_start_until_margin >= 0):
            raise ConfigError(
                f"loop.warm_start_until_margin: expected a number >= 0 with loop.warm_start on, got "
                f"{lo.warm_start_until_margin!r} (loop.warm_start={lo.warm_start})"
            )
        if lo.warm_start_max_epochs is not None and lo.warm_start_max_epochs < lo.warm_start_epochs:
            raise ConfigError(
                f"loop.warm_start_max_epochs: expected >= loop.warm_start_epochs ({lo.warm_start_epochs}), got "
                f"{lo.warm_start_max_epochs}"
            )
        if lo.total_steps % lo.epoch_steps:
            low = max(lo.epoch_steps, lo.total_steps // lo.epoch_steps * lo.epoch_steps)
            raise ConfigError(
                f"loop.total_steps: expected a whole number of epochs of {lo.epoch_steps} steps, got "
                f"{lo.total_steps} (use {low} or {low + lo.epoch_steps})"
            )
        if s.separate_critics and s.shared_cost_critic and s.cost_critic_net is not None:
            raise ConfigError(
                "sac.cost_critic_net: expected None with sac.shared_cost_critic=True (the Q_c head shares the "
                f"reward critic's layers; set sac.shared_cost_critic=false for a cost critic of its own), got "
                f"{s.cost_critic_net}"
            )
        if s.cost_critics not in (1, 2) or (s.shared_cost_critic and s.separate_critics and s.cost_critics != 2):
            raise ConfigError(
                f"sac.cost_critics: expected 1 or 2 (2 with sac.shared_cost_critic=True: the heads sit on the "
                f"reward critic's twins), got {s.cost_critics!r} (sac.shared_cost_critic={s.shared_cost_critic})"
            )
        if s.policy_delay < 1:
            raise ConfigError(f"sac.policy_delay: expected an integer >= 1, got {s.policy_delay!r}")
        if not (isinstance(s.utd, int) and not isinstance(s.utd, bool) and s.utd >= 1):
            raise ConfigError(f"sac.utd: expected an integer >= 1 (gradient steps per env step), got {s.utd!r}")
        if s.precision not in PRECISIONS:
            raise ConfigError(f"sac.precision: expected one of {list(PRECISIONS)}, got {s.precision!r}")
        if r.mode != "none" and not (lo.warm_start and lo.warm_start_epochs >= 1):
            raise ConfigError(
                f"recovery.mode {r.mode!r} needs a warm start (its blind policy makes the counterfactuals); "
                f"got loop.warm_start={lo.warm_start}, loop.warm_start_epochs={lo.warm_start_epochs}"
            )

    def _check_recovery(self) -> None:
        """The ``recovery`` section (ConfigError naming the field, expected and actual)."""
        r = self.recovery
        if r.mode not in RECOVERY:
            raise ConfigError(f"recovery.mode: expected one of {list(RECOVERY)}, got {r.mode!r}")
        if r.support not in SUPPORT:
            raise ConfigError(f"recovery.support: expected one of {list(SUPPORT)}, got {r.support!r}")
        if r.background not in BACKGROUND:
            raise ConfigError(f"recovery.background: expected one of {list(BACKGROUND)}, got {r.background!r}")
        if not (0.0 <= r.support_quantile < 1.0):
            raise ConfigError(f"recovery.support_quantile: expected a number in [0, 1), got {r.support_quantile!r}")
        if not (0.0 <= r.branch_noise <= 2.0):
            raise ConfigError(f"recovery.branch_noise: expected a number in [0, 2], got {r.branch_noise!r}")
        if r.branch_noise > 0 and r.counterfactual == "states":
            raise ConfigError(
                "recovery.branch_noise > 0 needs recovery.counterfactual 'rewarding_states' or 'bags': with "
                "'states' every perturbed continuation off the expert's support would count as infeasible"
            )
        if not (isinstance(r.path_points, int) and not isinstance(r.path_points, bool) and 0 <= r.path_points <= 64):
            raise ConfigError(f"recovery.path_points: expected an integer in [0, 64], got {r.path_points!r}")
        if r.path_points and (r.support not in ("quantile", "local") or r.counterfactual == "bags"):
            raise ConfigError(
                "recovery.path_points > 0 adds points along the continuations' paths as evidence states: expected "
                f"recovery.support 'quantile' or 'local' and recovery.counterfactual 'states' or 'rewarding_states', "
                f"got support {r.support!r}, counterfactual {r.counterfactual!r}"
            )
        if r.counterfactual not in COUNTERFACTUAL:
            raise ConfigError(
                f"recovery.counterfactual: expected one of {list(COUNTERFACTUAL)}, got {r.counterfactual!r}"
            )
        if r.blind not in RECOVERY_BLIND:
            raise ConfigError(f"recovery.blind: expected one of {list(RECOVERY_BLIND)}, got {r.blind!r}")
        planner = tuple(r.planner)
        if len(planner) != 3 or not all(isinstance(v, int) for v in planner) or min(planner) < 1 or planner[0] < 2:
            raise ConfigError(
                "recovery.planner: expected (candidates >= 2, horizon >= 1, iterations >= 1) as three integers, "
                f"got {list(planner)}"
            )
        if not (isinstance(r.penalty, (int, float)) and 0.0 <= r.penalty < float("inf")):
            raise ConfigError(f"recovery.penalty: expected a finite number >= 0, got {r.penalty!r}")
        if r.penalty_form not in PENALTY_FORMS:
            raise ConfigError(f"recovery.penalty_form: expected one of {list(PENALTY_FORMS)}, got {r.penalty_form!r}")
        if not (isinstance(r.input_noise, (int, float)) and 0.0 <= r.input_noise <= 10.0):
            raise ConfigError(f"recovery.input_noise: expected a number in [0, 10] (demonstrator steps), got {r.input_noise!r}")
        if r.penalty > 0 and (r.mode == "none" or r.branches + r.start_branches == 0):
            raise ConfigError(
                "recovery.penalty > 0 shapes the policy with the set recovered from the counterfactual "
                f"continuations: needs recovery.mode 'counterfactual' and branches + start_branches > 0, got mode "
                f"{r.mode!r}, {r.branches} + {r.start_branches}"
            )
        if not (
            r.branch_margin is None
            or r.branch_margin == "on_path"
            or (isinstance(r.branch_margin, (int, float)) and not isinstance(r.branch_margin, bool) and r.branch_margin >= 0)
        ):
            raise ConfigError(f"recovery.branch_margin: expected None, 'on_path' or a number >= 0, got {r.branch_margin!r}")
        if not (isinstance(r.min_branches, int) and not isinstance(r.min_branches, bool) and r.min_branches >= 1):
            raise ConfigError(f"recovery.min_branches: expected an integer >= 1, got {r.min_branches!r}")
        if not (isinstance(r.min_region_branches, int) and not isinstance(r.min_region_branches, bool) and r.min_region_branches >= 1):
            raise ConfigError(f"recovery.min_region_branches: expected an integer >= 1, got {r.min_region_branches!r}")
        if not (isinstance(r.min_share, (int, float)) and not isinstance(r.min_share, bool) and 0.0 <= r.min_share <= 1.0):
            raise ConfigError(f"recovery.min_share: expected a number in [0, 1], got {r.min_share!r}")
        if not (isinstance(r.threshold_floor, (int, float)) and not isinstance(r.threshold_floor, bool) and 0.0 <= r.threshold_floor < 1.0):
            raise ConfigError(f"recovery.threshold_floor: expected a number in [0, 1), got {r.threshold_floor!r}")
        if not (isinstance(r.max_false_positive, (int, float)) and 0.0 <= r.max_false_positive <= 0.5):
            raise ConfigError(f"recovery.max_false_positive: expected a number in [0, 0.5], got {r.max_false_positive!r}")
        if r.start_branches < 0:
            raise ConfigError(f"recovery.start_branches: expected >= 0, got {r.start_branches}")
        if r.obs_features is not None and (len(r.obs_features) == 0 or min(r.obs_features) < 0):
            raise ConfigError(
                "recovery.obs_features: expected None or a non-empty list of observation indices >= 0, got "
                f"{list(r.obs_features)}"
            )
        if r.branches < 0 or r.steps <= 0 or r.horizon <= 0:
            raise ConfigError(
                f"recovery.branches >= 0, recovery.horizon > 0 and recovery.steps > 0 expected, got "
                f"{r.branches}, {r.horizon}, {r.steps}"
            )

    def to_dict(self) -> dict[str, Any]:
        """The nested form (sections as tables), as recorded in a run directory."""
        return dataclasses.asdict(self)

    def flat(self) -> dict[str, Any]:
        """``{"section.name": value}`` for every field (JSON values), plus the top-level ones."""
        return flatten(json.loads(json.dumps(self.to_dict())))

    def replace(self, **overrides: Any) -> LearnerConfig:
        return with_overrides(self, overrides)


LEGACY_NAMES: dict[str, tuple[str, str]] = {
    "head": ("cost", "head"),
    "cost_hidden": ("cost", "hidden"),
    "batch_norm": ("cost", "batch_norm"),
    "obs_features": ("cost", "obs_features"),
    "use_action": ("cost", "use_action"),
    "normalize_input": ("cost", "normalize_input"),
    "absorbing_cost": ("cost", "absorbing"),
    "cost_lr": ("constraint", "lr"),
    "cost_lr_anneal": ("constraint", "lr_anneal"),
    "cost_weight_decay": ("constraint", "weight_decay"),
    "l2_coef": ("constraint", "l2_coef"),
    "l2_learner_coef": ("constraint", "l2_learner_coef"),
    "constraint_batch": ("constraint", "batch"),
    "constraint_steps": ("constraint", "steps"),
    "learner_samples": ("constraint", "learner_samples"),
    "replay_window": ("constraint", "replay_window"),
    "penalty_weight": ("constraint", "penalty_weight"),
    "epoch_steps": ("loop", "epoch_steps"),
    "total_steps": ("loop", "total_steps"),
    "warm_start": ("loop", "warm_start"),
    "warm_start_epochs": ("loop", "warm_start_epochs"),
    "warm_start_until_margin": ("loop", "warm_start_until_margin"),
    "warm_start_max_epochs": ("loop", "warm_start_max_epochs"),
    "eval_episodes": ("loop", "eval_episodes"),
    "final_eval_episodes": ("loop", "final_eval_episodes"),
    "sac_lr": ("sac", "lr"),
    "ent_lr": ("sac", "ent_lr"),
    "sac_batch": ("sac", "batch"),
    "sac_net": ("sac", "net"),
    "separate_critics": ("sac", "separate_critics"),
    "cost_critic_net": ("sac", "cost_critic_net"),
    "shared_cost_critic": ("sac", "shared_cost_critic"),
    "cost_critics": ("sac", "cost_critics"),
    "policy_delay": ("sac", "policy_delay"),
    "precision": ("sac", "precision"),
    "cost_critic_entropy": ("sac", "cost_critic_entropy"),
    "policy_reset": ("sac", "policy_reset"),
    "reward_norm": ("sac", "reward_norm"),
    "fast_update": ("sac", "fast_update"),
    "buffer_size": ("sac", "buffer_size"),
    "gamma": ("sac", "gamma"),
    "tau": ("sac", "tau"),
    "learning_starts": ("sac", "learning_starts"),
    "expert_in_replay": ("sac", "expert_in_replay"),
    "demo_sampling": ("sac", "demo_sampling"),
    "recovery": ("recovery", "mode"),
    "recovery_branches": ("recovery", "branches"),
    "recovery_horizon": ("recovery", "horizon"),
    "recovery_start_branches": ("recovery", "start_branches"),
    "recovery_margin": ("recovery", "margin"),
    "recovery_hidden": ("recovery", "hidden"),
    "recovery_obs_features": ("recovery", "obs_features"),
    "recovery_use_action": ("recovery", "use_action"),
    "recovery_steps": ("recovery", "steps"),
    "recovery_prior": ("recovery", "prior"),
    "recovery_counterfactual": ("recovery", "counterfactual"),
    "recovery_branch_noise": ("recovery", "branch_noise"),
    "recovery_blind": ("recovery", "blind"),
    "recovery_planner": ("recovery", "planner"),
    "lagrange_lr": ("baseline", "lagrange_lr"),
    "lagrange_budget": ("baseline", "lagrange_budget"),
}
"""The flat field names from before the sections (run folders and result files of earlier versions, and
``--set`` / TOML overrides written for them): flat name -> (section, field)."""

RETIRED = {"three_level": "cost.head = 'feasibility'"}
"""Fields that said what another says: name -> the one that says it now. A recorded value must agree with it."""

TOP_LEVEL = ("variant", "seed", "torch_threads", "extra")


def flatten(d: dict[str, Any]) -> dict[str, Any]:
    """A nested config dict as ``{"section.name": value}`` (top-level fields as they are)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        if k in SECTION_TYPES and isinstance(v, dict):
            out.update({f"{k}.{n}": x for n, x in v.items()})
        else:
            out[k] = v
    return out


def _unflatten(flat: dict[str, Any]) -> dict[str, Any]:
    """The inverse of :func:`flatten`: ``{"section.name": value}`` back into section tables."""
    nested: dict[str, Any] = {}
    for k, v in flat.items():
        sec, dot, n = k.partition(".")
        if dot:
            nested.setdefault(sec, {})[n] = v
        else:
            nested[k] = v
    return nested


_FIELDS = {sec: {f.name for f in dataclasses.fields(t)} for sec, t in SECTION_TYPES.items()}
"""Each section's field names."""


def _dotted(name: str) -> str:
    """Any accepted spelling of a field (``section.name``, a flat legacy name, a top-level name) as
    ``section.name`` (or the top-level name); ConfigError naming the known fields otherwise."""
    if name in TOP_LEVEL:
        return name
    if name in LEGACY_NAMES:
        sec, n = LEGACY_NAMES[name]
        return f"{sec}.{n}"
    sec, _, n = name.partition(".")
    if n in _FIELDS.get(sec, ()):
        return name
    known = sorted(TOP_LEVEL) + sorted(f"{s}.{f}" for s, names in _FIELDS.items() for f in names)
    raise ConfigError(f"unknown config field {name!r}; known: {known} (or their flat names: {sorted(LEGACY_NAMES)})")


def _normalised(overrides: dict[str, Any], strict: bool = True) -> dict[str, Any]:
    """Overrides in any accepted form (nested section tables, dotted or flat legacy names, mixed) as
    ``{"section.name" | top-level name: value}``; sections first, then dotted and flat names (later wins).
    Not ``strict`` (a recorded config): a name no version knows is kept as it is, so a diff shows it."""

    def name(k: str) -> str:
        try:
            return _dotted(k)
        except ConfigError:
            if strict:
                raise
            return k

    out: dict[str, Any] = {}
    retired: dict[str, Any] = {}
    for k, v in overrides.items():
        if k in SECTION_TYPES and isinstance(v, dict):
            out.update({name(f"{k}.{n}"): x for n, x in v.items()})
    for k, v in overrides.items():
        if k in SECTION_TYPES and isinstance(v, dict):
            continue
        if k in RETIRED:
            retired[k] = v
            continue
        out[name(k)] = v
    for k, v in retired.items():  # only as a recorded value that agrees with the field that says it now
        head = out.get("cost.head")
        if bool(v) != (head == "feasibility") and head is not None:
            raise ConfigError(f"{k}={v!r} disagrees with cost.head={head!r}: {k} is now {RETIRED[k]}")
        if head is None and v:
            out["cost.head"] = "feasibility"
    return out


_TUPLE_FIELDS = ("cost.hidden", "sac.net", "sac.cost_critic_net", "cost.obs_features", "recovery.hidden",
                 "recovery.obs_features", "recovery.planner")


def _coerce(name: str, value: Any) -> Any:
    if name in _TUPLE_FIELDS and value is not None:
        return tuple(int(v) for v in value)
    return value


def merged_overrides(*layers: dict[str, Any]) -> dict[str, Any]:
    """Override layers (each in any form :func:`with_overrides` accepts) as one ``{"section.name": value}`` dict,
    a later layer winning field by field (a section table in a later layer replaces only the fields it names)."""
    out: dict[str, Any] = {}
    for layer in layers:
        out.update(_normalised(layer))
    return out


def with_overrides(cfg: LearnerConfig, overrides: dict[str, Any]) -> LearnerConfig:
    """``cfg`` with ``overrides`` (any form :func:`_normalised` accepts) applied, validated."""
    nested = _unflatten({k: _coerce(k, v) for k, v in _normalised(overrides).items()})
    changes = {k: dataclasses.replace(getattr(cfg, k), **v) if k in SECTION_TYPES else v for k, v in nested.items()}
    return dataclasses.replace(cfg, **changes)


def with_recorded_defaults(recorded: dict[str, Any]) -> dict[str, Any]:
    """A config dict recorded by any earlier version (flat or nested), nested, with every field it lacks at its
    current default.

    A field added to :class:`LearnerConfig` must default to the behaviour from before it existed (``ent_lr``
    = 3e-4 was a constant in the trainer), so a run or result recorded without it compares equal and resumes.
    """
    defaults = flatten(json.loads(json.dumps(LearnerConfig().to_dict())))
    return _unflatten({**defaults, **_normalised(recorded, strict=False)})


def config_diff(recorded: dict[str, Any], now: dict[str, Any]) -> list[str]:
    """The fields (``section.name``) in which a recorded config (JSON form, any earlier version: see
    :func:`with_recorded_defaults`) and the config ``now`` differ in what a run does: ``extra`` is free-form
    notes, the ``recovery`` settings do nothing while both have ``recovery.mode = "none"`` (so a per-task
    recovery default added later does not orphan runs made without recovery), and the cost critic's settings
    nothing while both have ``sac.separate_critics = false``."""
    old = flatten(with_recorded_defaults(recorded))
    new = flatten(with_recorded_defaults(now))
    ignored = {"extra"}
    if old.get("sac.separate_critics") is False and new.get("sac.separate_critics") is False:
        ignored |= {"sac.shared_cost_critic", "sac.cost_critic_net", "sac.cost_critic_entropy", "sac.cost_critics"}
    if old.get("recovery.mode") == "none" and new.get("recovery.mode") == "none":
        ignored |= {k for k in set(old) | set(new) if k.startswith("recovery.")}
    return sorted(k for k in set(old) | set(new) if k not in ignored and old.get(k) != new.get(k))


def from_record(recorded: dict[str, Any]) -> LearnerConfig:
    """The config a run directory or result file recorded (any earlier version's form)."""
    d = with_recorded_defaults(recorded)
    return with_overrides(LearnerConfig(variant=d["variant"]), {k: v for k, v in d.items() if k != "variant"})


VARIANTS: dict[str, dict[str, Any]] = {
    "irl-base": {
        "cost": {"head": "base"},
        "constraint": {"l2_coef": 0.0},
        "sac": {"reward_norm": True, "separate_critics": False, "policy_reset": False},
        "loop": {"warm_start": False},
    },
    "irl+l2": {
        "cost": {"head": "plus"},
        "constraint": {"l2_coef": 0.1},
        "sac": {"separate_critics": False, "policy_reset": False},
        "loop": {"warm_start": False},
    },
    "irl+l2+pr": {
        "cost": {"head": "plus"},
        "constraint": {"l2_coef": 0.1},
        "sac": {"separate_critics": False, "policy_reset": True},
        "loop": {"warm_start": True},
    },
    "irl+l2+sc": {
        "cost": {"head": "plus"},
        "constraint": {"l2_coef": 0.1},
        "sac": {"separate_critics": True, "policy_reset": False},
        "loop": {"warm_start": True},
    },
    "irl-plus": {
        "cost": {"head": "plus"},
        "constraint": {"l2_coef": 0.1},
        "sac": {"separate_critics": True, "policy_reset": True},
        "loop": {"warm_start": True},
    },
    # This project's stabilised variant (measured against irl-plus in benchmarks/learner.py), each choice a
    # switch: a head bounded below (softplus: c > 0, no bonus inside the zone; unbounded above, so the class
    # stays a cone); learner samples from all of the learner policy's replay data (so the zone stays penalised
    # after the learner stops entering it; trials with a 20k window forgot it and the policy went back in);
    # a small L2 term on the learner side (c stays bounded, ~(p_l - p_e) / (2 beta_l (p_e + p_l)) per state);
    # separate critics with a plain discounted-cost Q_c (no entropy bootstrap: also the cleaner exported
    # cost_q); no policy reset (with short epochs a reset left too few updates before each evaluation); and
    # the constraint learning rate annealed to 0 over 70 % of the constraint epochs, so the policy ends under a
    # fixed c.
    "icl-stable": {
        "cost": {"head": "softplus", "normalize_input": True},
        "constraint": {
            "l2_coef": 0.1, "l2_learner_coef": 0.02, "lr_anneal": 0.7, "learner_samples": "replay",
            "replay_window": 10**6,
        },
        "sac": {"separate_critics": True, "cost_critic_entropy": False, "policy_reset": False},
        "loop": {"warm_start": True},
    },
    # The recommended learner on the MuJoCo benchmark tasks (benchmarks/sweeps/five_task_30k.toml's
    # irl-plus-demos-shaped: paper-normalised IQM 0.45 against IRL-Plus's 0.17 at 30k steps, P(better) 0.87):
    # IRL-Plus as the paper ran it, plus RLPD's symmetric sampling (half of every SAC batch from the
    # demonstrations, their reward corrected like the learner's) and the policy paying for the set recovered
    # from the counterfactual continuations (a flagged step costs twice the demonstrator's mean reward per
    # step). The policy still maximises r - c with c learned adversarially; the recovered set is added to c.
    "icl-shaped": {
        "cost": {"head": "plus"},
        "constraint": {"l2_coef": 0.1},
        "sac": {"separate_critics": True, "policy_reset": True, "demo_sampling": 0.5},
        "loop": {"warm_start": True},
        "recovery": {"mode": "counterfactual", "penalty": 2.0},
    },
    "three-level": {
        "cost": {"head": "feasibility"},
        "constraint": {"l2_coef": 0.0},
        "sac": {"separate_critics": False, "policy_reset": False},
        "loop": {"warm_start": False},
    },
}
"""The paper's named variants (method.md) and the three-level (MECL-style) baseline, as section tables."""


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
    """Preset ``variant``, then the task's overrides, then a TOML file's ``[learner]`` table, then ``overrides``
    (each in any form :func:`with_overrides` accepts)."""
    if variant not in VARIANTS:
        raise ConfigError(f"unknown variant {variant!r}; expected one of {sorted(VARIANTS)}")
    cfg = with_overrides(LearnerConfig(variant=variant), VARIANTS[variant])
    if task_id is not None:
        per_task = task_overrides(task_id)
        per_variant = per_task.pop("variants", {}).get(variant, {})
        layer = merged_overrides(per_task, per_variant)
        if not layer.get("loop.warm_start", cfg.loop.warm_start):
            # a task's warm-start budget is for the presets that warm-start; it is not the user's choice, so a
            # preset without one (three-level) leaves it out instead of failing validation
            layer = {k: v for k, v in layer.items() if k not in WARM_START_ONLY}
        cfg = with_overrides(cfg, layer)
    if config_file is not None:
        table = read_toml(config_file, ConfigError, "config file")
        cfg = with_overrides(cfg, table.get("learner", table))
    return with_overrides(cfg, overrides or {})
