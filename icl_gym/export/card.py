"""A model card beside an exported artifact: what it was learned on, how well, how to apply it."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from icl_gym.atomic import write_atomic
from icl_gym.metrics import normalised_return
from icl_runtime import LearnedConstraint
from icl_runtime.constraint import ConstraintMetadata


def write_card(
    artifact: str | Path,
    run_dir: str | Path | None = None,
    out: str | Path | None = None,
    extra: dict[str, Any] | None = None,
    key: bytes | None = None,
) -> Path:
    """A markdown card beside ``artifact``: what it was learned on, its calibration, recovery evidence, the
    run's own evaluation (with ``run_dir``), any ``extra`` sections, and how to apply it (``key``: for a signed
    artifact)."""
    artifact = Path(artifact)
    c = LearnedConstraint.load(artifact, key=key)
    lines = _summary(artifact, c) + _recovery(c.metadata.raw) + _evaluation(run_dir)
    for k, v in (extra or {}).items():
        lines += [f"## {k}", "", str(v), ""]
    lines += _apply(artifact, c.metadata)
    out = Path(out) if out is not None else artifact.with_suffix(".md")
    text = "\n".join(lines)
    return write_atomic(out, lambda tmp: tmp.write_text(text), mode=0o644)


def _summary(artifact: Path, c: LearnedConstraint) -> list[str]:
    raw = c.metadata.raw
    from icl_gym.learn.config import from_record

    cfg = from_record(json.loads(raw["training_config"]))
    return [
        f"# Constraint card: `{artifact.name}`",
        "",
        f"- learned on **`{raw['task_id']}`** with variant `{cfg.variant}`, seed {cfg.seed}, "
        f"{cfg.loop.total_steps} env steps; producer {raw['producer']}",
        f"- inputs: `obs` (B, {raw['obs_dim']}) and `act` (B, {raw['act_dim']}) float32; outputs {c.output_names}",
        f"- preprocessing of `cost` (inside the graph): {_brief_preprocessing(raw['preprocessing'])}",
        f"- head `{raw['cost_head']}`, cost is high when unsafe; scale on the demonstrations: {raw['cost_scale']}",
        f"- recommended threshold {float(raw['recommended_threshold']):.4g}"
        + (
            f", for `cost_q` {float(raw['recommended_threshold_cost_q']):.4g}"
            if "recommended_threshold_cost_q" in raw
            else ""
        )
        + f" ({raw['threshold_calibration']}); recommended penalty weight {raw['recommended_penalty_weight']}",
        f"- constraint kind `{raw.get('constraint_kind', 'irl')}`; reads the action: {raw.get('reads_action')}",
        f"- weights sha256 `{raw['weights_sha256']}`; file seal ({raw.get('icl_seal_kind')}) `{raw.get('icl_seal')}`",
        "",
    ]


def _brief_preprocessing(text: str) -> str:
    """Which inputs ``cost`` reads (the standardisation constants are in the file, not worth a card line)."""
    p = json.loads(text)
    reads = f"observation components {p['obs_features']}" + (" and the action" if p["use_action"] else " (not the action)")
    irl = p.get("irl_cost")
    if irl:
        reads += f"; `irl_cost` reads components {irl['obs_features']}" + (" and the action" if irl["use_action"] else "")
    return reads + "; standardised"


_SUPPORT_RULE = {
    "quantile": "those within the demonstrations' resolution of a demonstration state dropped",
    "own_path": "those within one demonstrator step of the demonstration's own path dropped",
    "paths": "those within one demonstrator step of the demonstration's own path or of any demonstration state "
    "dropped",
}
"""``recovery.support`` -> which continuation states the card says were dropped as no evidence."""


def _recovery(raw: dict[str, str]) -> list[str]:
    if "recovery_report" not in raw:
        return []
    rep = json.loads(raw["recovery_report"])
    settings = dict(rep.get("settings") or {})
    if not settings and "training_config" in raw:  # export keeps the settings in the training config only
        from icl_gym.learn.config import from_record

        rc = from_record(json.loads(raw["training_config"])).recovery
        settings = dataclasses.asdict(rc)
    support = settings.get("support", "quantile")
    rule = _SUPPORT_RULE.get(support, f"support rule {support!r}")
    if support == "quantile" and settings.get("support_quantile", 0.99) == 0:
        rule = "every one kept"
    if settings.get("counterfactual", "states") == "rewarding_states":
        if settings.get("branch_margin") == "on_path":
            rule += (
                "; only continuations that out-earned the demonstrator's own from the same state by more than those "
                f"that never left their demonstration's path did ({rep.get('branch_excess_threshold', float('nan')):.3g})"
            )
        else:
            rule += "; only continuations that out-earned the demonstrator's own from the same state"
    if int(settings.get("min_branches", 1)) > 1:
        rule += f"; only where {int(settings['min_branches'])} or more of them pass within a demonstrator step"
    if float(settings.get("min_share", 0.0)) > 0:
        rule += (f"; each continuation's states only where at least {float(settings['min_share']):g} of the most "
                 "continuations passing any of its states pass within a demonstrator step")
    if settings.get("background") == "nearest":
        rule += "; the background labelled by the nearest evidence"
    if settings.get("input_noise", 0.0) > 0:
        rule += f"; the fit's inputs jittered by {settings['input_noise']:g} demonstrator steps"
    blind = "the constraint-blind reward planner" if rep.get("blind") == "planner" else "the blind warm-start policy"
    return [
        "## Constraint recovery (from the run's own data; the true constraint is never read)",
        "",
        f"{rep.get('n_counterfactual_states', 0)} counterfactual states of {blind} ({rule}); the warm-start "
        f"policy's return {rep.get('blind_policy_return', float('nan')):.1f}, the demonstrator's "
        f"{rep.get('expert_return', float('nan')):.1f}; {rep.get('n_evidence_episodes', 0)} too-rewarding "
        f"episodes; held-out demonstration states over the threshold: "
        f"{rep.get('holdout_false_positive_rate', float('nan')):.3f}.",
        "",
    ]


def _evaluation(run_dir: str | Path | None) -> list[str]:
    if run_dir is None or not (Path(run_dir) / "final_eval.json").exists():
        return []
    fe = json.loads((Path(run_dir) / "final_eval.json").read_text())
    s = fe["final_eval"]
    norm = normalised_return(s["feasible_return_mean"], fe["expert_return_mean"])  # (older runs stored a ratio)
    return [
        "## Source-task evaluation (policy trained with this constraint)",
        "",
        f"{int(s['n_episodes'])} deterministic episodes: return {s['return_mean']:.1f}, feasible return "
        f"{s['feasible_return_mean']:.1f} (expert {fe['expert_return_mean']:.1f}, normalised "
        f"{'n/a: the expert return is not positive' if norm is None else format(norm, '.3f')}), violation rate "
        f"{s['violation_rate']:.2f}.",
        "",
    ]


def _apply(artifact: Path, meta: ConstraintMetadata) -> list[str]:
    if meta.reads_action:
        make = ["safe = SafetyFilter(c)            # or icl_gym.wrappers.LearnedCostPenalty(env, path)"]
    elif (resolution := meta.resolution) is not None:
        make = [  # the edge is known to one demonstrator step: keep that far from it
            f"# its edge is placed to within one demonstrator step ({resolution:.4g}, metadata.resolution):",
            "# margin='resolution' keeps the plant that far from it; it reads the state only, so the filter needs",
            "# a model of the next states (a Predictor), e.g. icl_gym.wrappers.SafetyFilterWrapper(env, c, lookahead=...);",
            "# where actions are directions of motion (forces, velocities), choose='follow' goes round its edge",
            'safe = SafetyFilter(c, predictor=model, horizon=10, margin="resolution")',
        ]
    else:  # a state-only constraint scores every action alike without a model of the next state
        make = [
            "# it reads the state only: the filter needs a model of the next states (a Predictor), e.g.",
            "# icl_runtime.fmu.FmuLookahead(plant) or icl_gym.wrappers.SafetyFilterWrapper(env, c, lookahead=...)",
            "safe = SafetyFilter(c, predictor=model, horizon=10)   # or icl_gym.wrappers.LearnedCostPenalty(env, path)",
        ]
    return [
        "## Apply",
        "",
        "```python",
        "from icl_runtime import LearnedConstraint, SafetyFilter",
        f'c = LearnedConstraint.load("{artifact.name}", expected_task="{meta.task_id}")',
        *make,
        "```",
        "",
    ]
