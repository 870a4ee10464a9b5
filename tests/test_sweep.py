"""Sweeps: the spec's every user error, config precedence, and real runs on the local pool and on Ray."""

import json
import shutil
from pathlib import Path

import pytest

from icl_gym.learn import make_config
from icl_gym.sweep import (
    RESULT_SCHEMA_VERSION,
    RunKey,
    SweepError,
    SweepSpec,
    comparable,
    load_spec,
    read_results,
    run_sweep,
)
from icl_gym.sweep.runner import pending_runs
from icl_gym.tasks import UnknownTaskError

ROOT = Path(__file__).resolve().parent.parent
SMOKE = ROOT / "benchmarks" / "sweeps" / "smoke.toml"
PN, IP = "ICL/PointNavConstrained-v0", "ICL/InvertedPendulumConstrained-v0"


def spec_dict(**edits):
    d = {"name": "t", "tasks": [PN], "variants": ["irl-plus"], "seeds": [0], "budgets": [4000]}
    d.update(edits)
    return d


def test_the_committed_specs_load():
    for path in sorted((ROOT / "benchmarks" / "sweeps").glob("*.toml")):
        spec = load_spec(path)
        assert spec.runs() and all(spec.config(k).loop.total_steps == k.budget for k in spec.runs())


def test_runs_cover_the_grid_in_order_with_unique_ids():
    spec = SweepSpec.from_dict(spec_dict(tasks=[PN, IP], variants=["irl-plus", "sac"], seeds=[0, 1], budgets=[4000, 8000]))
    runs = spec.runs()
    assert len(runs) == 16 and len({k.run_id for k in runs}) == 16
    assert runs[0] == RunKey(PN, "irl-plus", 0, 4000) and runs[-1] == RunKey(IP, "sac", 1, 8000)
    assert runs[0].run_id == "PointNavConstrained-v0.irl-plus.s0.n4000"


def test_config_precedence_preset_task_overrides_task_overrides_variant():
    spec = SweepSpec.from_dict(
        spec_dict(
            variants={"mine": {"preset": "icl-stable", "cost_lr": 5e-4}, "irl-plus": {}},
            overrides={"cost_lr": 2e-3, "eval_episodes": 3, "constraint_steps": 7},
            task_overrides={PN: {"eval_episodes": 4}},
        )
    )
    base = make_config("icl-stable", PN)
    cfg = spec.config(RunKey(PN, "mine", 3, 4000))
    assert (cfg.cost.head, cfg.constraint.lr, cfg.loop.eval_episodes, cfg.constraint.steps) == ("softplus", 5e-4, 4, 7)
    assert (cfg.loop.total_steps, cfg.seed, cfg.variant) == (4000, 3, "mine")
    assert cfg.cost.obs_features == base.cost.obs_features  # the task's own defaults survive
    assert spec.config(RunKey(PN, "irl-plus", 0, 4000)).constraint.lr == 2e-3


def test_plain_sac_never_switches_the_constraint_on():
    cfg = SweepSpec.from_dict(spec_dict(variants=["sac"])).config(RunKey(PN, "sac", 0, 4000))
    assert cfg.loop.warm_start and cfg.loop.warm_start_epochs > cfg.n_epochs


def test_spec_round_trips_through_its_dict():
    spec = SweepSpec.from_dict(spec_dict(variants={"a": {"preset": "irl-base", "cost_lr": 1e-3}}, reference="a"))
    assert SweepSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec


@pytest.mark.parametrize(
    "edits, match",
    [
        ({"nmae": "x"}, "unknown keys \\['nmae'\\]"),
        ({"name": "a b"}, "'name' expected letters"),
        ({"tasks": []}, "'tasks' expected a non-empty list of str"),
        ({"seeds": [0, 0]}, "'seeds' has duplicates"),
        ({"seeds": [True]}, "'seeds' expected a non-empty list of int"),
        ({"budgets": [0]}, "positive env-step counts"),
        ({"variants": ["irl-mega"]}, "preset 'irl-mega' unknown; expected one of"),
        ({"variants": {}}, "at least one variant"),
        ({"variants": {"x y": {}}}, "variant name expected"),
        ({"overrides": {"seed": 3}}, "overrides.seed: set by the sweep"),
        ({"variants": {"v": {"preset": "irl-plus", "total_steps": 9}}}, "variants.v.loop.total_steps: set by the sweep"),
        ({"variants": {"v": {"preset": "irl-plus", "loop": {"total_steps": 9}}}}, "variants.v.loop.total_steps: set by"),
        ({"overrides": {"sac.nope": 1}}, "overrides: unknown config field .sac.nope."),
        ({"reference": "nope"}, "reference 'nope' is not one of the variants"),
        ({"task_overrides": {IP: {}}}, "task_overrides for tasks not in 'tasks'"),
        ({"overrides": {"lerning_rate": 1}}, "overrides: unknown config field 'lerning_rate'"),
        ({"budgets": [3000]}, "whole number of epochs of 2000 steps, got 3000"),
        ({"overrides": []}, "'overrides' expected a table"),
        ({"variants": {"v": {"preset": "irl-plus", "demos": 3}}}, "variant 'v': demos expected a dataset path, got 3"),
        (
            {"variants": {"v": {"preset": "irl-plus", "demos": "icl_gym/demos/data/HalfCheetahConstrained-v0.npz"}}},
            f"variant 'v': demos 'icl_gym/demos/data/HalfCheetahConstrained-v0.npz' for {PN}: .*made for task",
        ),
        ({"variants": {"v": {"preset": "irl-plus", "demos": "nowhere.npz"}}}, "variant 'v': demos 'nowhere.npz' for"),
    ],
)
def test_spec_errors_name_expected_and_actual(edits, match):
    with pytest.raises(SweepError, match=match):
        SweepSpec.from_dict(spec_dict(**edits))


def test_spec_missing_key_unknown_task_missing_file_and_bad_toml(tmp_path):
    d = spec_dict()
    del d["seeds"]
    with pytest.raises(SweepError, match="missing required key 'seeds'"):
        SweepSpec.from_dict(d)
    with pytest.raises(UnknownTaskError):
        SweepSpec.from_dict(spec_dict(tasks=["ICL/Nope-v0"]))
    with pytest.raises(SweepError, match="sweep spec not found"):
        load_spec(tmp_path / "none.toml")
    (tmp_path / "bad.toml").write_text("name = [")
    with pytest.raises(SweepError, match="not valid TOML"):
        load_spec(tmp_path / "bad.toml")


def test_read_results_refuses_another_schema(tmp_path):
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "x.json").write_text(json.dumps({"schema": "icl-gym/sweep-run", "schema_version": 99}))
    with pytest.raises(SweepError, match=f"version {RESULT_SCHEMA_VERSION}, got 'icl-gym/sweep-run' version 99"):
        read_results(tmp_path)
    (tmp_path / "results" / "x.json").write_text("{")
    with pytest.raises(SweepError, match="corrupt JSON"):
        read_results(tmp_path)


@pytest.fixture(scope="module")
def pool_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("pool")
    summary = run_sweep(load_spec(SMOKE), out, workers=2, progress=False)
    return out, summary


def test_summary_only_resummarises_against_the_new_spec_and_records_it(pool_sweep, tmp_path):
    """``--summary-only`` after the spec grew: the summary lists the new runs as missing, and spec.json is the
    spec the summary was made against (not the one of the last sweep that ran)."""
    import shutil

    from icl_gym.cli import main

    out, _ = pool_sweep
    shutil.copytree(out, tmp_path / "out")
    grown = tmp_path / "grown.toml"
    grown.write_text(SMOKE.read_text().replace("seeds = [0, 1]", "seeds = [0, 1, 2]"))
    assert "seeds = [0, 1, 2]" in grown.read_text()
    assert main(["sweep", str(grown), "--out", str(tmp_path / "out"), "--summary-only", "--no-plots"]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["n_results"] == 4 and len(summary["missing"]) == 2
    assert json.loads((tmp_path / "out" / "spec.json").read_text())["seeds"] == [0, 1, 2]


def test_local_pool_sweep_writes_one_result_per_run_and_a_summary(pool_sweep):
    out, summary = pool_sweep
    spec = load_spec(SMOKE)
    results = read_results(out)
    assert sorted(r["run_id"] for r in results) == sorted(k.run_id for k in spec.runs())
    for r in results:
        assert r["final"]["env_steps"] == r["budget"] == 400
        assert len(r["curve"]["env_steps"]) == 2 and r["curve"]["env_steps"][-1] == 400
        assert r["config"] == json.loads(json.dumps(spec.config(RunKey(r["task"], r["variant"], r["seed"], r["budget"])).to_dict()))
        assert 0.0 <= r["final"]["violation_rate"] <= 1.0
        assert r["provenance"]["engine"] == "local-pool"
    assert summary["n_results"] == 4 and summary["missing"] == []
    entry = summary["budgets"]["400"]
    assert entry["tasks"] == [PN, IP]
    iqm = entry["aggregate"]["irl-plus"]["normalised_feasible_return"]["iqm"]
    assert iqm[1] <= iqm[0] <= iqm[2]
    assert summary["paper"][IP]["irl_plus_feasible_return"] == 14.6 and PN not in summary["paper"]
    assert json.loads((out / "summary.json").read_text())["budgets"] == json.loads(json.dumps(summary["budgets"]))


def test_ray_sweep_gives_the_local_pools_results(pool_sweep, tmp_path):
    pytest.importorskip("ray")
    out, _ = pool_sweep
    run_sweep(load_spec(SMOKE), tmp_path, address="local", workers=2, progress=False)
    pool = {r["run_id"]: comparable(r) for r in read_results(out)}
    ray_ = {r["run_id"]: r for r in read_results(tmp_path)}
    assert set(pool) == set(ray_)
    for run_id, r in ray_.items():
        assert r["provenance"]["engine"] == "ray:local"
        assert comparable(r) == pool[run_id], run_id


def test_rerun_skips_finished_runs_and_a_changed_spec_is_refused(pool_sweep):
    out, _ = pool_sweep
    spec = load_spec(SMOKE)
    stamps = {p.name: p.stat().st_mtime_ns for p in (out / "results").glob("*.json")}
    assert pending_runs(spec, out) == []
    run_sweep(spec, out, workers=1, progress=False)
    assert {p.name: p.stat().st_mtime_ns for p in (out / "results").glob("*.json")} == stamps
    changed = SweepSpec.from_dict({**spec.to_dict(), "overrides": {**spec.overrides, "cost_lr": 0.5}})
    with pytest.raises(SweepError, match="another config than the spec now gives \\(fields \\['constraint.lr'\\]\\)"):
        pending_runs(changed, out)


def test_a_result_from_other_demonstrations_is_refused(pool_sweep, tmp_path):
    from icl_gym.demos import load_demos

    out, _ = pool_sweep
    spec = load_spec(SMOKE)
    shutil.copytree(out / "results", tmp_path / "results")
    p = tmp_path / "results" / "PointNavConstrained-v0.irl-plus.s1.n400.json"
    r = json.loads(p.read_text())
    assert r["demos"] == {"source": PN, "checksum": load_demos(PN).metadata["checksum"]}
    r["demos"]["checksum"] = "0" * 64
    p.write_text(json.dumps(r))
    with pytest.raises(SweepError, match=f"learned from demonstrations 0{{64}} but {PN} is now"):
        pending_runs(spec, tmp_path)


def test_a_failed_run_is_reported_and_resumes_once_fixed(pool_sweep, tmp_path):
    out, _ = pool_sweep
    spec = SweepSpec.from_dict({**load_spec(SMOKE).to_dict(), "tasks": [PN], "seeds": [0]})
    shutil.copy(out / "results" / "PointNavConstrained-v0.irl-plus.s0.n400.json", tmp_path / "keep.json")
    (tmp_path / "runs" / "PointNavConstrained-v0.irl-plus.s0.n400").mkdir(parents=True)
    (tmp_path / "runs" / "PointNavConstrained-v0.irl-plus.s0.n400" / "notes.txt").write_text("not a run")
    with pytest.raises(SweepError, match="1 of 1 runs failed"):
        run_sweep(spec, tmp_path, workers=1, progress=False)
    assert "RunDirError" in (tmp_path / "failed" / "PointNavConstrained-v0.irl-plus.s0.n400.txt").read_text()
    assert not (tmp_path / "results").exists() or not list((tmp_path / "results").glob("*.json"))
    (tmp_path / "runs" / "PointNavConstrained-v0.irl-plus.s0.n400" / "notes.txt").unlink()
    run_sweep(spec, tmp_path, workers=1, progress=False)
    assert not (tmp_path / "failed" / "PointNavConstrained-v0.irl-plus.s0.n400.txt").exists()
    (r,) = read_results(tmp_path)
    assert comparable(r) == comparable(json.loads((tmp_path / "keep.json").read_text()))


def test_plots_are_drawn_from_the_files(pool_sweep):
    from icl_gym.sweep.plots import plot_sweep

    out, _ = pool_sweep
    names = {p.name for p in plot_sweep(out)}
    assert {
        "aggregate_normalised_feasible_return_n400.png",
        "aggregate_violation_rate_n400.png",
        "profiles_n400.png",
        "per_task_n400.png",
        "curves.png",
        "costmaps.png",
    } <= names
    assert all((out / "plots" / n).stat().st_size > 1000 for n in names)


def test_cli_lists_runs_and_refuses_bad_input(pool_sweep, capsys):
    from icl_gym.cli import EXIT_USER_ERROR, main

    out, _ = pool_sweep
    assert main(["sweep", str(SMOKE), "--out", str(out), "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 4 and all(line.startswith("done  ") for line in lines)
    assert main(["sweep", str(SMOKE), "--out", str(out), "--workers", "0"]) == EXIT_USER_ERROR
    assert "--workers: expected a positive number, got 0" in capsys.readouterr().err
    assert main(["sweep", "missing.toml"]) == EXIT_USER_ERROR
    assert "SweepError: sweep spec not found" in capsys.readouterr().err


def test_only_runs_the_matching_runs_and_refuses_a_pattern_that_matches_none(tmp_path, capsys):
    """``--only PATTERN`` (repeatable shell patterns on run ids): just those pending runs run, in the patterns'
    order, --list shows just those, and a pattern that matches no run of the spec (a typo) is a typed error, not an empty sweep."""
    from icl_gym.cli import EXIT_USER_ERROR, main
    from icl_gym.sweep.runner import select_runs

    spec = load_spec(SMOKE)
    ids = [k.run_id for k in spec.runs()]
    one = next(i for i in ids if i.startswith("PointNav"))
    summary = run_sweep(spec, tmp_path, workers=1, progress=False, only=[one])
    assert [r["run_id"] for r in read_results(tmp_path)] == [one]
    assert sorted(summary["missing"]) == sorted(i for i in ids if i != one)
    assert [k.run_id for k in select_runs(spec.runs(), ["*.s0.*"])] == [
        i for i in ids if ".s0." in i
    ]
    late, early = [i for i in ids if i.startswith("PointNav")], [i for i in ids if i.startswith("Inverted")]
    assert [k.run_id for k in select_runs(spec.runs(), ["Inverted*", "*"])] == early + late  # the patterns' order
    with pytest.raises(SweepError, match=r"--only 'PointNav\*\.s9\.\*': matches none of the spec's 4 run ids"):
        run_sweep(spec, tmp_path, workers=1, progress=False, only=["*.s0.*", "PointNav*.s9.*"])
    assert main(["sweep", str(SMOKE), "--out", str(tmp_path), "--list", "--only", "Inverted*"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines and all(line.startswith("todo  InvertedPendulum") for line in lines)
    assert main(["sweep", str(SMOKE), "--out", str(tmp_path), "--list", "--only", "typo"]) == EXIT_USER_ERROR
    assert "--only 'typo': matches none" in capsys.readouterr().err


def test_a_variant_learns_from_its_own_demonstrations_and_a_changed_set_is_refused(tmp_path):
    """``demos = PATH`` in a variant: its runs learn from that dataset (recorded as the result's source and
    checksum), the task's own variant from the shipped set, and the spec round-trips with it; a result whose
    set has changed since is refused on re-run, naming the path."""
    from icl_gym.demos import load_demos
    from icl_gym.demos.dataset import mix_suboptimal

    shipped = load_demos(PN)
    path = tmp_path / "pn-mix.npz"
    mix_suboptimal(shipped, shipped, 0.5, seed=1).save(path)
    base = load_spec(SMOKE).to_dict()
    spec = SweepSpec.from_dict(
        {**base, "tasks": [PN], "seeds": [0], "variants": {"irl-plus": {}, "mix": {"preset": "irl-plus", "demos": str(path)}}}
    )
    assert SweepSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    assert spec.demos_source(RunKey(PN, "mix", 0, 400)) == str(path) and spec.demos_source(RunKey(PN, "irl-plus", 0, 400)) == PN
    run_sweep(spec, tmp_path / "out", workers=1, progress=False)
    by = {r["variant"]: r for r in read_results(tmp_path / "out")}
    assert by["mix"]["demos"] == {"source": str(path), "checksum": load_demos(path).metadata["checksum"]}
    assert by["irl-plus"]["demos"]["checksum"] == shipped.metadata["checksum"]
    mix_suboptimal(shipped, shipped, 0.5, seed=2).save(path)  # the set changes under the finished run
    with pytest.raises(SweepError, match=f"learned from demonstrations .* but {path} is now"):
        pending_runs(spec, tmp_path / "out")


def test_the_spec_in_the_docs_is_valid():
    import re

    import tomllib

    text = (ROOT / "docs" / "sweeps.md").read_text()
    block = re.search(r"```toml\n(.*?)```", text, re.S).group(1)
    spec = SweepSpec.from_dict(tomllib.loads(block))
    assert spec.variant("icl-stable-abs").overrides == {"absorbing_cost": True}
    assert spec.config(RunKey("ICL/Walker2dConstrained-v0", "sac", 0, 30000)).loop.eval_episodes == 3


def test_a_variant_added_to_a_finished_sweep_stays_out_of_the_aggregate_until_done(pool_sweep):
    """The aggregate keeps the finished variants over all tasks; a new variant with no or some runs is listed per
    task only (it would otherwise shrink everyone's aggregate to the tasks it has reached)."""
    from icl_gym.sweep.summary import summarize

    out, summary = pool_sweep
    base = load_spec(SMOKE).to_dict()
    grown = SweepSpec.from_dict({**base, "variants": {**base["variants"], "late": {"preset": "irl-plus", "cost_lr": 0.5}}})
    results = read_results(out)
    entry = summarize(grown, results, reps=200)["budgets"]["400"]
    assert entry["tasks"] == [PN, IP] and "late" not in entry["aggregate"]
    assert entry["aggregate_variants"] == [v for v in base["variants"]]
    one = [  # its own run ids: a copy under the reference's id would replace that run
        dict(r, variant="late", run_id=r["run_id"].replace(".irl-plus.", ".late."))
        for r in results
        if r["variant"] == "irl-plus" and r["task"] == PN
    ]
    partial = summarize(grown, results + one, reps=200)["budgets"]["400"]
    assert "late" in partial["per_task"][PN] and "late" not in partial["aggregate"]
    assert partial["aggregate_variants"] == list(base["variants"]) and partial["tasks"] == [PN, IP]


def test_the_finished_variants_are_aggregated_while_the_reference_is_still_running(pool_sweep):
    """A reference variant with only some of its runs done: the finished variants' aggregate is over every task
    (not none), and with the reference outside it there is no probability of improvement yet."""
    from icl_gym.sweep.summary import summarize

    out, _ = pool_sweep
    base = load_spec(SMOKE).to_dict()
    spec = SweepSpec.from_dict({**base, "reference": "slow", "variants": {**base["variants"], "slow": {"preset": "irl-plus"}}})
    results = read_results(out)
    one = [
        dict(r, variant="slow", run_id=r["run_id"].replace(".irl-plus.", ".slow."))
        for r in results
        if r["variant"] == "irl-plus" and r["task"] == PN
    ][:1]
    entry = summarize(spec, results + one, reps=200)["budgets"]["400"]
    assert entry["aggregate_variants"] == list(base["variants"]) and entry["tasks"] == [PN, IP]
    assert set(entry["aggregate"]) == set(base["variants"]) and entry["probability_of_improvement"] == {}
    assert "slow" in entry["per_task"][PN]


def test_probability_of_improvement_compares_feasible_returns_not_each_sets_normaliser(pool_sweep):
    """A variant that learned from its own demonstrations (``demos = PATH``) is normalised by that set's mean
    return; P(variant > reference) compares the runs' feasible returns, which a common scale does not change:
    a variant ahead on every run wins with P = 1 even when a richer set's normaliser puts it behind."""
    from icl_gym.sweep.summary import summarize

    out, _ = pool_sweep
    base = load_spec(SMOKE).to_dict()
    spec = SweepSpec.from_dict({**base, "reference": "irl-plus", "variants": {"irl-plus": {}, "own": {"preset": "irl-plus"}}})
    results = read_results(out)
    own = [
        dict(r, variant="own", run_id=r["run_id"].replace(".irl-plus.", ".own."),
             final=dict(r["final"], feasible_return=r["final"]["feasible_return"] + 1000.0,
                        normalised_feasible_return=r["final"]["normalised_feasible_return"] - 1000.0))
        for r in results
    ]
    entry = summarize(spec, results + own, reps=200)["budgets"]["400"]
    assert entry["probability_of_improvement"]["own"] == [1.0, 1.0, 1.0]


def test_a_killed_sweep_leaves_no_worker_training(tmp_path):
    """The local engine's pool workers end with their parent: SIGKILL a process holding a pool built like the
    engine's (spawn, ``exit_with_parent``) while its worker is busy, and the worker is gone within seconds (a
    zombie awaiting its reaper counts as gone)."""
    import signal
    import subprocess
    import sys
    import textwrap
    import time
    from pathlib import Path

    script = tmp_path / "parent.py"
    script.write_text(
        textwrap.dedent(
            """
            import os, sys, time
            from concurrent.futures import ProcessPoolExecutor
            from multiprocessing import get_context
            from icl_gym.sweep.runner import exit_with_parent

            if __name__ == "__main__":
                with ProcessPoolExecutor(1, mp_context=get_context("spawn"), initializer=exit_with_parent,
                                         initargs=(os.getpid(), 0.2)) as pool:
                    print(pool.submit(os.getpid).result(), flush=True)
                    pool.submit(time.sleep, 120)
                    time.sleep(120)
            """
        )
    )
    parent = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True)
    try:
        assert parent.stdout is not None
        worker = int(parent.stdout.readline())
        stat = Path(f"/proc/{worker}/stat")

        def alive() -> bool:
            try:
                return stat.read_text().rsplit(")", 1)[1].split()[0] != "Z"
            except FileNotFoundError:
                return False

        assert alive()
        parent.send_signal(signal.SIGKILL)
        parent.wait(10)
        deadline = time.monotonic() + 15
        while alive() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not alive(), f"pool worker {worker} outlived its killed parent"
    finally:
        parent.kill()
