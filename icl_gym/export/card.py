"""A model card beside an exported artifact: what it was learned on, how well, how to apply it."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from icl_runtime import LearnedConstraint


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
    raw = c.metadata.raw
    cfg = json.loads(raw["training_config"])
    lines = [
        f"# Constraint card: `{artifact.name}`",
        "",
        f"- learned on **`{raw['task_id']}`** with variant `{cfg['variant']}`, seed {cfg['seed']}, "
        f"{cfg['total_steps']} env steps; producer {raw['producer']}",
        f"- inputs: `obs` (B, {raw['obs_dim']}) and `act` (B, {raw['act_dim']}) float32; outputs {c.output_names}",
        f"- preprocessing (inside the graph): {raw['preprocessing']}",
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
    if "recovery_report" in raw:
        rep = json.loads(raw["recovery_report"])
        lines += [
            "## Constraint recovery (from the run's own data; the true constraint is never read)",
            "",
            f"{rep.get('n_counterfactual_states', 0)} counterfactual states of the blind warm-start policy "
            f"(return {rep.get('blind_policy_return', float('nan')):.1f}, expert "
            f"{rep.get('expert_return', float('nan')):.1f}), {rep.get('n_evidence_episodes', 0)} too-rewarding "
            f"episodes; held-out demonstration states over the threshold: "
            f"{rep.get('holdout_false_positive_rate', float('nan')):.3f}.",
            "",
        ]
    if run_dir is not None and (Path(run_dir) / "final_eval.json").exists():
        fe = json.loads((Path(run_dir) / "final_eval.json").read_text())
        s = fe["final_eval"]
        lines += [
            "## Source-task evaluation (policy trained with this constraint)",
            "",
            f"{int(s['n_episodes'])} deterministic episodes: return {s['return_mean']:.1f}, feasible return "
            f"{s['feasible_return_mean']:.1f} (expert {fe['expert_return_mean']:.1f}, normalised "
            f"{fe['normalised_feasible_return']:.3f}), violation rate {s['violation_rate']:.2f}.",
            "",
        ]
    for k, v in (extra or {}).items():
        lines += [f"## {k}", "", str(v), ""]
    lines += [
        "## Apply",
        "",
        "```python",
        "from icl_runtime import LearnedConstraint, SafetyFilter",
        f'c = LearnedConstraint.load("{artifact.name}", expected_task="{raw["task_id"]}")',
        "safe = SafetyFilter(c)            # or icl_gym.wrappers.LearnedCostPenalty(env, path)",
        "```",
        "",
    ]
    out = Path(out) if out is not None else artifact.with_suffix(".md")
    out.write_text("\n".join(lines))
    return out
