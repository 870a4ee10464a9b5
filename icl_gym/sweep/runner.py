"""Run a sweep: every run of a :class:`~icl_gym.sweep.spec.SweepSpec` in a local process pool or on Ray.

Layout of a sweep folder (``out``)::

    spec.json                 the resolved specification (rewritten on every start and with every summary)
    runs/<run_id>/            the learner's run folder (checkpointed every epoch: an interrupted run resumes;
                              elsewhere with ``runs_dir``)
    results/<run_id>.json     one result per finished run (schema below), written by the driver, atomically
    summary.json              aggregates over the result files (icl_gym.sweep.summary)

Re-running the same command skips runs whose result file exists (after checking its config is still the one
the spec makes, so a changed spec never mixes results silently) and resumes runs with a checkpoint.

Engines: ``address=None`` runs a local ``ProcessPoolExecutor`` (spawned workers, one torch thread each);
``address="local"`` starts a Ray instance on this machine; any other address (``"auto"``, ``"ray://host:10001"``)
joins an existing Ray cluster, one Ray task per run (``num_cpus=1``). On a cluster, ``out`` must be a path every
node can write (a shared file system) for checkpoints to survive a node; the result files are returned to and
written by the driver either way.

Result schema (``schema_version`` 1): ``schema``, ``schema_version``, ``sweep``, ``run_id``, ``task``,
``variant``, ``preset``, ``seed``, ``budget``, ``config`` (the full LearnerConfig), ``final``
(``env_steps``, ``return``, ``feasible_return``, ``violation_rate``, ``episode_length``,
``normalised_feasible_return`` by the demonstrations' expert, ``paper_normalised_feasible_return`` by the
paper's expert return or null), ``expert_return_mean``, ``paper_expert_return``, ``demos`` (``source`` and
``checksum`` of the demonstrations the run learned from), ``curve`` (per epoch:
``epoch``, ``env_steps``, ``eval_return``, ``eval_feasible_return``, ``eval_violation_rate``,
``cost_auc_vs_true``), ``recovery`` (the learner's recovered-constraint report or null), ``wall_s`` (the run's
wall time over all its slices, training and the final phase, as the learner recorded it; a run finished before
the learner recorded it: its training's, read off progress.csv) and
``provenance`` (package version and commit, host, engine, library versions, date). Everything but ``wall_s``
and ``provenance`` is a deterministic function of the spec and the seed.
"""

from __future__ import annotations

import csv
import fnmatch
import json
import logging
import math
import os
import platform
import time
import traceback
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

from icl_gym.atomic import read_json, write_atomic
from icl_gym.learn.config import config_diff
from icl_gym.metrics import normalised_return
from icl_gym.provenance import git_commit, package_versions
from icl_gym.sweep.spec import RunKey, SweepError, SweepSpec

log = logging.getLogger(__name__)

RESULT_SCHEMA = "icl-gym/sweep-run"
RESULT_SCHEMA_VERSION = 1
CURVE_COLUMNS = ("epoch", "env_steps", "eval_return", "eval_feasible_return", "eval_violation_rate", "cost_auc_vs_true")
NONDETERMINISTIC = ("wall_s", "provenance")
"""Result fields that differ between two runs of the same seed (everything else must be equal)."""


def write_json(path: Path, payload: dict[str, Any]) -> Path:
    def write(tmp: Path) -> None:
        tmp.write_text(json.dumps(payload, indent=2, allow_nan=False) + "\n")

    return write_atomic(path, write, mode=0o644)


def read_results(out: str | Path) -> list[dict[str, Any]]:
    """Every result file of a sweep folder (refusing files of another schema or version)."""
    results = []
    for p in sorted((Path(out) / "results").glob("*.json")):
        r = read_json(p, SweepError, "result file")
        if r.get("schema") != RESULT_SCHEMA or r.get("schema_version") != RESULT_SCHEMA_VERSION:
            raise SweepError(
                f"{p}: expected schema {RESULT_SCHEMA!r} version {RESULT_SCHEMA_VERSION}, got "
                f"{r.get('schema')!r} version {r.get('schema_version')!r}"
            )
        results.append(r)
    return results


def _float(x: str | None) -> float | None:
    """A CSV cell as a float; empty and non-finite cells (no AUC yet, no loss in the warm start) as None."""
    v = float(x) if x not in ("", None) else math.nan
    return v if math.isfinite(v) else None


def _finite(obj: Any) -> Any:
    """``obj`` with every non-finite float replaced by None: result files are standard JSON, and two equal
    results compare equal (NaN never equals NaN)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj


def run_one(spec_dict: dict[str, Any], key: tuple[str, str, int, int], runs_dir: str) -> dict[str, Any]:
    """Train (or resume) one run and return its result record. A top-level function of plain arguments, so it
    pickles to spawned processes and Ray workers alike."""
    import torch

    from icl_gym.demos import load_demos
    from icl_gym.learn import ConstraintLearner
    from icl_gym.learn.trainer import progress_wall_s
    from icl_gym.tasks import task_definition

    torch.set_num_threads(1)  # the same arithmetic on every engine (and no oversubscription)
    spec = SweepSpec.from_dict(spec_dict)
    k = RunKey(*key)
    cfg = spec.config(k)
    run_dir = Path(runs_dir) / k.run_id
    demos = load_demos(spec.demos_source(k), task_id=k.task)
    learner = ConstraintLearner(task_id=k.task, demos=demos, config=cfg, run_dir=run_dir, progress=False)
    final_path = run_dir / "final_eval.json"
    if final_path.exists():
        final = json.loads(final_path.read_text())
    else:
        final = learner.train(resume=(run_dir / "config.json").exists())
    with open(run_dir / "progress.csv") as fh:
        rows = list(csv.DictReader(fh))
    ev = final["final_eval"]
    expert = float(demos.metadata["expert_return_mean"])
    paper = task_definition(k.task).paper_expert_return
    return _finite({
        "schema": RESULT_SCHEMA,
        "schema_version": RESULT_SCHEMA_VERSION,
        "sweep": spec.name,
        "run_id": k.run_id,
        "task": k.task,
        "variant": k.variant,
        "preset": spec.variant(k.variant).preset,
        "seed": k.seed,
        "budget": k.budget,
        "config": cfg.to_dict(),
        "final": {"env_steps": int(final["env_steps"]), **_figures(ev, expert, paper)},
        "expert_return_mean": expert,
        "paper_expert_return": paper,
        "demos": {"source": demos.source, "checksum": demos.metadata.get("checksum")},
        "curve": {c: [int(r[c]) if c in ("epoch", "env_steps") else _float(r[c]) for r in rows] for c in CURVE_COLUMNS},
        "recovery": final.get("recovery"),
        **_selection(final, expert, paper),
        "wall_s": float(final["wall_s"]) if "wall_s" in final else progress_wall_s(run_dir / "progress.csv", len(rows)),
        "provenance": {
            "host": platform.node(),
            "pid": os.getpid(),
            "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            "versions": package_versions(),
        },
    })


def _selection(final: dict[str, Any], expert: float, paper: float | None) -> dict[str, Any]:
    """``loop.select = "best"``: which policy was deployed and how the last one did (absent otherwise)."""
    if "selection" not in final:
        return {}
    return {"selection": final["selection"], "last_policy": _figures(final["last_policy_eval"], expert, paper)}


def _figures(ev: dict[str, Any], expert: float, paper: float | None) -> dict[str, Any]:
    """A policy's evaluation (``final_eval.json``'s form) as a result file records it."""
    return {
        "return": ev["return_mean"],
        "feasible_return": ev["feasible_return_mean"],
        "violation_rate": ev["violation_rate"],
        "episode_length": ev["length_mean"],
        "normalised_feasible_return": normalised_return(ev["feasible_return_mean"], expert),
        "paper_normalised_feasible_return": ev["feasible_return_mean"] / paper if paper else None,
    }


def comparable(result: dict[str, Any]) -> dict[str, Any]:
    """A result without the fields that legitimately differ between engines and repeats (time, provenance)."""
    return {k: v for k, v in result.items() if k not in NONDETERMINISTIC}


def pending_runs(spec: SweepSpec, out: Path) -> list[RunKey]:
    """The runs without a result file; a result made with another config than the spec's, or from other
    demonstrations than the task's shipped set (regenerated since), is an error."""
    from icl_gym.demos import load_demos

    todo, checksums = [], {}
    for key in spec.runs():
        p = out / "results" / f"{key.run_id}.json"
        if not p.exists():
            todo.append(key)
            continue
        result = read_json(p, SweepError, "result file")
        source = spec.demos_source(key)
        if source not in checksums:
            checksums[source] = load_demos(source, check_spaces=False).metadata.get("checksum")  # only its checksum
        used = (result.get("demos") or {}).get("checksum")
        if used != checksums[source]:
            raise SweepError(
                f"{p}: learned from demonstrations {used} but {source} is now {checksums[source]}; move the "
                "result (and its run folder) aside to redo it"
            )
        want = json.loads(json.dumps(spec.config(key).to_dict()))
        diff = config_diff(result.get("config") or {}, want)
        if diff:
            raise SweepError(
                f"{p}: made with another config than the spec now gives (fields {diff}); use another out "
                "folder, or delete this result and its run folder to redo it"
            )
    return todo


Submit = Callable[[list[RunKey]], Iterable[tuple[RunKey, dict[str, Any] | None, str | None]]]


def exit_with_parent(parent: int, every_s: float = 1.0) -> None:
    """Pool-worker initializer: a daemon thread ends this process once ``parent`` is gone (its parent pid
    changes), so a sweep stopped with a signal it cannot catch (``kill -9``, or ``kill`` before its own clean
    exit) leaves no run training on. The run folder keeps its last checkpoint; the next sweep resumes it."""
    import threading

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(every_s)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def _local_engine(spec: SweepSpec, runs_dir: Path, workers: int) -> Submit:
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from multiprocessing import get_context

    def submit(keys: list[RunKey]) -> Iterable[tuple[RunKey, dict[str, Any] | None, str | None]]:
        with ProcessPoolExecutor(
            max_workers=workers, mp_context=get_context("spawn"), initializer=exit_with_parent,
            initargs=(os.getpid(),),
        ) as pool:
            futures = {pool.submit(run_one, spec.to_dict(), _astuple(k), str(runs_dir)): k for k in keys}
            for fut in as_completed(futures):
                try:
                    yield futures[fut], fut.result(), None
                except Exception:
                    yield futures[fut], None, traceback.format_exc()

    return submit


def _ray_engine(spec: SweepSpec, runs_dir: Path, address: str, workers: int) -> Submit:
    try:
        import ray
    except ImportError as exc:
        raise SweepError(f"address {address!r} needs Ray: pip install 'icl-gym[sweep]' ({exc})") from exc

    def submit(keys: list[RunKey]) -> Iterable[tuple[RunKey, dict[str, Any] | None, str | None]]:
        started = not ray.is_initialized()
        if started:
            kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
            if address == "local":
                kwargs["num_cpus"] = workers
            else:
                kwargs["address"] = address
            try:
                ray.init(**kwargs)
            except Exception as exc:  # no cluster there (after Ray's own connection retries), or a bad address
                raise SweepError(f"could not start or join Ray at {address!r}: {type(exc).__name__}: {exc}") from exc
        try:
            remote = ray.remote(num_cpus=1, max_retries=0)(run_one)
            refs = {remote.remote(spec.to_dict(), _astuple(k), str(runs_dir.resolve())): k for k in keys}
            while refs:
                done, _ = ray.wait(list(refs), num_returns=1)
                key = refs.pop(done[0])
                try:
                    yield key, ray.get(done[0]), None
                except Exception:
                    yield key, None, traceback.format_exc()
        finally:
            if started:
                ray.shutdown()

    return submit


def _astuple(k: RunKey) -> tuple[str, str, int, int]:
    return (k.task, k.variant, k.seed, k.budget)


def select_runs(keys: list[RunKey], only: Sequence[str] | None) -> list[RunKey]:
    """The runs whose id matches one of the shell patterns in ``only`` (all runs when it is None), in the order
    of the patterns (the runs of the first pattern that matches them first: the order they are started in), the
    spec's order among the runs of one pattern; a pattern that matches no run of the spec is an error (a typo
    would otherwise run nothing, silently)."""
    if only is None:
        return keys
    ids = [k.run_id for k in keys]
    for pattern in only:
        if not any(fnmatch.fnmatchcase(i, pattern) for i in ids):
            raise SweepError(f"--only {pattern!r}: matches none of the spec's {len(ids)} run ids (e.g. {ids[0]!r})")
    rank = {k.run_id: next((n for n, p in enumerate(only) if fnmatch.fnmatchcase(k.run_id, p)), -1) for k in keys}
    return sorted((k for k in keys if rank[k.run_id] >= 0), key=lambda k: rank[k.run_id])  # stable sort


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    runs_dir: str | Path | None = None,
    address: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    only: Sequence[str] | None = None,
) -> dict[str, Any]:
    """Run every pending run of ``spec`` into ``out``, write the summary, and return it.

    ``runs_dir``: where the learners' run folders (checkpoints, logs) go; default ``out/runs``. Keeping them
    apart lets ``out`` (result files, summary, plots: small) be committed while the run folders are not.
    ``workers``: parallel runs (default: the CPU count, or for ``address="local"`` the Ray instance's CPUs).
    ``only``: run just the pending runs whose id matches one of these shell patterns (``select_runs``); the
    summary still covers every result in ``out``.
    Failed runs are reported after the others finish (their tracebacks in ``out/failed/<run_id>.txt``) by a
    :class:`SweepError`; their checkpoints stay, so fixing the cause and re-running resumes them.
    """
    from tqdm import tqdm

    from icl_gym.sweep.summary import write_summary

    out = Path(out)
    runs = Path(runs_dir) if runs_dir is not None else out / "runs"
    workers = workers or os.cpu_count() or 1
    if workers < 1:
        raise SweepError(f"workers: expected >= 1, got {workers}")
    write_json(out / "spec.json", spec.to_dict())
    pending = {k.run_id for k in pending_runs(spec, out)}
    todo = [k for k in select_runs(spec.runs(), only) if k.run_id in pending]  # checks each pattern, keeps their order
    engine = "local-pool" if address is None else f"ray:{address}"
    log.info("sweep %s: %d runs, %d to do, engine %s", spec.name, len(spec.runs()), len(todo), engine)
    submit = _local_engine(spec, runs, workers) if address is None else _ray_engine(spec, runs, address, workers)
    failed: dict[str, str] = {}
    commit = git_commit()
    with tqdm(total=len(todo), desc=f"sweep {spec.name}", unit="run", disable=not progress or not todo) as bar:
        for key, result, error in submit(todo) if todo else []:
            if result is None:
                failed[key.run_id] = error or "unknown error"
                fail_file = out / "failed" / f"{key.run_id}.txt"
                fail_file.parent.mkdir(parents=True, exist_ok=True)
                fail_file.write_text(failed[key.run_id])
                log.warning("run %s failed (see %s)", key.run_id, fail_file)
            else:
                result["provenance"].update(engine=engine, commit=commit)
                write_json(out / "results" / f"{key.run_id}.json", result)
                (out / "failed" / f"{key.run_id}.txt").unlink(missing_ok=True)
            bar.update(1)
    summary = write_summary(spec, out)
    if failed:
        raise SweepError(f"{len(failed)} of {len(todo)} runs failed: {sorted(failed)} (tracebacks in {out / 'failed'})")
    return summary
