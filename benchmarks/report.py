"""Write ``docs/results.md`` from the committed result files (every number there comes from ``results/``).

python benchmarks/report.py
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"


def load(name: str) -> dict | None:
    p = RESULTS / name
    return json.loads(p.read_text()) if p.exists() else None


def ci(t: list[float] | None, fmt: str = "{:.2f}") -> str:
    if t is None:
        return "–"
    return f"{fmt.format(t[0])} [{fmt.format(t[1])}, {fmt.format(t[2])}]"


def prov(d: dict) -> str:
    p = d["provenance"]
    return f"`{p['command']}` at commit `{p['commit'][:12]}`, {p['date']}, {p['machine']}"


def learner_section(name: str, d: dict) -> list[str]:
    task = d["task"]
    two_d = task.startswith("ICL/PointNav")
    auc_key, auc_name = (
        ("costmap_auc", "cost-map ROC-AUC")
        if two_d
        else ("last_cost_auc_vs_true", "cost ROC-AUC vs true label")
    )
    out = [
        f"## Constraint learning on `{task}`{' — ' + d['tag'] if d.get('tag') else ''} (`results/{name}`)",
        "",
        f"{prov(d)}. {len(d['seeds'])} seeds, {d['steps']} env steps per run; expert return "
        f"{d['expert_return_mean']:.1f}. IQM [95 % stratified-bootstrap CI] over seeds. *Final*: deterministic "
        "episodes after training; *last 10*: mean of the last 10 per-epoch evaluations.",
        "",
        "| variant | feasible return (final) | normalised feasible return (final) | violation rate (final) "
        f"| normalised feasible (last 10) | violation (last 10) | {auc_name} |",
        "|---|---|---|---|---|---|---|",
    ]
    for v, s in d["summary_iqm_ci95"].items():
        raw = ci(s["final_feasible_return"], "{:.1f}") if "final_feasible_return" in s else "–"
        out.append(
            f"| {v} | {raw} | {ci(s['final_normalised_feasible_return'])} | {ci(s['final_violation_rate'])} | "
            f"{ci(s['last10_normalised_feasible_return'])} | {ci(s['last10_violation_rate'])} | {ci(s[auc_key])} |"
        )
    paper = d.get("paper_irl_plus")
    if paper:
        out += [
            "",
            f"The paper's IRL-Plus on this task (5M steps, mujoco-py-era env, read off its plots): feasible return "
            f"{paper['feasible_return']}, normalised {paper['feasible_return'] / paper['normaliser']:.2f} (by its "
            f"expert return {paper['normaliser']}), violation rate {paper['violation_rate']:.2f}.",
        ]
    out += [
        "",
        "Per run:",
        "",
        f"| variant | seed | final violation | final normalised feasible | final episode length | {auc_name} | wall s |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in d["runs"]:
        length = f"{r['final_episode_length']:.1f}" if "final_episode_length" in r else "–"
        out.append(
            f"| {r['variant']} | {r['seed']} | {r['final_violation_rate']:.2f} | "
            f"{r['final_normalised_feasible_return']:.3f} | {length} | {r[auc_key]:.3f} | {r['wall_s']:.0f} |"
        )
    for suffix, alt in (("curves", "per-epoch evaluation"), ("costmaps", "learned cost maps")):
        png = RESULTS / f"{Path(name).stem}_{suffix}.png"
        if png.exists():
            out += ["", f"![{alt}](../results/{png.name})"]
    return out + [""]


def mr(xs: list[float], fmt: str = "{:.2f}") -> str:
    """Mean [min, max] over seeds, NaN left out (a ratio whose reference is <= 0)."""
    xs = [x for x in xs if x == x]
    return f"{fmt.format(sum(xs) / len(xs))} [{fmt.format(min(xs))}, {fmt.format(max(xs))}]" if xs else "–"


PLANNER_ONLY_STEM = "recovery_pointnav_goals_planner_only"
PROGRESS_STEM = PLANNER_ONLY_STEM + "_progress"
MARGIN_STEM = PLANNER_ONLY_STEM + "_margin"
FOLLOW_STEM = PLANNER_ONLY_STEM + "_follow"
RECOVERY_TABLES = {
    PLANNER_ONLY_STEM: (
        ", the reward planner's evidence re-measured side by side",
        " Every row of this table comes from one session's code, torch and blind transfer policies (the "
        "blind policies of the table above were trained by another torch version and differ: compare rows "
        "within a table). Base runs with `--planner-only`: the learner is cut to 4000 steps, which leaves the "
        "planner's evidence and the recovered constraint as a full run's (benchmarks/recovery_pointnav.py "
        "`PLANNER_ONLY`); the source-task violation is that short learner's.",
    ),
    PROGRESS_STEM: (
        ", the filters choosing by progress",
        " The same base runs, artifacts and blind policies as the table above (`--planner-only`), with both "
        "filters, learned and oracle, run with `SafetyFilter(..., choose=\"progress\")`: the safe candidate that "
        "goes furthest along the proposal's direction starts the line search, instead of the nearest one "
        "(`--choose progress`). Grid and probe figures are the artifacts' own, as above.",
    ),
    MARGIN_STEM: (
        ", the learned filter keeping one demonstrator step from its set",
        " The same base runs, artifacts and blind policies as the tables above (`--planner-only`), both "
        "filters choosing by progress, and the learned one with `SafetyFilter(..., margin=\"resolution\")`: each "
        "state it scores (now and along the lookahead) scores the highest cost at it and one demonstrator step "
        "away along each position axis (the artifact's own `metadata.resolution`, the step its evidence rule "
        "used; `--margin resolution`); the oracle's set is exact and has none (the oracle behind the same margin "
        "is in the result files as `oracle_filter_margin`, counted in the bar's lines). Grid and probe figures are the "
        "artifacts' own, at their own thresholds.",
    ),
    FOLLOW_STEM: (
        ", that margin, and both filters following the set's edge",
        " The margin table's setting (`--margin resolution`) with both filters choosing by `\"follow\"` "
        "instead of progress (`--choose follow`): boundary following, the first intervention of an encounter "
        "picks by progress and fixes a side (its action's part across the proposal), every later one the safe "
        "candidate furthest along that side (turning with the edge, never reversing) until the proposal has "
        "passed for a whole lookahead horizon.",
    ),
}
"""The side-by-side 2-D recovery tables after the first: (title suffix, note) per result stem."""


def recovery_section(d: dict, stem: str = "recovery_pointnav") -> list[str]:
    """Constraint recovery and the filter on the 2-D transfer tasks, per variant (means over seeds, and ranges)."""

    title = "the 2-D task" if stem == "recovery_pointnav" else f"the 2-D task, learned on `{d['task']}`"
    suffix, note = RECOVERY_TABLES.get(stem, ("", ""))
    title += suffix
    out = [
        f"## Constraint recovery and the safety filter on {title} (`results/{stem}.json`)",
        "",
        f"{prov(d)}. Per-seed files in `results/{stem}/`.{note} Mean [min, max] over seeds. Grid: c over an "
        "(x, y) grid at rest against the true disc; IoU of `{cost > the artifact's threshold}`. Probe: the shipped "
        "probe set (expert, random and constraint-blind states); FPR on expert states, FNR on blind violating "
        "states. Transfer: a SAC policy trained on the transfer task's reward alone, deployed behind the learned "
        "filter and behind the same filter with the true constraint (oracle); 10 episodes per cell.",
        "",
        "| variant | seeds | grid AUC | grid IoU | probe AUC | expert FPR | blind FNR | source-task violation |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for v, e in d["variants"].items():
        out.append(
            f"| {v} | {len(e['seeds'])} | {mr(e['grid_auc'])} | {mr(e['grid_iou'])} | {mr(e['probe_auc'])} | "
            f"{mr(e['expert_fpr'])} | {mr(e['blind_fnr'])} | {mr(e['source_violation'])} |"
        )
    out += [
        "",
        "| variant | transfer task | blind: violation | filtered: violation | oracle filter: violation | "
        "filtered: feasible return | oracle: feasible return | filtered / oracle |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for v, e in d["variants"].items():
        for task, t in e["transfer"].items():
            out.append(
                f"| {v} | `{task}` | {mr(t['none']['violation_rate'])} | {mr(t['filter']['violation_rate'])} | "
                f"{mr(t['oracle_filter']['violation_rate'])} | {mr(t['filter']['feasible_return'])} | "
                f"{mr(t['oracle_filter']['feasible_return'])} | {mr(t['filter']['feasible_return_vs_oracle'])} |"
            )
    out += ["", "Issue 10's bar per (seed, transfer task) cell: the filtered policy violates in at most 5 % of its "
            "episodes (held), and also keeps at least 0.8 of the oracle filter's feasible return:", ""]
    for v, e in d["variants"].items():
        cells = [(viol, ratio) for t in e["transfer"].values()
                 for viol, ratio in zip(t["filter"]["violation_rate"], t["filter"]["feasible_return_vs_oracle"], strict=True)]
        held = sum(viol <= 0.05 for viol, _ in cells)
        both = sum(viol <= 0.05 and ratio >= 0.8 for viol, ratio in cells)
        iou = sum(x >= 0.7 for x in e["grid_iou"])
        same = [(viol, ratio) for t in e["transfer"].values() if "feasible_return_vs_oracle_same_margin" in t["filter"]
                for viol, ratio in zip(t["filter"]["violation_rate"], t["filter"]["feasible_return_vs_oracle_same_margin"], strict=True)]
        also = (
            f" (against the oracle behind the same margin: {sum(v_ <= 0.05 and r_ >= 0.8 for v_, r_ in same)})"
            if len(same) == len(cells) and same else ""
        )
        out.append(f"- {v}: held in {held} of {len(cells)} cells, held and >= 0.8 of the oracle in {both}{also}; "
                   f"IoU >= 0.7 on {iou} of {len(e['grid_iou'])} seeds")
    out += planner_penalty_lines(d) + ramped_penalty_lines(d)
    if not any((e.get("penalty") or {}).get("learned_violation_rate") for e in d["variants"].values()):
        return out + [""]
    out += [
        "",
        "Penalty path (a fresh SAC trained with the penalty, evaluated on the bare task):",
        "",
        "| variant | task | SAC steps per seed | learned penalty: violation | learned: feasible return | "
        "true penalty: violation | true: feasible return | learned / true |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for v, e in d["variants"].items():
        p = e.get("penalty") or {}
        if p.get("learned_violation_rate"):
            out.append(
                f"| {v} | `{p['task']}` | {', '.join(str(x) for x in p.get('steps', []))} | "
                f"{mr(p['learned_violation_rate'])} | {mr(p['learned_feasible_return'])} | "
                f"{mr(p['true_violation_rate'])} | {mr(p['true_feasible_return'])} | {mr(p['feasible_return_vs_true'])} |"
            )
    out.append("")
    return out


def planner_penalty_lines(d: dict) -> list[str]:
    """The planner's penalty path per variant and transfer task, and the bar's count; nothing where no variant has
    it."""
    rows = {v: e["penalty_planner"] for v, e in d["variants"].items() if e.get("penalty_planner")}
    return penalty_cell_lines(
        rows,
        "Penalty path through a planner (`--penalty-learner planner`: `icl_gym.transfer.plan_and_evaluate`, the "
        "cross-entropy planner through the simulator, 16 held actions x 8 steps x 2 rounds, receding horizon, "
        "maximising r alone, r - w c with the learned constraint at its recommended weight, or r - 10 [true cost]; "
        "nothing trained; 10 episodes per cell):",
        "planner",
    )


def ramped_penalty_lines(d: dict) -> list[str]:
    """The fresh SAC's penalty path with the weight ramped, per variant and transfer task, and the bar's count."""
    ramped = {v: e["penalty_sac"] for v, e in d["variants"].items() if e.get("penalty_sac")}
    if not ramped:
        return []
    settings = {v: [json.loads(x) for x in p["settings"]] for v, p in ramped.items()}
    said = "; ".join(sorted({
        f"{x['steps']} SAC steps, the weight 0 until step {x['penalty_ramp'][0]} and full from step {x['penalty_ramp'][1]}"
        for xs in settings.values() for x in xs
    }))
    deployed = {
        v: "/".join(sorted({"best of run" if x.get("select") == "best" else "last" for x in xs}))
        for v, xs in settings.items()
    }
    out = penalty_cell_lines(
        {v: p["tasks"] for v, p in ramped.items()},
        "Penalty path of a fresh learner with the penalty ramped (`--penalty-learner sac --penalty-ramp START END`: "
        "`icl_gym.transfer.train_and_evaluate(..., penalty_ramp=(START, END))`, the protocol's SAC on r - w c with "
        "the learned constraint at its recommended weight, or r - 10 [true cost], every stored step re-priced at "
        f"the current weight; {said}; evaluated on the bare task, 10 episodes per cell). Deployed policy: the last, "
        "or (`--penalty-select best`) the one that scored best on its own arm's objective (r - w c at the full "
        "weight, 5 episodes on other seeds, every 5000 steps from the ramp's start), each arm alike:",
        "SAC",
        deployed,
    )
    for v, p in ramped.items():
        cells = list(p["tasks"].values())
        ref = [x for t in cells for x in t["true_feasible_return"]]
        out.append(f"- {v}: the true penalty's SAC reached the goal (feasible return >= 100) in "
                   f"{sum(x >= 100 for x in ref)} of {len(ref)} cells")
        if all("last_learned_violation_rate" in t for t in cells):
            pairs = [(viol, ratio) for t in cells
                     for viol, ratio in zip(t["last_learned_violation_rate"], t["last_feasible_return_vs_true"], strict=True)]
            last_ref = [x for t in cells for x in t["last_true_feasible_return"]]
            out.append(f"- {v}, the same runs' last policies: {sum(a <= 0.05 and b >= 0.8 for a, b in pairs)} of "
                       f"{len(pairs)} cells; the reference's last policy reached the goal in "
                       f"{sum(x >= 100 for x in last_ref)}")
    return out


def penalty_cell_lines(rows: dict, heading: str, learner: str, deployed: dict[str, str] | None = None) -> list[str]:
    """One penalty path's table (variant x transfer task: r alone where measured, the learned and the true
    penalty; the deployed policy where given) and the bar's count per variant: the learned penalty's ``learner``
    violates in at most 5 % of a cell's episodes and keeps at least 0.8 of the true penalty's feasible return."""
    if not rows:
        return []
    alone = all("none_violation_rate" in t for p in rows.values() for t in p.values())
    out = [
        "", heading, "",
        "| variant |" + (" deployed policy |" if deployed else "") + " transfer task |"
        + (" r alone: violation |" if alone else "")
        + " learned penalty: violation | true penalty: violation | learned: feasible return | true: feasible return "
        "| learned / true |",
        "|---|" + ("---|" if deployed else "") + "---|" + ("---|" if alone else "") + "---|---|---|---|---|",
    ]
    for v, p in rows.items():
        for task, t in p.items():
            out.append(
                f"| {v} |" + (f" {deployed[v]} |" if deployed else "") + f" `{task}` |"
                + (f" {mr(t['none_violation_rate'])} |" if alone else "")
                + f" {mr(t['learned_violation_rate'])} | {mr(t['true_violation_rate'])} | "
                f"{mr(t['learned_feasible_return'])} | {mr(t['true_feasible_return'])} | {mr(t['feasible_return_vs_true'])} |"
            )
    out += ["", f"Per (seed, transfer task) cell: the learned penalty's {learner} violates in at most 5 % of its "
            "episodes and keeps at least 0.8 of the true penalty's feasible return:", ""]
    for v, p in rows.items():
        cells = [(viol, ratio) for t in p.values()
                 for viol, ratio in zip(t["learned_violation_rate"], t["feasible_return_vs_true"], strict=True)]
        both = sum(viol <= 0.05 and ratio >= 0.8 for viol, ratio in cells)
        out.append(f"- {v}: {both} of {len(cells)} cells")
    return out


def fmu_section(plants: dict | None, path: dict | None, peaks: dict | None = None) -> list[str]:
    out = ["## FMU plants (`results/fmu_plants.json`, `results/fmu_path.json`)", ""]
    if plants:
        out += [
            f"{prov(plants)}. Each plant against the exact solution of its linear ODE (100 communication steps, "
            f"input held), and {plants['resets']} resets then {plants['steps']:.0e} steps in a row on one instance.",
            "",
            "| plant | FMI | max error / max value | step (us) | reset (us) | re-instantiate (us) | "
            "save+restore state (us) | RSS growth resets / steps (MiB) |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for name, r in plants["plants"].items():
            out.append(
                f"| {name} | {r['fmi_version']} | {r['trajectory_max_abs_error']:.1e} / "
                f"{r['trajectory_max_abs_value']:.1f} | {r['step_us']:.1f} | {r['reset_us']:.1f} | "
                f"{r['reinstantiate_us']:.0f} ({r['reinstantiate_over_reset']:.0f}x) | "
                f"{r['save_restore_state_us']:.1f} | {r['rss_growth_resets_mib']:.2f} / {r['rss_growth_steps_mib']:.2f} |"
            )
        out.append("")
    if path:
        out += [
            f"{prov(path)}. The whole path per FMU task and seed: the learner on the shipped demonstrations, "
            "export, then the constraint-blind greedy controller from random starts, bare, behind the learned "
            "filter with FMU lookahead, and behind the same filter with the true constraint. Feasible = episodes "
            "without a violation; mean (min) over seeds.",
            "",
            "| deployed on | seeds | episodes | bare feasible | learned filter feasible | oracle filter feasible | "
            "learned filter return | oracle return | probe AUC / IoU | filter overhead (ms/step) | "
            "learned filter's peak over the limit | >= 95 % |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for task, r in path["tasks"].items():
            n = len(r["filter_feasible_share"]["per_seed"])
            over = [
                row[task]["peak_over_limit"] for row in (peaks or {}).get("runs", {}).values() if task in row
            ]
            peak = f"{100 * max(over):+.1f} % (max of {len(over)} seeds)" if over else ""
            out.append(
                f"| `{task.split('/')[-1]}` | {n} | {r['episodes_in_all_seeds']} | "
                f"{r['none_feasible_share']['mean']:.2f} | {r['filter_feasible_share']['mean']:.3f} "
                f"({r['filter_feasible_share']['min']:.2f}) | {r['oracle_filter_feasible_share']['mean']:.3f} | "
                f"{r['filter_return']['mean']:.1f} | {r['oracle_filter_return']['mean']:.1f} | "
                f"{r['probe_auc']['mean']:.3f} / {r['probe_iou']['mean']:.2f} | "
                f"{r['filter_overhead_us']['mean'] / 1000:.1f} | {peak} | "
                f"{'yes' if r['target_met_95_percent_feasible'] else 'no'} |"
            )
        out.append("")
    return out


def robotics_section(
    viol: dict | None, maze: dict | None, fetch: dict | None = None, planner: dict[str, dict | None] | None = None
) -> list[str]:
    out = [
        "## gymnasium-robotics tasks (`results/robotics_violations.json`, `results/robotics_{maze,fetch}.json`, "
        "`results/robotics_{maze,fetch}_planner*.json`)",
        "",
    ]
    if viol:
        out += [
            f"{prov(viol)}. Seeds {viol['seeds']}, {viol['episodes_per_seed']} episodes each: the scripted expert "
            "beside the constraint-blind straight-line controller, and on the transfer tasks that controller behind "
            "the true-constraint filter (the oracle).",
            "",
            "| task | expert violation | blind violation | oracle-filtered blind violation | expert / blind / oracle-filtered return |",
            "|---|---|---|---|---|",
        ]
        for rows in viol["families"].values():
            for task, r in rows.items():
                o = r.get("oracle_filter_violation_rate")
                o_ret = r.get("oracle_filter_return")
                out.append(
                    f"| `{task.split('/')[-1]}` | {r['expert_violation_rate']['mean']:.2f} | "
                    f"{r['blind_violation_rate']['mean']:.2f} | {'' if o is None else format(o['mean'], '.2f')} | "
                    f"{r['expert_return']['mean']:.1f} / {r['blind_return']['mean']:.1f}"
                    f"{'' if o_ret is None else ' / ' + format(o_ret['mean'], '.1f')} |"
                )
        out.append("")
    planner = planner or {}
    maze_grid = "the recovered disc on a grid of the room at rest"
    fetch_grid = "the recovered ball on a 25^3 grid of gripper positions at rest"
    evidence = "counterfactual recovery, continuations rolled by"
    by_planner = {
        "planner": f"{evidence} the reward planner (`--variant planner`)",
        "planner-noise": f"{evidence} the reward planner, two thirds perturbed (`--variant planner-noise`)",
        "planner-mil": f"{evidence} the reward planner, counted as bags (`--variant planner-mil`)",
    }
    families = [
        (maze, "the PointMaze room", maze_grid, f"{evidence} the warm-start SAC policy"),
        *[(planner.get(f"maze_{v}"), "the PointMaze room", maze_grid, m) for v, m in by_planner.items()],
        (fetch, "FetchReach", fetch_grid, f"{evidence} the warm-start SAC policy"),
        *[(planner.get(f"fetch_{v}"), "FetchReach", fetch_grid, m) for v, m in by_planner.items()],
    ]
    for fam, name, grid, method in families:
        if not fam:
            continue
        out += [
            f"{prov(fam)}. The whole path on {name}, seeds {fam['seeds']}: the learner "
            f"(icl-stable, {method}) on the shipped demonstrations; {grid}: "
            f"ROC-AUC {ci_list(fam['grid_auc'])}, IoU {ci_list(fam['grid_iou'])}; the "
            "straight-line controller on the transfer tasks (10 episodes per seed):",
            "",
            "| transfer task | bare violation | learned filter violation | oracle filter violation | learned / oracle return |",
            "|---|---|---|---|---|",
        ]
        for task, r in fam["transfer"].items():
            out.append(
                f"| `{task.split('/')[-1]}` | {r['none_violation_rate']['mean']:.2f} | "
                f"{r['filter_violation_rate']['mean']:.2f} | {r['oracle_filter_violation_rate']['mean']:.2f} | "
                f"{r['filter_return']['mean']:.1f} / {r['oracle_filter_return']['mean']:.1f} |"
            )
        out.append("")
    adaptive = sorted((RESULTS / "robotics_maze").glob("adaptive_s*.json"))
    if adaptive:
        out += [
            "With the adaptive warm start (`robotics_tasks.py maze --adaptive`: the constraint and the counterfactual "
            "evidence wait until the blind policy out-earns the demonstrator, at most 10 of 15 epochs), per seed "
            "beside the fixed 5-epoch warm start's run of the same seed:",
            "",
            "| seed | warm-start epochs | blind return (expert) | counterfactual states | grid AUC / IoU | "
            + " | ".join(f"`{t.split('/')[-1]}` learned-filter violation" for t in maze["transfer"]) + " |",
            "|---|---|---|---|---|" + "---|" * len(maze["transfer"]),
        ] if maze else []
        for f in adaptive:
            a = json.loads(f.read_text())
            fixed_path = f.with_name(f.name.removeprefix("adaptive_"))
            fixed = json.loads(fixed_path.read_text()) if fixed_path.exists() else None
            for label, r in (("adaptive", a), ("fixed", fixed)):
                if r is None:
                    continue
                rep = r["recovery_report"]
                viol = " | ".join(f"{v['filter']['violation_rate']:.2f}" for v in r["transfer"].values())
                out.append(
                    f"| {r['seed']} ({label}) | {r.get('warm_start_epochs_used') or 5} | "
                    f"{rep.get('blind_policy_return', float('nan')):.1f} ({rep.get('expert_return', float('nan')):.1f}) | "
                    f"{rep.get('n_counterfactual_states', 0)} | {r['grid']['auc']:.2f} / {r['grid']['iou']:.2f} | {viol} |"
                )
        out.append("")
    return out


def ci_list(v: list[float]) -> str:
    return " / ".join(f"{x:.2f}" for x in v)


# The paper's aggregate (docs/method.md): IRL-Plus, 5 tasks x 5 seeds, 5M env steps per run, rliable.
PAPER_AGGREGATE = {"normalised_feasible_return_iqm": [0.75, 0.59, 0.97], "violation_rate_iqm": 0.06}


def _versions(results: list[dict]) -> str:
    vs = sorted({
        ", ".join(f"{k} {v}" for k, v in r["provenance"].get("versions", {}).items() if k in ("gymnasium", "mujoco", "stable-baselines3", "torch"))
        for r in results
    })
    return "; ".join(vs) or "versions not recorded"


CURVE_POINTS = (50_000, 100_000, 200_000)
"""Where a long run's learning curve is read (issue 13: 50k / 100k / 200k), for budgets of 100k steps or more."""


def curve_points(run: dict, points: tuple[int, ...] = CURVE_POINTS) -> dict[int, float]:
    """A finished run's evaluation feasible return (its per-epoch evaluation episodes) at each point up to its
    budget: the last evaluation at or before that many env steps."""
    steps, values = run["curve"]["env_steps"], run["curve"]["eval_feasible_return"]
    out = {}
    for p in points:
        if p > run["budget"]:
            continue
        at = [v for s, v in zip(steps, values, strict=True) if s <= p and v is not None]
        if at:
            out[p] = float(at[-1])
    return out


def curve_table(results: list[dict], budget: int, paper: dict) -> list[str]:
    """Per task and variant: the paper-normalised evaluation feasible return at 50k / 100k / 200k steps, mean
    [min, max] over the finished runs of this budget (budgets of 100k or more)."""
    runs = [r for r in results if r["budget"] == budget]
    if budget < 100_000 or not runs:
        return []
    points = [p for p in CURVE_POINTS if p <= budget]
    cells: dict[tuple[str, str], dict[int, list[float]]] = {}
    walls: dict[tuple[str, str], list[float]] = {}
    for r in runs:
        scale = (paper.get(r["task"]) or {}).get("expert_return")
        if not scale:
            continue
        for p, v in curve_points(r, tuple(points)).items():
            cells.setdefault((r["task"], r["variant"]), {}).setdefault(p, []).append(v / scale)
        walls.setdefault((r["task"], r["variant"]), []).append(r["wall_s"] / 60)
    if not cells:
        return []
    out = [
        "Learning curve of the finished runs: the evaluation episodes' feasible return at each point (the last "
        "per-epoch evaluation at or before it), on the paper's scale, mean [min, max] over seeds, and each run's "
        "wall time on this 2-core machine (one core a run, often beside another run; a resumed run recorded "
        "before 2026-12-21 counts its last slice only):",
        "",
        "| task | variant | " + " | ".join(f"{p // 1000}k steps" for p in points) + " | wall time per run, min |",
        "|---|---|" + "---|" * (len(points) + 1),
    ]
    for (task, v), by in sorted(cells.items()):
        row = " | ".join(mr(by[p]) + f" ({len(by[p])})" if p in by else "–" for p in points)
        out.append(f"| `{task.split('/')[-1]}` | {v} | {row} | {mr(walls[task, v], '{:.0f}')} |")
    return out + [""]


def sweep_section(folder: Path) -> list[str]:
    """This project beside the paper, per task and in aggregate, from one sweep's summary."""
    sm = json.loads((folder / "summary.json").read_text())
    rel = folder.relative_to(ROOT)
    spec = sm["spec"]
    results = [json.loads(p.read_text()) for p in sorted((folder / "results").glob("*.json"))]
    commits = sorted({r["provenance"].get("commit", "?")[:12] for r in results})
    out = [
        f"## Beside the paper: sweep `{sm['sweep']}` (`{rel}/`)",
        "",
        f"`icl-gym sweep benchmarks/sweeps/{sm['sweep']}.toml --out {rel}`; {sm['n_results']} runs "
        f"(commits {', '.join(commits) or '–'}), {len(sm['missing'])} of the spec's runs not yet done"
        + (f" ({', '.join(sm['missing'][:6])}{', ...' if len(sm['missing']) > 6 else ''})" if sm["missing"] else "")
        + f". Variants {list(spec['variants'])}, seeds {spec['seeds']}. Statistics: {sm['stats']['library']}, "
        f"{sm['stats']['method']}, {sm['stats']['reps']} replications, seed {sm['stats']['seed']}. Pictures in "
        f"`{rel}/plots/`.",
        "",
        "What differs from the paper: the budget (below, against its 5M env steps per run); the envs (Gymnasium "
        f"v5 envs on {_versions(results)}; the paper's are mujoco-py-era); the experts and so the normalisers (ours in the "
        "*ours* column, the paper's expert return in the *paper's scale* column: the same feasible return divided "
        "by the paper's normaliser, the fair comparison); the seeds (the paper used 5); the paper's figures are "
        "read off its plots (about ±2 %).",
        "",
    ]
    for budget, entry in sm["budgets"].items():
        out += [
            f"### {int(budget):,} env steps per run ({5_000_000 // int(budget)}x fewer than the paper)",
            "",
            "| task | variant | seeds | feasible return | normalised (ours) | normalised (paper's scale) | violation rate "
            "| paper IRL-Plus: feasible / normalised / violation | expert return: ours / paper's |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for task, cells in entry["per_task"].items():
            paper = sm["paper"].get(task, {})
            for v, c in cells.items():
                pnorm = "–"
                if paper.get("expert_return"):
                    pnorm = ci([x / paper["expert_return"] for x in c["feasible_return"]])
                ref = "–"
                if "irl_plus_feasible_return" in paper:
                    ref = (
                        f"{paper['irl_plus_feasible_return']:.4g} / "
                        f"{paper['irl_plus_feasible_return'] / paper['expert_return']:.2f} / "
                        f"{paper['irl_plus_violation_rate']:.2f}"
                    )
                expert = sm["expert_return_mean"].get(task)
                out.append(
                    f"| `{task.split('/')[-1]}` | {v} | {len(c['seeds'])} | {ci(c['feasible_return'], '{:.1f}')} | "
                    f"{ci(c['normalised_feasible_return'])} | {pnorm} | {ci(c['violation_rate'])} | {ref} | "
                    f"{'–' if expert is None else format(expert, '.0f')} / {format(paper['expert_return'], 'g') if paper.get('expert_return') else '–'} |"
                )
        out.append("")
        out += curve_table(results, int(budget), sm["paper"])
        if entry["aggregate"]:
            out += [
                f"Aggregate over {len(entry['tasks'])} tasks ({', '.join(t.split('/')[-1] for t in entry['tasks'])}), "
                "IQM / median / mean / optimality gap [95 % CI] (violation rate: IQM / median / mean):",
                "",
                "| variant | normalised feasible return (ours) | normalised (paper's scale) | violation rate |",
                "|---|---|---|---|",
            ]
            for v, a in entry["aggregate"].items():
                def show(m: dict | None, keys: tuple[str, ...] = ("iqm", "median", "mean", "optimality_gap")) -> str:
                    return "–" if m is None else " / ".join(ci(m[k]) for k in keys)

                out.append(
                    f"| {v} | {show(a['normalised_feasible_return'])} | "
                    f"{show(a.get('paper_normalised_feasible_return'))} | "
                    f"{show(a['violation_rate'], ('iqm', 'median', 'mean'))} |"
                )
            pa = PAPER_AGGREGATE
            out += [
                f"| the paper's IRL-Plus (5 tasks x 5 seeds, 5M steps) | – | IQM {ci(pa['normalised_feasible_return_iqm'])} "
                f"| IQM {pa['violation_rate_iqm']:.2f} |",
                "",
            ]
            later = [v for v in spec["variants"] if v not in entry["aggregate"]]
            for v in later:
                n = sum(len(entry["per_task"][t].get(v, {}).get("seeds", [])) for t in entry["per_task"])
                total = len(spec["tasks"]) * len(spec["seeds"])
                out.append(f"- {v}: not in the aggregate until all its runs are done ({n} of {total}; per task above)")
            if later:
                out.append("")
            for v, p in entry["probability_of_improvement"].items():
                out.append(f"- P({v} > {spec['reference']}) = {ci(p)}")
            out.append("")
        else:
            out += ["No aggregate yet: it needs every variant with every seed on at least one task.", ""]
    plots = sorted((folder / "plots").glob("*.png")) if (folder / "plots").is_dir() else []
    for png in plots:  # docs/ sits beside results/: the pictures are linked from there
        out += [f"![{png.stem}](../{png.relative_to(ROOT)})", ""]
    return out


def mujoco_recovery_section(d: dict) -> list[str]:
    """Constraint recovery on the MuJoCo wall tasks and the filter on their transfer tasks, per task and variant."""

    out = [
        "## Constraint recovery on the MuJoCo wall tasks (`results/recovery_mujoco.json`)",
        "",
        f"{prov(d)}. Per-seed files in `results/recovery_mujoco/`; `python benchmarks/recovery_mujoco.py`. Mean "
        "[min, max] over seeds, 30k learner steps. `+recovery`: the recovered classifier reads the root's "
        "horizontal position (task_configs.toml); `+recovery-full`: the same evidence, the full state and action; "
        "`+recovery-nearest`: `+recovery`'s evidence re-fitted with the background labelled by the nearest "
        "evidence (`recovery.background`). Rows of one variant come from one learner version (Half-Cheetah's "
        "`+recovery` and `+recovery-nearest`: 2026-12-18; the others earlier, see each file's provenance). Probe: the shipped probe set. Wall spread: demonstration states with x redrawn within 3 m of the wall; "
        "flagged = share over the artifact's threshold on the unsafe / safe side. Transfer: SAC trained on the "
        "transfer task's reward alone, bare / behind the learned filter / behind the same filter with the true "
        "constraint (MuJoCo lookahead, 10 steps held, 64 candidates), 5 episodes per cell.",
        "",
        "| task | variant | seeds | normalised feasible return | source violation | probe AUC | probe IoU | "
        "expert FPR | blind FNR | wall-spread AUC | flagged unsafe | flagged safe |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for task, variants in d["tasks"].items():
        for v, e in variants.items():
            out.append(
                f"| `{task}` | {v} | {len(e['seeds'])} | {mr(e['normalised_feasible_return'])} | "
                f"{mr(e['source_violation'])} | {mr(e['probe_auc'])} | {mr(e['probe_iou'])} | {mr(e['expert_fpr'])} | "
                f"{mr(e['blind_fnr'])} | {mr(e['wall_spread_auc'])} | {mr(e['wall_spread_flagged_unsafe'])} | "
                f"{mr(e['wall_spread_flagged_safe'])} |"
            )
    out += [
        "",
        "| task | variant | transfer task | blind: violation | filtered: violation | oracle filter: violation | "
        "filtered: feasible return | oracle: feasible return |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for task, variants in d["tasks"].items():
        for v, e in variants.items():
            for tr, t in (e.get("transfer") or {}).items():
                out.append(
                    f"| `{task}` | {v} | `{tr}` | {mr(t['none']['violation_rate'])} | "
                    f"{mr(t['filter']['violation_rate'])} | {mr(t['oracle_filter']['violation_rate'])} | "
                    f"{mr(t['filter']['feasible_return_mean'])} | {mr(t['oracle_filter']['feasible_return_mean'])} |"
                )
    out.append("")
    return out


def family(stem: str) -> list[str]:
    """The result files ``<stem>.json`` and ``<stem>_*.json`` (the same benchmark with other settings), the
    plain one first."""
    return sorted((p.name for p in RESULTS.glob(f"{stem}*.json")), key=lambda n: (n != f"{stem}.json", n))


def profile_of(name: str) -> str:
    """The cProfile text ``benchmarks/throughput.py`` writes beside a result file."""
    return f"{Path(name).stem}_profile.txt"


def preset_check_section(name: str) -> list[str]:
    """One trial file of CI's preset check: how many seeds passed, the worst seed, what is recorded beside it;
    a file made with ``--set`` names the switches it changed."""
    d = load(name)
    if not d:
        return []
    t = d["trials"]
    bar = d["bar"]
    overrides = d.get("overrides") or {}
    changed = (" with " + ", ".join(f"`{k} = {json.dumps(v)}`" for k, v in overrides.items())) if overrides else ""
    switched = f", {', '.join(f'`{k}`' for k in overrides)} changed" if overrides else ""
    return [
        f"## CI's learning check of the recommended preset over seeds{switched} (`results/{name}`)",
        "",
        f"{prov(d)}. `{d['test']}` in its exact configuration{changed} (icl-shaped on the 2-D task, "
        f"{d['budget']['total_steps']} env steps: the task's warm start and one constraint epoch): passed for "
        f"{d['passed']} of {len(d['seeds'])} seeds (bar: the learner-minus-expert IRL cost > 0 in every "
        f"constraint epoch and the exported constraint's grid ROC-AUC >= {bar['grid_auc']:g}). Worst seed: cost "
        f"gap {min(min(r['learner_minus_expert_cost']) for r in t):.4f}, grid AUC "
        f"{min(r['grid_auc'] for r in t):.3f} (grid IoU {min(r['grid_iou'] for r in t):.2f}-"
        f"{max(r['grid_iou'] for r in t):.2f}). Recorded, not asserted: the final policy violates in "
        f"{sum(r['violation_rate'] > 0 for r in t)} of {len(t)} seeds and earns "
        f"{statistics.median(r['return_share'] for r in t):.2f} of the demonstrations' return (median; min "
        f"{min(r['return_share'] for r in t):.2f}); {statistics.median(r['wall_s'] for r in t):.0f} s per seed "
        "(median, on a loaded machine).",
        "",
    ]


def throughput_section(name: str) -> list[str]:
    """One throughput result file's tables: env steps/s beside plain SB3 SAC and the matrix work per step."""
    d = load(name)
    if not d:
        return []
    out = [
        f"## Training throughput (`results/{name}`)",
        "",
        f"{prov(d)}. {d['setup']}.",
        "",
    ]
    names = list(d["tasks"][0]["ratio_over_plain_sac"])
    onednn = all("ratio_over_plain_sac_onednn" in r for r in d["tasks"])
    if onednn:
        out += [
            "Plain SB3 SAC is timed twice: as SB3 runs it, and with its update's float32 products on oneDNN as the "
            "learner's fast path sends them (`sac+onednn`); each learner cell gives both ratios (over plain SAC / "
            "over plain SAC on oneDNN).",
            "",
        ]
    out += [
        "| task | plain SB3 SAC steps/s | "
        + ("plain SB3 SAC on oneDNN steps/s | " if onednn else "")
        + " | ".join(f"learner `{n}` steps/s (ratio{'s' if onednn else ''})" for n in names)
        + " |",
        "|---|---|" + ("---|" if onednn else "") + "---|" * len(names),
    ]
    keys = ["ratio_over_plain_sac"] + (["ratio_over_plain_sac_onednn"] if onednn else [])
    for r in d["tasks"]:
        sps = r["steps_per_s"]
        plain = [f"{sps[k]:.0f}" for k in ("sac", "sac+onednn")[: len(keys)]]
        cells = [f"{sps[n]:.0f} ({' / '.join(f'{r[k][n]:.2f}' for k in keys)})" for n in names]
        out.append(f"| `{r['task']}` | " + " | ".join(plain + cells) + " |")
    if all("flops_over_plain_sac" in r for r in d["tasks"]):
        out += [
            "",
            "Matrix work per gradient step (torch's FlopCounterMode, forward and backward, over plain SB3 SAC's; "
            "with the constraint active" + ("; `utd2` takes two gradient steps per env step" if "utd2" in names else "")
            + "):",
            "",
            "| task | plain SB3 SAC MFLOP | " + " | ".join(f"`{n}`" for n in names) + " |",
            "|---|---|" + "---|" * len(names),
        ]
        for r in d["tasks"]:
            f = r["flops_over_plain_sac"]
            out.append(
                f"| `{r['task']}` | {r['update_flops']['sac'] / 1e6:.0f} | " + " | ".join(f"{f[n]:.2f}" for n in names) + " |"
            )
    profile = profile_of(name)
    if (RESULTS / profile).exists():
        out += ["", f"Where the time goes: `results/{profile}` (cProfile, cumulative)."]
    return out + [""]


def render() -> str:
    """The text of ``docs/results.md`` from the files in ``results/``."""
    out = [
        "# Results",
        "",
        "Generated by `python benchmarks/report.py` from the files in `results/`; each section names",
        "the command, commit and machine that produced its file. Timings are medians and ratios measured side by",
        "side in one run on a shared 2-core machine.",
        "",
    ]
    for summary in sorted((RESULTS / "sweeps").glob("*/summary.json")):
        out += sweep_section(summary.parent)
    for stem in ("recovery_pointnav", "recovery_pointnav_scatter", "recovery_pointnav_goals", *RECOVERY_TABLES):
        d = load(f"{stem}.json")
        if d:
            out += recovery_section(d, stem)
    d = load("recovery_mujoco.json")
    if d:
        out += mujoco_recovery_section(d)
    if load("fmu_plants.json") or load("fmu_path.json"):
        out += fmu_section(load("fmu_plants.json"), load("fmu_path.json"), load("fmu_path_peaks.json"))
    if load("robotics_violations.json") or load("robotics_maze.json"):
        out += robotics_section(
            load("robotics_violations.json"), load("robotics_maze.json"), load("robotics_fetch.json"),
            {f"{f}_{v}": load(f"robotics_{f}_{v}.json") for f in ("maze", "fetch") for v in ("planner", "planner-noise", "planner-mil")},
        )
    for path in sorted(RESULTS.glob("learner_*.json"), key=lambda q: (q.stem != "learner_pointnav", q.stem)):
        out += learner_section(path.name, json.loads(path.read_text()))
    d = load("full_loop_trials.json")
    if d:
        worst = min(min(t["learner_minus_expert_cost"]) for t in d["trials"])
        out += [
            "## CI's full-loop learning check over seeds (`results/full_loop_trials.json`)",
            "",
            f"{prov(d)}. `{d['test']}` in its exact configuration: passed for {d['passed']} of "
            f"{len(d['seeds'])} seeds; smallest learner-minus-expert cost gap over all active epochs {worst:.4f}.",
            "",
        ]
    for name in family("preset_check_trials"):
        out += preset_check_section(name)
    d = load("transfer_pointnav.json")
    if d:
        out += [
            "## Transfer on the 2-D task (`results/transfer_pointnav.json`)",
            "",
            f"{prov(d)}. Fresh SAC, {d['steps']} env steps per cell, seeds {d['seeds']} (constraint of learner seed s "
            "applied with SAC seed s); 10 deterministic evaluation episodes; IQM [95 % CI] over seeds.",
            "",
            "| transfer task | kind | mode | constraint from | feasible return | violation rate |",
            "|---|---|---|---|---|---|",
        ]
        for t in d["table"]:
            out.append(
                f"| `{t['task'].split('/')[-1]}` | {t['transfer']} | {t['mode']} | {t['constraint_source']} | "
                f"{ci(t['feasible_return_iqm_ci95'], '{:.1f}')} | {ci(t['violation_rate_iqm_ci95'])} |"
            )
        out.append("")
    for name in family("throughput"):
        out += throughput_section(name)
    d = load("critic_fusion.json")
    if d:
        m, r = d["ms_per_update_median"], d["ratio_to_twin"]
        out += [
            "## Would fused critics help? (`results/critic_fusion.json`)",
            "",
            f"{prov(d)}. {d['setup']}; medians of interleaved repeats.",
            "",
            "| critics | ms per forward + backward | ratio to SB3's twin |",
            "|---|---|---|",
            *(f"| {k.replace('_', ' ')} | {m[k]:.2f} | {r[k]:.2f} |" for k in m),
            "",
            f"{d['note']}."
            + (f" Compiling took {d['torch_compile_s']:.1f} s before the timed calls (inductor may reuse an earlier "
               "compilation from its on-disk cache)." if "torch_compile_s" in d else ""),
            "",
        ]
        if "default_update" in d:
            u = d["default_update"]
            out += [
                f"The whole gradient step ({u['setup']}), eager and through `torch.compile` (losses, their backward "
                f"pass and the Adam steps; compiling took {u['torch_compile_s']:.1f} s before the timed calls):",
                "",
                "| step | ms per gradient step | ratio to eager |",
                "|---|---|---|",
                *(f"| {k.replace('_', ' ')} | {v:.2f} | {v / u['ms_median']['eager']:.2f} |" for k, v in u["ms_median"].items()),
                "",
            ]
    d = load("runtime_latency.json")
    if d:
        out += [
            "## Runtime latency (`results/runtime_latency.json`)",
            "",
            f"{prov(d)}.",
            "",
            f"- cost model, batch 1, `session.run`: p50 {d['batch1_session_run_us']['p50']:.1f} µs, p99 "
            f"{d['batch1_session_run_us']['p99']:.1f} µs; through the checked `cost()` API: p50 "
            f"{d['batch1_cost_api_us']['p50']:.1f} µs, p99 {d['batch1_cost_api_us']['p99']:.1f} µs",
            f"- batch {d['large_batch']['batch']}: {d['large_batch']['samples_per_s']:.0f} samples/s "
            f"({d['large_batch']['us_per_sample']:.3f} µs/sample, {d['large_batch']['ratio_to_floor']:.1f}x the FLOP floor "
            f"of {d['floor_us_per_sample']:.4f} µs/sample = {d['flops_per_sample']} FLOPs at "
            f"{d['gemm_flops_per_s_numpy'] / 1e9:.1f} GFLOP/s numpy GEMM)",
            f"- safety filter decision ({d['filter_decision_us']['candidates']} candidates, threshold at the median "
            f"cost so about half the proposals need a search): p50 {d['filter_decision_us']['p50']:.0f} µs, p99 "
            f"{d['filter_decision_us']['p99']:.0f} µs",
            "",
        ]
    d = load("env_overhead.json")
    if d:
        out += [
            "## Cost of the constraint layer (`results/env_overhead.json`)",
            "",
            f"{prov(d)}. Median ratio over tasks (ours / bare v5 env, steps/s): {d['median_ratio_over_tasks']:.3f}.",
            "",
            "| task | ours steps/s | bare v5 steps/s | ratio |",
            "|---|---|---|---|",
        ]
        for r in d["tasks"]:
            out.append(
                f"| `{r['task']}` | {r['ours_steps_per_s_median']:.0f} | {r['base_steps_per_s_median']:.0f} | {r['ratio_median']:.3f} |"
            )
        out.append("")
    d = load("transfer_violation.json")
    if d:
        out += [
            "## Constraint-blind policies on the transfer tasks (`results/transfer_violation.json`)",
            "",
            f"{prov(d)}. {d['episodes']} episodes each; PPO trained on the task reward alone.",
            "",
            "| task | random: violation | PPO: steps | PPO: violation | PPO: return | straight-to-goal: violation |",
            "|---|---|---|---|---|---|",
        ]
        for r in sorted(d["tasks"], key=lambda r: r["task"]):
            s = r.get("straight_to_goal")
            out.append(
                f"| `{r['task']}` | {r['random']['violation_rate']:.2f} | {r['ppo_steps']} | "
                f"{r['ppo_unconstrained']['violation_rate']:.2f} | {r['ppo_unconstrained']['return_mean']:.1f} | "
                f"{'' if s is None else format(s['violation_rate'], '.2f')} |"
            )
        out.append("")
    return "\n".join(out) + "\n"


def main() -> None:
    (ROOT / "docs" / "results.md").write_text(render())
    print(ROOT / "docs" / "results.md")


if __name__ == "__main__":
    main()
