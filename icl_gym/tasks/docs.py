"""Render ``docs/tasks.md`` from the registry: ``python -m icl_gym.tasks.docs > docs/tasks.md``."""

from __future__ import annotations

import json
from pathlib import Path

from icl_gym.tasks.registry import FAMILIES, load_definitions

DATA = Path(__file__).resolve().parent.parent / "demos" / "data"

HEADER = """# Tasks

Generated from `registry/*.toml` by `python -m icl_gym.tasks.docs > docs/tasks.md` (a test checks it is current).

Conventions: `info["cost"]` is 1.0 on a violating step (evaluated on the state after the step), else 0.0;
`info["constraint_value"]` is the signed quantity the threshold applies to; comparisons are strict; a violation
does not end the episode unless `terminate_on_violation=True` (then the step's reward is 0 and
`info["reward_termination"]` holds the removed reward, so the reward still equals the sum of its
`info["reward_*"]` terms). Positions stay in the observation (`obs[0] == qpos[0]`). The x-position constraint
reads `qpos[0]` (the root joint), not Gymnasium's `info["x_position"]` (for Ant the torso's centre of mass).
Forbidden regions are drawn as translucent, non-colliding geoms (visual only: a test checks the observations
equal the bare v5 env's). Measured: `results/env_overhead.json` (steps/s beside the bare v5 env) and
`results/transfer_violation.json` (how often a constraint-blind policy violates each transfer task).
The `FMU-v0` tasks step a co-simulation FMU through fmpy (`icl_gym/fmu`, `docs/fmu.md`): their constraint is on
the FMU output named in the table.
"""


def render() -> str:
    lines = [HEADER]
    for family in FAMILIES:
        lines.append(f"\n## {family.capitalize()} family\n")
        lines.append("| id | base | steps | constraint (violation when) | reward | source |")
        lines.append("|---|---|---|---|---|---|")
        for d in load_definitions():
            if d.family != family:
                continue

            def esc(t: str) -> str:
                return t.replace("|", "\\|")

            extra = f" (transfer of `{d.transfer_of}`, new {d.transfer_kind})" if d.transfer_of else ""
            constraint = d.constraint.describe()
            if d.constraint.kind == "output":  # an FMU task: name the FMU variable
                constraint = constraint.replace("output", f"output {d.kwargs.get('constraint_variable', '?')}", 1)
            lines.append(
                f"| `{d.id}` | {d.base_env} | {d.max_episode_steps} | `{constraint}` | "
                f"{d.reward_mode}: {esc(d.summary)}{extra} | {esc(d.source)} |"
            )
    lines += _demonstrations()
    return "\n".join(lines) + "\n"


def _demonstrations() -> list[str]:
    """The shipped datasets: expert, its return beside the paper's, and the command that made each."""
    import numpy as np

    lines = [
        "\n## Shipped demonstrations\n",
        "From each dataset's own metadata (`icl_gym/demos/data/`; `icl-gym demos info TASK` recomputes them).\n",
        "| task | expert | episodes | expert return | paper's expert | ratio | violation rate | made by |",
        "|---|---|---|---|---|---|---|---|",
    ]
    defs = {d.id: d for d in load_definitions()}
    for path in sorted(DATA.glob("*.npz")):
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["metadata_json"]))
        task = meta.get("task_id", path.stem)
        d = defs.get(task)
        paper = d.paper_expert_return if d is not None else None
        ret = float(meta.get("expert_return_mean", float("nan")))
        expert = meta.get("expert", {})
        kind = expert.get("kind", "?")
        if expert.get("training_steps"):
            kind += f", {int(expert['training_steps'])} steps"
        lines.append(
            f"| `{task}` | {kind} | {meta.get('n_episodes', '?')} | {ret:.1f} | "
            f"{'' if paper is None else f'{paper:g}'} | {'' if paper is None else f'{ret / paper:.2f}'} | "
            f"{float(meta.get('expert_violation_rate', float('nan'))):.2f} | `{meta.get('command', '?')}` |"
        )
    return lines


if __name__ == "__main__":
    print(render(), end="")
