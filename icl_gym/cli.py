"""The ``icl-gym`` command. It reads arguments and files at the edge and calls the library; nothing imports it.

Errors: the project's typed errors (a bad task id, config, dataset, run folder or artifact) print one line
``icl-gym: error: <Type>: <message>`` on stderr and exit with :data:`EXIT_USER_ERROR`; ``--debug`` shows the
traceback instead. Anything else is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

EXIT_USER_ERROR = 3


def _user_errors() -> tuple[type[BaseException], ...]:
    from gymnasium import error as gym_error

    from icl_gym.demos.dataset import DemoError
    from icl_gym.export.onnx_export import ExportVerificationError
    from icl_gym.fmu.build import FmuBuildError
    from icl_gym.learn.config import ConfigError
    from icl_gym.learn.recovery import RecoveryError
    from icl_gym.learn.rundir import RunDirError
    from icl_gym.stats import StatsError
    from icl_gym.sweep.spec import SweepError
    from icl_gym.tasks import RegistryError, TaskConfigError, UnknownTaskError
    from icl_runtime import RuntimeModelError

    return (
        DemoError,
        ConfigError,
        RecoveryError,
        RunDirError,
        RegistryError,
        TaskConfigError,
        UnknownTaskError,
        RuntimeModelError,
        ExportVerificationError,
        FmuBuildError,
        SweepError,
        StatsError,
        CliError,
        gym_error.Error,
    )


class CliError(ValueError):
    """A command-line value out of range or malformed (named with expected and actual)."""


def _positive(name: str, value: int | None) -> None:
    if value is not None and value <= 0:
        raise CliError(f"{name}: expected a positive number, got {value}")


def _check_task(task_id: str) -> None:
    from icl_gym.tasks import task_definition

    task_definition(task_id)


def _validate(args: argparse.Namespace) -> None:
    """Every numeric flag and task id, before any work starts."""
    for name in ("task", "source_task", "source", "expert_set"):
        if isinstance(getattr(args, name, None), str) and getattr(args, name).startswith(("ICL/", "icl_gym:")):
            _check_task(getattr(args, name))
    if getattr(args, "command", None) in ("train", "transfer", "quickstart"):
        for name in ("steps", "learn_steps", "transfer_steps"):
            _positive(f"--{name.replace('_', '-')}", getattr(args, name, None))
    if getattr(args, "command", None) == "transfer" and args.penalty_ramp is not None:
        start, end = args.penalty_ramp
        if not 0 <= start <= end:
            raise CliError(f"--penalty-ramp: expected START END with 0 <= START <= END, got {start} {end}")
    if getattr(args, "command", None) == "transfer" and args.penalty_select != "last" and args.penalty_ramp is None:
        raise CliError(f"--penalty-select {args.penalty_select}: expected --penalty-ramp START END with it")
    if getattr(args, "command", None) == "tasks":
        if args.rollout < 0:
            raise CliError(f"--rollout: expected >= 0, got {args.rollout}")
    if getattr(args, "command", None) == "export" and not 0.0 < args.threshold_quantile < 1.0:
        raise CliError(f"--threshold-quantile: expected a number in (0, 1), got {args.threshold_quantile}")
    if getattr(args, "command", None) == "demos" and getattr(args, "episodes", None) is not None:
        _positive("--episodes", args.episodes)


def _table(rows: list[dict[str, Any]], columns: list[str]) -> str:
    widths = {c: max(len(c), *(len(str(r[c])) for r in rows)) for c in columns}
    lines = ["  ".join(c.ljust(widths[c]) for c in columns), "  ".join("-" * widths[c] for c in columns)]
    lines += ["  ".join(str(r[c]).ljust(widths[c]) for c in columns) for r in rows]
    return "\n".join(lines)


def task_rows(family: str | None = None, rollout_episodes: int = 0, seed: int = 0) -> list[dict[str, Any]]:
    """One row per registered task; with ``rollout_episodes`` > 0, a uniform-random policy's metrics too."""
    import gymnasium as gym
    from tqdm import tqdm

    from icl_gym.metrics import run_episodes, summarize
    from icl_gym.tasks import registered_ids, task_definition

    rows = []
    ids = registered_ids(family)
    from icl_gym.fmu.build import FmuBuildError

    for task_id in tqdm(ids, desc="tasks", disable=rollout_episodes == 0, unit="task"):
        d = task_definition(task_id)
        try:
            env = gym.make(task_id)
        except FmuBuildError as exc:  # an FMU task on a machine without a C compiler: listed, not made
            rows.append({"id": task_id, "family": d.family, "obs": "?", "act": "?", "steps": d.max_episode_steps,
                         "constraint": d.constraint.describe(), "unavailable": str(exc)})
            continue
        obs_shape, act_shape = env.observation_space.shape or (0,), env.action_space.shape or (0,)
        row: dict[str, Any] = {
            "id": task_id,
            "family": d.family,
            "obs": obs_shape[0],
            "act": act_shape[0],
            "steps": d.max_episode_steps,
            "constraint": d.constraint.describe(),
        }
        if rollout_episodes:
            space = env.action_space
            space.seed(seed)

            def random_policy(_obs: Any, space: Any = space) -> Any:
                return space.sample()

            stats = summarize(run_episodes(env, random_policy, rollout_episodes, seed=seed))
            row.update(
                random_return=round(stats["return_mean"], 2),
                random_feasible=round(stats["feasible_return_mean"], 2),
                random_violation=round(stats["violation_rate"], 2),
            )
        env.close()
        rows.append(row)
    return rows


def _cmd_tasks(args: argparse.Namespace) -> int:
    rows = task_rows(args.family, args.rollout, args.seed)
    cols = ["id", "family", "obs", "act", "steps", "constraint"]
    if args.rollout:
        cols += ["random_return", "random_feasible", "random_violation"]
    print(_table(rows, cols))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)
    return 0


def _cmd_demos(args: argparse.Namespace) -> int:
    from icl_gym.demos import load_demos

    if args.demos_command == "info":
        ds = load_demos(args.source)
        meta = {k: v for k, v in ds.metadata.items() if k != "episode_seeds"}
        print(json.dumps({**meta, "recomputed": ds.statistics()}, indent=2))
        return 0
    if args.demos_command == "mix":
        from icl_gym.demos.dataset import mix_suboptimal

        mixed = mix_suboptimal(
            load_demos(args.expert_set), load_demos(args.other), args.fraction, seed=args.seed
        )
        print(mixed.save(args.out))
        return 0
    if args.demos_command == "train-expert":
        from icl_gym.demos.expert import evaluate_expert, train_expert

        train_expert(args.task, args.out, seed=args.seed, total_steps=args.steps, resume=args.resume)
        print(json.dumps(evaluate_expert(args.out), indent=2))
        return 0
    if args.demos_command == "export" or (args.demos_command == "import" and args.minari):
        return _cmd_demos_minari(args)
    if args.demos_command == "import":
        return _cmd_demos_import(args)
    return _cmd_demos_make(args)


def _cmd_demos_import(args: argparse.Namespace) -> int:
    """``demos import --format icrl-benchmark | malik``."""
    from icl_gym.demos.dataset import check_fits_task
    from icl_gym.demos.importers import import_benchmark_zip, import_malik_pickle

    if not args.path or not args.format or not args.task:
        raise CliError("import: expected PATH, --task and --format (or --minari DATASET_ID)")
    if args.format == "icrl-benchmark":
        ds = import_benchmark_zip(args.path, args.task)
    else:
        cols = None
        if args.obs_columns:
            lo, sep, hi = args.obs_columns.partition(":")
            if not sep or not lo.isdigit() or not hi.isdigit():
                raise CliError(f"--obs-columns: expected START:STOP (e.g. 0:29), got {args.obs_columns!r}")
            cols = (int(lo), int(hi))
        tol = None if args.replay_tolerance < 0 else args.replay_tolerance
        ds = import_malik_pickle(args.path, args.task, obs_columns=cols, replay_tolerance=tol)
    check_fits_task(ds, args.task)
    print(ds.save(args.out))
    return 0


def _cmd_demos_make(args: argparse.Namespace) -> int:
    """``demos make``: roll out the scripted expert or a trained one."""
    from icl_gym.demos.collect import collect_demos
    from icl_gym.demos.dataset import shipped_path

    if args.expert == "scripted":
        from icl_gym.demos.collect import scripted_expert

        policy, expert = scripted_expert(args.task)
    else:
        from icl_gym.demos.expert import evaluate_expert, load_expert

        policy, record = load_expert(args.expert)
        expert = {
            "kind": str(record.get("algo", "ppo")).upper() + " on the terminate_on_violation env",
            "path": args.expert,
            "seed": record["seed"],
            "training_steps": record["num_timesteps"],
            "training_wall_s": record.get("wall_s"),
            "config": record["config"],
            "eval_10_episodes": evaluate_expert(args.expert),
        }
    command = (
        f"icl-gym demos make {args.task} --expert {args.expert} --episodes {args.episodes} --seed {args.seed}"
    )
    ds = collect_demos(args.task, policy, args.episodes, seed=args.seed, expert=expert, command=command)
    print(ds.save(args.out or shipped_path(args.task)))
    return 0


def _cmd_demos_minari(args: argparse.Namespace) -> int:
    """``demos export`` (to Minari) and ``demos import --minari``."""
    from icl_gym.demos import load_demos
    from icl_gym.demos.minari_io import from_minari, to_minari

    if args.demos_command == "export":
        mds = to_minari(load_demos(args.source), args.minari, root=args.minari_root)
        print(f"{mds.spec.dataset_id}: {mds.total_episodes} episodes, {mds.total_steps} steps")
        return 0
    if args.path or args.format:
        raise CliError("--minari: expected a dataset id instead of PATH and --format")
    print(from_minari(args.minari, task_id=args.task, root=args.minari_root).save(args.out))
    return 0


def _cmd_fmu(args: argparse.Namespace) -> int:
    from icl_gym.fmu.build import build, built_fmu, bundled_plants, write_source_fmu

    if args.fmu_command == "list":
        for name in bundled_plants():
            print(name)
        return 0
    if args.source:
        if not args.out:
            raise CliError("--source: expected --out PATH for the source FMU")
        print(write_source_fmu(args.name, args.out))
    else:
        print(build(args.name, args.out) if args.out else built_fmu(args.name))
    return 0


def parse_set(items: list[str]) -> dict[str, Any]:
    """``--set FIELD=JSON`` items as config overrides (``sac.lr=3e-4``, ``sac.precision='"bfloat16"'``)."""
    overrides: dict[str, Any] = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or not key:
            raise CliError(f"--set: expected FIELD=JSON, got {item!r}")
        try:
            overrides[key] = json.loads(value)
        except json.JSONDecodeError as exc:
            raise CliError(
                f"--set {key}: the value must be JSON (strings in double quotes, e.g. {key}='\"text\"'), got "
                f"{value!r} ({exc.msg})"
            ) from None
    return overrides


def _cmd_train(args: argparse.Namespace) -> int:
    from icl_gym.demos import load_demos
    from icl_gym.learn import ConstraintLearner, make_config

    overrides: dict[str, Any] = {"seed": args.seed}
    if args.steps is not None:
        overrides["total_steps"] = args.steps
    overrides.update(parse_set(args.set or []))
    cfg = make_config(args.variant, args.task, overrides=overrides, config_file=args.config)
    demos = load_demos(args.demos or args.task, task_id=args.task)
    learner = ConstraintLearner(task_id=args.task, demos=demos, config=cfg, run_dir=args.out)
    result = learner.train(resume=args.resume, overwrite=args.overwrite)
    if result is not None:
        print(json.dumps(result, indent=2))
    return 0


def _cmd_recover(args: argparse.Namespace) -> int:
    from icl_gym.learn import open_run

    report = open_run(args.run_dir).refit_recovery()
    print(json.dumps({k: v for k, v in report.items() if k != "settings"}, indent=2))
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from icl_gym.export import export_constraint

    key = None
    if args.sign_key_file is not None:
        from pathlib import Path

        path = Path(args.sign_key_file)
        if not path.is_file():
            raise CliError(f"--sign-key-file: expected a file holding the secret key, got {path}")
        key = path.read_bytes().strip()
        if len(key) < 16:
            raise CliError(f"--sign-key-file: expected a key of at least 16 bytes, got {len(key)}")
    out = export_constraint(args.run_dir, args.out, threshold_quantile=args.threshold_quantile, sign_key=key)
    print(out)
    if args.card:
        from icl_gym.export.card import write_card

        print(write_card(out, args.run_dir, key=key))
    return 0


def _cmd_transfer(args: argparse.Namespace) -> int:
    from icl_gym.transfer import train_and_evaluate

    ramp = None if args.penalty_ramp is None else tuple(args.penalty_ramp)
    rows = [
        train_and_evaluate(
            args.task, m, args.model, steps=args.steps, seed=args.seed, progress=True,
            penalty_ramp=ramp if m in ("penalty", "true") else None,
            select=args.penalty_select if ramp is not None and m in ("penalty", "true") else "last",
        )
        for m in args.modes
    ]
    print(_table(rows, ["task", "mode", "seed", "return_mean", "feasible_return_mean", "violation_rate"]))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=2)
    return 0


def _cmd_quickstart(args: argparse.Namespace) -> int:
    import logging

    from icl_gym.quickstart import QuickstartConfig, format_table, run_quickstart

    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s: %(message)s")
    logging.getLogger("icl_gym").setLevel(logging.INFO)  # our progress lines, not every library's
    cfg = QuickstartConfig(learn_steps=args.learn_steps, transfer_steps=args.transfer_steps, seed=args.seed)
    result = run_quickstart(args.out, cfg, overwrite=args.overwrite)
    print(format_table(result))
    print(
        f"artifact: {result['artifact']}\ncost map: {args.out}/cost_map.png\nresults:  {args.out}/transfer.json"
    )
    if args.require_safe_filter and not result["filter_safe"]:
        print("icl-gym: error: the filter row is not safe (see the table)", file=sys.stderr)
        return 1
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    import logging
    from pathlib import Path

    from icl_gym.sweep import load_spec, run_sweep
    from icl_gym.sweep.runner import pending_runs, select_runs

    _positive("--workers", args.workers)
    logging.basicConfig(level=logging.WARNING, format="%(asctime)s %(name)s: %(message)s")
    logging.getLogger("icl_gym").setLevel(logging.INFO)
    spec = load_spec(args.spec)
    out = Path(args.out or f"runs/sweeps/{spec.name}")
    if args.list:
        todo = {k.run_id for k in pending_runs(spec, out)}
        for k in select_runs(spec.runs(), args.only):
            print(f"{'todo' if k.run_id in todo else 'done'}  {k.run_id}")
        return 0
    if args.summary_only:
        from icl_gym.sweep.summary import write_summary

        summary = write_summary(spec, out)
    else:
        summary = run_sweep(
            spec, out, runs_dir=args.runs_dir, address=args.address, workers=args.workers, only=args.only
        )
    if not args.no_plots:
        from icl_gym.sweep.plots import plot_sweep

        for p in plot_sweep(out, args.runs_dir):
            print(p)
    print(f"{out / 'summary.json'}: {summary['n_results']} results, {len(summary['missing'])} missing")
    return 0


def _add_tasks_command(sub: Any) -> None:
    """icl-gym tasks."""
    p = sub.add_parser("tasks", help="list every registered constrained task")
    from icl_gym.tasks.registry import FAMILIES

    p.add_argument("--family", choices=list(FAMILIES), default=None)
    p.add_argument(
        "--rollout",
        type=int,
        default=0,
        metavar="N",
        help="also roll a uniform-random policy for N episodes per task",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", default=None, metavar="PATH", help="also write the table as JSON")
    p.set_defaults(func=_cmd_tasks)


def _add_demos_commands(sub: Any) -> None:
    """icl-gym demos make / mix / train-expert / import / export / info."""
    p = sub.add_parser("demos", help="make, import or inspect demonstration datasets")
    dsub = p.add_subparsers(dest="demos_command", required=True)
    q = dsub.add_parser("make", help="roll out an expert and keep violation-free episodes")
    q.add_argument("task")
    q.add_argument(
        "--expert", default="scripted", help="'scripted' (2-D task) or an expert directory from train-expert"
    )
    q.add_argument("--episodes", type=int, default=50)
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--out", default=None, help="default: the shipped dataset's path")
    q = dsub.add_parser(
        "mix", help="replace a fraction of expert episodes with sub-optimal ones (robustness study)"
    )
    q.add_argument("expert_set", help="expert dataset (task id or path)")
    q.add_argument("other", help="sub-optimal / violating dataset of the same task (path)")
    q.add_argument("--fraction", type=float, required=True)
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--out", required=True)
    q = dsub.add_parser("train-expert", help="train the task's expert recipe (expert_configs.toml: SAC or PPO) on its terminate_on_violation env")
    q.add_argument("task")
    q.add_argument("--out", required=True, help="expert directory (state dicts + normaliser, no pickle)")
    q.add_argument("--steps", type=int, default=None, help="default: icl_gym/demos/expert_configs.toml")
    q.add_argument("--seed", type=int, default=0)
    q.add_argument("--resume", action="store_true")
    q = dsub.add_parser(
        "import",
        help="import the benchmark's or Malik et al.'s pickles (restricted unpickler), or a Minari dataset",
    )
    q.add_argument("path", nargs="?", default=None, help="the file or folder to import (not with --minari)")
    q.add_argument("--task", default=None, help="the task the data is for (a Minari set from icl-gym records it)")
    q.add_argument("--format", choices=["icrl-benchmark", "malik"], default=None)
    q.add_argument("--minari", default=None, metavar="DATASET_ID", help="import this Minari dataset (offline)")
    q.add_argument("--minari-root", default=None, help="Minari's datasets folder (default: $MINARI_DATASETS_PATH)")
    q.add_argument("--out", required=True)
    q.add_argument(
        "--obs-columns", help="malik: keep observation columns START:STOP (Malik's 113-dim Ant: 0:29)"
    )
    q.add_argument(
        "--replay-tolerance", type=float, default=1e-2,
        help="malik: refuse an import whose median replay error is over this (negative: never refuse)",
    )
    q = dsub.add_parser("export", help="write a dataset (task id or path) as a Minari dataset (offline)")
    q.add_argument("source")
    q.add_argument(
        "--minari", nargs="?", const=None, default=None, metavar="DATASET_ID",
        help="the Minari dataset id (default: icl-gym/<Task>/expert-v<N>)",
    )
    q.add_argument("--minari-root", default=None, help="Minari's datasets folder (default: $MINARI_DATASETS_PATH)")
    q = dsub.add_parser("info", help="metadata and recomputed statistics of a dataset (task id or path)")
    q.add_argument("source")
    p.set_defaults(func=_cmd_demos)


def _add_fmu_commands(sub: Any) -> None:
    """icl-gym fmu list / build."""
    p = sub.add_parser("fmu", help="icl-gym's FMU plants: list them, build one (binary or source FMU)")
    fsub = p.add_subparsers(dest="fmu_command", required=True)
    fsub.add_parser("list", help="the bundled plants")
    q = fsub.add_parser("build", help="build a bundled plant's FMU (default: into the cache) and print its path")
    q.add_argument("name")
    q.add_argument("--out", help="write the FMU here instead of the cache")
    q.add_argument("--source", action="store_true", help="write the source FMU (no binaries) to --out")
    p.set_defaults(func=_cmd_fmu)


def _add_learn_commands(sub: Any) -> None:
    """icl-gym train / recover / export."""
    from icl_gym.learn.config import VARIANTS

    p = sub.add_parser("train", help="learn a constraint from demonstrations")
    p.add_argument("task")
    p.add_argument("--variant", default="irl-plus", choices=sorted(VARIANTS))
    p.add_argument("--demos", default=None, help="dataset path (default: the task's shipped set)")
    p.add_argument("--steps", type=int, default=None, help="total env steps (default: the config's)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="run directory")
    p.add_argument("--config", default=None, help="TOML file with a [learner] table of overrides")
    p.add_argument("--set", action="append", metavar="FIELD=JSON", help="override one config field: section.name (e.g. sac.lr) or its flat name (sac_lr)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="write into a non-empty --out that is not a run (never deletes files the run did not write)",
    )
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser(
        "recover", help="re-fit a finished run's recovered constraint from its recorded evidence (no retraining)"
    )
    p.add_argument("run_dir")
    p.set_defaults(func=_cmd_recover)

    p = sub.add_parser("export", help="export a finished run's constraint to ONNX (verified)")
    p.add_argument("run_dir")
    p.add_argument("--out", required=True)
    p.add_argument("--threshold-quantile", type=float, default=0.99)
    p.add_argument(
        "--sign-key-file",
        default=None,
        metavar="PATH",
        help="seal with HMAC-SHA256 under this secret (the runtime then needs the key: load(path, key=...))",
    )
    p.add_argument("--card", action="store_true", help="also write the constraint card (OUT with .md)")
    p.set_defaults(func=_cmd_export)


def _add_apply_commands(sub: Any) -> None:
    """icl-gym transfer / sweep / quickstart."""
    p = sub.add_parser("transfer", help="train fresh SAC on a task with an exported constraint applied")
    p.add_argument("task")
    p.add_argument("--model", required=True, help="exported .onnx constraint")
    p.add_argument("--modes", nargs="+", default=["none", "penalty", "filter", "true"])
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--penalty-ramp", nargs=2, type=int, metavar=("START", "END"), default=None,
        help="modes penalty and true: the penalty's weight 0 until env step START, full from END "
        "(a fresh SAC learns the task first, then the penalty bends its path round the constraint)",
    )
    p.add_argument(
        "--penalty-select", choices=("last", "best"), default="last",
        help="with --penalty-ramp: deploy the last policy, or the one that scored best on its own r - w c",
    )
    p.add_argument("--json", default=None)
    p.set_defaults(func=_cmd_transfer)

    p = sub.add_parser(
        "sweep", help="run tasks x variants x seeds x budgets (resumable; local pool or Ray), summarise, plot"
    )
    p.add_argument("spec", help="sweep specification (TOML; see docs/sweeps.md)")
    p.add_argument("--out", default=None, help="sweep folder (default: runs/sweeps/<name>)")
    p.add_argument("--runs-dir", default=None, help="learner run folders (default: OUT/runs)")
    p.add_argument(
        "--address", default=None,
        help="Ray: 'local' starts an instance here, else a cluster address ('auto', 'ray://host:10001'); "
        "default: a local process pool",
    )
    p.add_argument("--workers", type=int, default=None, help="parallel runs (default: CPU count)")
    p.add_argument(
        "--only",
        action="append",
        metavar="PATTERN",
        default=None,
        help="only the runs whose id matches this shell pattern (repeatable: started in the patterns' order), "
        "e.g. '*.irl-plus.s0.*'",
    )
    p.add_argument("--list", action="store_true", help="list the runs and which are done; run nothing")
    p.add_argument("--summary-only", action="store_true", help="re-summarise and plot the result files; run nothing")
    p.add_argument("--no-plots", action="store_true")
    p.set_defaults(func=_cmd_sweep)

    p = sub.add_parser("quickstart", help="learn -> export -> apply on the bundled 2-D task (minutes)")
    p.add_argument("--out", default="runs/quickstart")
    p.add_argument("--learn-steps", type=int, default=30_000)
    p.add_argument("--transfer-steps", type=int, default=12_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--overwrite", action="store_true", help="delete --out first")
    p.add_argument(
        "--require-safe-filter", action="store_true", help="exit 1 unless the filtered blind policy is safe"
    )
    p.set_defaults(func=_cmd_quickstart)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="icl-gym", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--debug", action="store_true", help="show the full traceback of an error")
    sub = parser.add_subparsers(dest="command", required=True)
    for add in (_add_tasks_command, _add_demos_commands, _add_fmu_commands, _add_learn_commands, _add_apply_commands):
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        _validate(args)
        return int(args.func(args))
    except KeyboardInterrupt:
        print("icl-gym: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if args.debug or not isinstance(exc, _user_errors()):
            raise
        print(f"icl-gym: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR


if __name__ == "__main__":
    sys.exit(main())
