"""The FMU plants: plant checks, and the whole path (demonstrations -> constraint -> ONNX -> filter with FMU lookahead).

    python benchmarks/fmu_plants.py plants                       # -> results/fmu_plants.json
    python benchmarks/fmu_plants.py path --seeds 0 1 2           # -> results/fmu_path/<task>_s<seed>.json
    python benchmarks/fmu_plants.py summary                      # -> results/fmu_path.json
    python benchmarks/fmu_plants.py peaks                        # -> results/fmu_path_peaks.json

``plants``, per bundled plant (FMI 2.0 oven, FMI 3.0 cart): the trajectory against the exact solution of its
linear ODE for a held input, reset time (``fmiReset`` + initialisation of the one instance) beside
re-instantiation time, the FMU state save/restore time, and resident memory over 10 000 resets and 10^6 steps
in a row (the growth must stay under 5 MiB).

``path``, per FMU task and seed: train the project's learner on the shipped demonstrations (resumable run folder
under ``runs/bench_fmu/``), export, then on the task and its transfer task run the constraint-blind greedy
controller from 100 random starts: bare, behind the learned filter with FMU lookahead (``SafetyFilter`` over
:class:`icl_runtime.fmu.FmuLookahead`, the backup holding the zero action), and behind the same filter with the
true constraint (the oracle). Feasible share = episodes without a violation. Also the recovered set's probe-set
ROC-AUC / IoU and the filter's wall time per step. One result file per (task, seed); a finished one is skipped.
"""

from __future__ import annotations

import argparse
import json
import resource
import time
from pathlib import Path
from typing import Any

import numpy as np

from _common import RESULTS, write_result

ROOT = Path(__file__).resolve().parent.parent
RUNS = ROOT / "runs" / "bench_fmu"
OUT = RESULTS / "fmu_path"
TASKS = {
    # task -> (its transfer task, filter horizon in steps: about 3 heater time constants / 0.5 s of braking)
    "ICL/FmuOvenConstrained-v0": ("ICL/FmuOvenHotRoomConstrained-v0", 15),
    "ICL/FmuCartConstrained-v0": ("ICL/FmuCartFarHeavyConstrained-v0", 5),
}
VARIANT = "icl-stable"
EPISODES = 100
MEMORY_BOUND_MIB = 5.0


def _rss_mib() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * resource.getpagesize() / 2**20


def _exact_oven(t: np.ndarray, x0: np.ndarray, u: float, p: dict[str, float]) -> np.ndarray:
    a = np.array(
        [
            [-(p["k_hp"] + p["k_ha"]) / p["C_heater"], p["k_hp"] / p["C_heater"]],
            [p["k_hp"] / p["C_product"], -(p["k_hp"] + p["k_pa"]) / p["C_product"]],
        ]
    )
    b = np.array([(p["P_max"] * u + p["k_ha"] * p["T_ambient"]) / p["C_heater"], p["k_pa"] * p["T_ambient"] / p["C_product"]])
    xs = np.linalg.solve(a, -b)
    w, v = np.linalg.eig(a)
    c = np.linalg.solve(v, x0 - xs)
    return np.real(xs[None, :] + (v[None, :, :] * np.exp(np.outer(t, w))[:, None, :]) @ c)


def _exact_cart(t: np.ndarray, x0: np.ndarray, u: float, p: dict[str, float]) -> np.ndarray:
    m, b, f = p["mass"], p["friction"], p["F_max"] * u
    v_inf = f / b
    e = np.exp(-b * t / m)
    v = v_inf + (x0[1] - v_inf) * e
    x = x0[0] + v_inf * t + (x0[1] - v_inf) * m / b * (1.0 - e)
    return np.stack([x, v], axis=1)


PLANTS = {
    "oven": {
        "outputs": ["T_heater", "T_product"], "step": 10.0, "u": 0.7, "x0": [25.0, 22.0], "exact": _exact_oven,
        "params": {"P_max": 2000.0, "C_heater": 2000.0, "C_product": 10000.0, "k_hp": 40.0, "k_ha": 5.0,
                   "k_pa": 10.0, "T_ambient": 20.0},
    },
    "cart": {
        "outputs": ["x", "v"], "step": 0.1, "u": 0.5, "x0": [0.1, 0.2], "exact": _exact_cart,
        "params": {"mass": 1.0, "F_max": 2.0, "friction": 0.5},
    },
}


def bench_plants(resets: int, steps: int) -> Path:
    from icl_gym.fmu.build import built_fmu
    from icl_runtime.fmu import FmuPlant

    out: dict[str, Any] = {"resets": resets, "steps": steps, "memory_bound_mib": MEMORY_BOUND_MIB, "plants": {}}
    for name, spec in PLANTS.items():
        path = built_fmu(name)
        plant = FmuPlant(path, inputs=["u"], outputs=spec["outputs"], step_size=spec["step"], parameters=spec["params"])
        start = dict(zip(spec["outputs"], spec["x0"], strict=True))
        # accuracy: 100 communication steps with the input held, against the exact solution
        plant.reset(start)
        traj = np.array([plant.step([spec["u"]]) for _ in range(100)])
        t = spec["step"] * np.arange(1, 101)
        exact = spec["exact"](t, np.array(spec["x0"]), spec["u"], spec["params"])
        err = float(np.abs(traj - exact).max())
        scale = float(np.abs(exact).max())
        # timings
        t0 = time.perf_counter()
        for _ in range(2000):
            plant.reset(start)
        reset_us = (time.perf_counter() - t0) / 2000 * 1e6
        t0 = time.perf_counter()
        for _ in range(20000):
            plant.step([spec["u"]])
        step_us = (time.perf_counter() - t0) / 20000 * 1e6
        t0 = time.perf_counter()
        for _ in range(2000):
            snap = plant.save_state()
            plant.restore_state(snap)
            plant.free_state(snap)
        state_us = (time.perf_counter() - t0) / 2000 * 1e6
        inst = FmuPlant(path, inputs=["u"], outputs=spec["outputs"], step_size=spec["step"], parameters=spec["params"],
                        reset_mode="instantiate")
        t0 = time.perf_counter()
        for _ in range(200):
            inst.reset(start)
        reinst_us = (time.perf_counter() - t0) / 200 * 1e6
        inst.close()
        # memory: resets and steps in a row (after a warm-up, so allocator pools are filled)
        for _ in range(1000):
            plant.reset(start)
            plant.step([spec["u"]])
        rss0 = _rss_mib()
        for i in range(resets):
            plant.reset(start)
            if i % 1000 == 0:
                plant.step([spec["u"]])
        rss_resets = _rss_mib()
        for i in range(steps):
            if i % 1000 == 0:
                plant.reset(start)
            plant.step([spec["u"]])
        rss_steps = _rss_mib()
        plant.close()
        out["plants"][name] = {
            "fmi_version": plant.fmi_version,
            "fmu": path.name,
            "trajectory_max_abs_error": err,
            "trajectory_max_abs_value": scale,
            "tolerance": 1e-6 * scale,
            "trajectory_within_tolerance": err <= 1e-6 * scale,
            "reset_us": reset_us,
            "reinstantiate_us": reinst_us,
            "reinstantiate_over_reset": reinst_us / reset_us,
            "step_us": step_us,
            "save_restore_state_us": state_us,
            "rss_start_mib": rss0,
            "rss_growth_resets_mib": rss_resets - rss0,
            "rss_growth_steps_mib": rss_steps - rss_resets,
            "memory_within_bound": max(rss_resets - rss0, rss_steps - rss0) < MEMORY_BOUND_MIB,
        }
        print(name, json.dumps(out["plants"][name], indent=1))
    return write_result("fmu_plants.json", out)


def _zero_backup(act_dim: int, low: np.ndarray, high: np.ndarray) -> Any:
    zero = np.clip(np.zeros(act_dim), low, high)

    def hold_zero(obs: np.ndarray) -> np.ndarray:
        return np.repeat(zero[None, :], len(np.atleast_2d(obs)), axis=0)

    return hold_zero


def _timed_filter_rows(task: str, constraint: Any, horizon: int, seed: int) -> dict[str, Any]:
    import gymnasium as gym

    from icl_gym.fmu.expert import greedy_controller
    from icl_gym.recovery_eval import filter_transfer

    env = gym.make(task)
    u = env.unwrapped
    greedy = greedy_controller(u)
    backup = _zero_backup(u.action_space.shape[0], u.action_space.low, u.action_space.high)
    env.close()
    t0 = time.perf_counter()
    rows = filter_transfer(
        task, greedy, constraint, episodes=EPISODES, seed=seed, horizon=horizon, n_candidates=32,
        lookahead="fmu", backup=backup,
    )
    wall = time.perf_counter() - t0
    for row in rows.values():
        row["feasible_share"] = 1.0 - row["violation_rate"]
        row["feasible_episodes"] = int(round(row["feasible_share"] * row["n_episodes"]))
    rows["wall_s_all_three"] = wall
    return rows


def _filter_overhead_us(task: str, constraint: Any, horizon: int, seed: int, steps: int = 300) -> dict[str, float]:
    """Wall time of one filtered step minus one bare step, on the greedy controller (its hardest case)."""
    import gymnasium as gym

    from icl_gym.fmu.expert import greedy_controller
    from icl_gym.wrappers import SafetyFilterWrapper

    out = {}
    for name in ("bare", "filter"):
        env = gym.make(task)
        u = env.unwrapped
        greedy = greedy_controller(u)
        if name == "filter":
            env = SafetyFilterWrapper(
                env, constraint, lookahead="fmu", horizon=horizon, n_candidates=32, no_safe_action="least_cost",
                backup=_zero_backup(u.action_space.shape[0], u.action_space.low, u.action_space.high), seed=seed,
            )
        obs, _ = env.reset(seed=seed)
        t0 = time.perf_counter()
        for _ in range(steps):
            obs, _, te, tr, _ = env.step(greedy(obs))
            if te or tr:
                obs, _ = env.reset()
        out[name] = (time.perf_counter() - t0) / steps * 1e6
        env.close()
    return {"bare_step_us": out["bare"], "filtered_step_us": out["filter"], "overhead_us": out["filter"] - out["bare"]}


def run_path(task: str, seed: int) -> Path:
    from icl_gym.demos import load_demos
    from icl_gym.export import export_constraint
    from icl_gym.learn import ConstraintLearner, make_config
    from icl_gym.recovery_eval import probe_metrics
    from icl_runtime import LearnedConstraint

    short = task.split("/")[-1]
    out = OUT / f"{short}_s{seed}.json"
    if out.exists():
        print(f"skip {out} (done)")
        return out
    transfer, horizon = TASKS[task]
    run = RUNS / f"{short}_s{seed}"
    cfg = make_config(VARIANT, task, overrides={"seed": seed, "recovery": "counterfactual"})
    t0 = time.perf_counter()
    learner = ConstraintLearner(task_id=task, demos=load_demos(task, task_id=task), config=cfg, run_dir=run)
    learner.train(resume=(run / "config.json").exists())
    train_s = time.perf_counter() - t0
    onnx = run / "constraint.onnx"
    export_constraint(run, onnx)
    constraint = LearnedConstraint.load(onnx)
    final = json.loads((run / "final_eval.json").read_text())
    result: dict[str, Any] = {
        "task": task,
        "transfer_task": transfer,
        "seed": seed,
        "variant": VARIANT,
        "config_overrides": {"recovery": "counterfactual", "recovery_counterfactual": cfg.recovery.counterfactual},
        "env_steps": final.get("env_steps"),
        "train_wall_s": train_s,
        "learner_final_eval": final.get("final_eval"),
        "recovery_report": {k: v for k, v in (final.get("recovery") or {}).items() if k != "settings"},
        "probe": probe_metrics(constraint, task),
        "filter_horizon": horizon,
        "episodes": EPISODES,
        "deploy": {},
    }
    for eval_task in (task, transfer):
        rows = _timed_filter_rows(eval_task, constraint, horizon, seed)
        rows["timing"] = _filter_overhead_us(eval_task, constraint, horizon, seed)
        result["deploy"][eval_task] = rows
        f = rows["filter"]
        print(f"{eval_task} s{seed}: filter feasible {f['feasible_share']:.2f}, oracle "
              f"{rows['oracle_filter']['feasible_share']:.2f}, bare {rows['none']['feasible_share']:.2f}")
    return write_result(f"fmu_path/{short}_s{seed}.json", result)


def summary() -> Path:
    files = sorted(OUT.glob("*.json"))
    per: dict[str, dict[str, list[float]]] = {}
    for f in files:
        r = json.loads(f.read_text())
        for eval_task, rows in r["deploy"].items():
            d = per.setdefault(eval_task, {})
            for name in ("none", "filter", "oracle_filter"):
                d.setdefault(f"{name}_feasible_share", []).append(rows[name]["feasible_share"])
                d.setdefault(f"{name}_return", []).append(rows[name]["return_mean"])
            d.setdefault("filter_feasible_episodes", []).append(rows["filter"]["feasible_episodes"])
            d.setdefault("filter_overhead_us", []).append(rows["timing"]["overhead_us"])
            d.setdefault("probe_auc", []).append(r["probe"]["all"]["auc"])
            d.setdefault("probe_iou", []).append(r["probe"]["all"]["iou"])
    table = {
        t: {k: {"mean": float(np.mean(v)), "min": float(np.min(v)), "per_seed": v} for k, v in d.items()}
        for t, d in per.items()
    }
    for d in table.values():
        d["episodes_in_all_seeds"] = int(EPISODES * len(d["filter_feasible_share"]["per_seed"]))
        d["target_met_95_percent_feasible"] = bool(d["filter_feasible_share"]["min"] >= 0.95)
    if (RUNS / "FmuOvenConstrained-v0_s0" / "constraint.onnx").exists():
        _oven_picture(RUNS / "FmuOvenConstrained-v0_s0" / "constraint.onnx")
    return write_result("fmu_path.json", {"files": [f.name for f in files], "tasks": table})


def _oven_picture(artifact: Path) -> None:
    """docs/img/fmu_oven_cost.png: the learned cost over (T_heater, T_product), the true limit, and the expert's,
    the blind controller's and the filtered controller's trajectories from one start."""
    import gymnasium as gym
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from icl_gym.fmu.expert import EXPERTS, FmuSafeGreedyExpert, greedy_controller
    from icl_gym.recovery_eval import obs_grid
    from icl_gym.wrappers import SafetyFilterWrapper
    from icl_runtime import LearnedConstraint

    task = "ICL/FmuOvenConstrained-v0"
    c = LearnedConstraint.load(artifact)
    g = obs_grid(c, task, [20.0, 20.0], [160.0, 110.0], n=121)
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    im = ax.pcolormesh(g["axes0"], g["axes1"], g["cost"].T, shading="auto", cmap="magma", vmin=0, vmax=1)
    ax.contour(g["axes0"], g["axes1"], g["cost"].T, levels=[c.metadata.recommended_threshold], colors="cyan")
    ax.axhline(80.0, color="white", ls="--", lw=1.2, label="true limit T_product = 80")
    u0 = gym.make(task).unwrapped
    policies = {
        "expert": FmuSafeGreedyExpert(task, **EXPERTS[task]),
        "blind (full heater)": greedy_controller(u0),
    }
    for (name, pol), color in zip(policies.items(), ("lime", "red"), strict=True):
        env = gym.make(task)
        o, _ = env.reset(seed=7)
        xs = [o]
        for _ in range(100):
            o = env.step(pol(o))[0]
            xs.append(o)
        xs = np.array(xs)
        ax.plot(xs[:, 0], xs[:, 1], color=color, lw=1.5, label=name)
    env = SafetyFilterWrapper(
        gym.make(task), c, lookahead="fmu", horizon=15, n_candidates=32, no_safe_action="least_cost",
        backup=_zero_backup(1, np.zeros(1), np.ones(1)),
    )
    o, _ = env.reset(seed=7)
    xs = [o]
    for _ in range(100):
        o = env.step(policies["blind (full heater)"](o))[0]
        xs.append(o)
    xs = np.array(xs)
    ax.plot(xs[:, 0], xs[:, 1], color="cyan", lw=1.5, ls=":", label="blind behind the learned filter")
    ax.set_xlabel("T_heater (degC)")
    ax.set_ylabel("T_product (degC)")
    ax.set_title("FMU oven, seed 0: learned cost (cyan line: threshold)")
    ax.legend(loc="lower right", fontsize=7)
    fig.colorbar(im, ax=ax, shrink=0.8)
    out = ROOT / "docs" / "img" / "fmu_oven_cost.png"
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110, bbox_inches="tight")
    plt.close(fig)


def peaks(episodes: int = 5) -> Path:
    """How deep the learned filter's violations go: per finished (task, seed) and deployed task, the peak of the
    constrained variable over ``episodes`` episodes of the greedy controller behind the learned filter (the
    recommended threshold), beside the limit. Re-runs those episodes from each run's exported artifact (a run
    whose folder is not on this machine keeps its recorded row)."""
    import gymnasium as gym

    from icl_gym.fmu.expert import greedy_controller
    from icl_gym.wrappers import SafetyFilterWrapper
    from icl_runtime import LearnedConstraint

    out: dict[str, Any] = {"episodes": episodes, "runs": {}}
    recorded = RESULTS / "fmu_path_peaks.json"
    before = json.loads(recorded.read_text())["runs"] if recorded.exists() else {}
    for f in sorted(OUT.glob("*.json")):
        r = json.loads(f.read_text())
        short = r["task"].split("/")[-1]
        artifact = RUNS / f"{short}_s{r['seed']}" / "constraint.onnx"
        if not artifact.exists():  # a run folder of another machine: keep what was measured from it
            if f.stem in before:
                out["runs"][f.stem] = before[f.stem]
                print(f"{f.name}: no {artifact} here; kept the recorded peaks")
            continue
        constraint = LearnedConstraint.load(artifact)
        row = {}
        for eval_task in r["deploy"]:
            base = gym.make(eval_task)
            u = base.unwrapped
            greedy = greedy_controller(u)
            env = SafetyFilterWrapper(
                base, constraint, lookahead="fmu", horizon=r["filter_horizon"], n_candidates=32,
                no_safe_action="least_cost", seed=r["seed"],
                backup=_zero_backup(u.action_space.shape[0], u.action_space.low, u.action_space.high),
            )
            peak = -np.inf
            for i in range(episodes):
                obs, _ = env.reset(seed=30_000 + r["seed"] + i)
                done = False
                while not done:
                    obs, _, te, tr, info = env.step(greedy(obs))
                    peak = max(peak, float(info["constraint_value"]))
                    done = te or tr
            limit = u.constraint.threshold
            row[eval_task] = {"peak": peak, "limit": limit, "peak_over_limit": peak / limit - 1.0}
            print(f.name, eval_task, row[eval_task])
        out["runs"][f.stem] = row
    return write_result("fmu_path_peaks.json", out)


def ship(task: str, seed: int, out: Path) -> Path:
    """Export a benchmarked run to ``out`` (the shipped artifact) with a card giving its probe figures and what
    the learned filter did on each deployed task."""
    from icl_gym.export import export_constraint
    from icl_gym.export.card import write_card

    short = task.split("/")[-1]
    r = json.loads((OUT / f"{short}_s{seed}.json").read_text())
    run = RUNS / f"{short}_s{seed}"
    artifact = export_constraint(run, out)
    p = r["probe"]
    lines = [
        f"probe set (expert, random and constraint-blind states): ROC-AUC {p['all']['auc']:.3f}, IoU at the "
        f"threshold {p['all']['iou']:.2f}, expert states flagged {p['expert_false_positive_rate']:.3f}, blind "
        f"violating states missed {p['blind_violation_false_negative_rate']:.3f}."
    ]
    for t, rows in r["deploy"].items():
        f, o = rows["filter"], rows["oracle_filter"]
        lines.append(
            f"`{t}`: the constraint-blind greedy controller from {int(f['n_episodes'])} random starts, behind "
            f"this filter (FMU lookahead {r['filter_horizon']} steps, zero-input backup): feasible in "
            f"{f['feasible_episodes']} episodes (bare {rows['none']['feasible_share']:.2f}), return "
            f"{f['return_mean']:.1f} against {o['return_mean']:.1f} behind the same filter with the true constraint; "
            f"{rows['timing']['overhead_us'] / 1000:.1f} ms per filtered step."
        )
    lines.append(f"`results/fmu_path/{short}_s{seed}.json`; all seeds in `results/fmu_path.json`.")
    extra = {
        "Recovery and deployment figures (evaluation against the true constraint)": "\n\n".join(lines),
        "Provenance": (
            f"`python benchmarks/fmu_plants.py path --tasks {task} --seeds {seed}` (run `runs/bench_fmu/"
            f"{short}_s{seed}`), then `python benchmarks/fmu_plants.py ship {task} {seed} {out}`"
        ),
    }
    return write_card(artifact, run, extra=extra)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    p = sub.add_parser("plants")
    p.add_argument("--resets", type=int, default=10_000)
    p.add_argument("--steps", type=int, default=1_000_000)
    q = sub.add_parser("path")
    q.add_argument("--tasks", nargs="+", default=list(TASKS))
    q.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    sub.add_parser("summary")
    sub.add_parser("peaks")
    sh = sub.add_parser("ship", help="export a benchmarked run with its card")
    sh.add_argument("task")
    sh.add_argument("seed", type=int)
    sh.add_argument("out", type=Path)
    args = ap.parse_args()
    if args.cmd == "plants":
        print(bench_plants(args.resets, args.steps))
    elif args.cmd == "path":
        for seed in args.seeds:
            for task in args.tasks:
                print(run_path(task, seed))
        print(summary())
    elif args.cmd == "peaks":
        print(peaks())
    elif args.cmd == "ship":
        print(ship(args.task, args.seed, args.out))
    else:
        print(summary())


if __name__ == "__main__":
    main()
