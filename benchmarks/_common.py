"""What every benchmark writes beside its numbers: command, commit, machine, package versions."""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Any

from icl_gym.atomic import write_atomic
from icl_gym.provenance import git_commit, package_versions

RESULTS = Path(__file__).resolve().parent.parent / "results"


def provenance() -> dict[str, Any]:
    return {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "commit": git_commit(),
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores, {platform.system()}".strip(),
        "python": platform.python_version(),
        "versions": package_versions(),
    }


def write_result(name: str, payload: dict[str, Any], *, prov: dict[str, Any] | None = None) -> Path:
    """Write ``results/<name>`` atomically, with provenance (this process's, unless ``prov`` is given)."""

    def write(tmp: Path) -> None:
        tmp.write_text(json.dumps({"provenance": prov or provenance(), **payload}, indent=2))

    return write_atomic(RESULTS / name, write, mode=0o644)


def restat(name: str, summarize: Any) -> Path:
    """Recompute the summary of a committed result file from its per-run rows (no rerun): ``summarize(payload)``
    returns the updated payload; the runs' provenance is kept and this recomputation is recorded beside it."""
    payload = json.loads((RESULTS / name).read_text())
    prov = payload.pop("provenance")
    payload = summarize(payload)
    here = provenance()
    payload["summary_provenance"] = {k: here[k] for k in ("command", "commit", "date")}
    payload["summary_provenance"]["rliable"] = metadata.version("rliable")
    return write_result(name, payload, prov=prov)


def cached_blind_policy(task: str, seed: int, steps: int, cache: Path) -> Any:
    """A constraint-blind SAC on ``task``'s reward (:func:`icl_gym.recovery_eval.train_blind_policy`), one per
    (task, seed, steps), cached in ``cache`` as torch state dicts (loaded with weights_only); obs -> action."""
    import torch as th

    from icl_gym.recovery_eval import train_blind_policy

    path = cache / f"{task.split('/')[-1]}_s{seed}_{steps}.pt"
    model = train_blind_policy(task, 0 if path.exists() else steps, seed)
    if path.exists():
        model.policy.load_state_dict(th.load(path, weights_only=True))
    else:
        path.parent.mkdir(parents=True, exist_ok=True)
        th.save(model.policy.state_dict(), path.with_suffix(".tmp"))
        path.with_suffix(".tmp").replace(path)
    return lambda o: model.predict(o, deterministic=True)[0]


def learned_row(task: str, variant: str, seed: int, run: Path, constraint: Any, train_s: float) -> dict[str, Any]:
    """The fields every recovery benchmark records for one finished, exported run: budgets, the artifact's
    threshold and kind, the source-task evaluation and the recovery report (from ``run``'s final_eval.json)."""
    final = json.loads((run / "final_eval.json").read_text())
    return {
        "task": task,
        "variant": variant,
        "seed": seed,
        "env_steps": final["env_steps"] + final.get("evidence_env_steps", 0),
        "learner_env_steps": final["env_steps"],
        "evidence_env_steps": final.get("evidence_env_steps", 0),
        "train_wall_s": round(train_s, 1),
        "constraint_kind": constraint.metadata.constraint_kind,
        "threshold": constraint.metadata.recommended_threshold,
        "threshold_calibration": constraint.metadata.raw.get("threshold_calibration"),
        "source_eval": final["final_eval"],
        "normalised_feasible_return": final["normalised_feasible_return"],
        "recovery_report": final.get("recovery"),
    }


def refit_copy(base: Path, run: Path, overrides: dict[str, Any]) -> None:
    """``run``: a copy of the finished run ``base`` whose recorded config gets ``overrides`` (``recovery``
    settings only), its constraint re-fitted from the recorded evidence."""
    import shutil

    from icl_gym.learn import open_run
    from icl_gym.learn.config import config_diff, from_record, with_overrides

    if (run / "final_eval.json").exists() and (run / "refit.done").exists():
        return
    if not (base / "final_eval.json").exists():
        raise SystemExit(f"{run.name} re-fits {base.name}, which has not finished: run it first")
    record = json.loads((base / "config.json").read_text())
    cfg = with_overrides(from_record(record["config"]), overrides)
    want = json.loads(json.dumps(cfg.to_dict()))  # tuples as the recorded JSON lists
    diff = config_diff(record["config"], want)
    if not diff or any(not k.startswith("recovery.") for k in diff):
        raise SystemExit(f"{run.name}: expected a difference from {base.name} in recovery settings only, got {diff}")
    shutil.rmtree(run, ignore_errors=True)
    shutil.copytree(base, run, ignore=shutil.ignore_patterns("tb", "constraint.onnx"))
    for name in ("config.json", "cost_net.json"):  # both record the run's config
        meta = json.loads((run / name).read_text())
        (run / name).write_text(json.dumps({**meta, "config": want}, indent=2))
    open_run(run).refit_recovery()
    (run / "refit.done").write_text(json.dumps({"from": base.name, "changed": diff}))
