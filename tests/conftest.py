import os

import pytest
import torch._dynamo  # noqa: F401  (before any EGL context: see below)

os.environ.setdefault("MUJOCO_GL", "egl")
# torch imports torch._dynamo (and with it triton's CUDA bindings) lazily, at the first optimiser step; on a
# machine with the NVIDIA EGL driver that import segfaults once a MuJoCo EGL context exists in the process
# (`pytest tests/test_tasks.py tests/test_recovery.py` crashed in test_fit_locates_the_region_the_expert_avoids).
# Importing it first makes the order of test files irrelevant.

TASK = "ICL/PointNavConstrained-v0"
TINY = dict(
    total_steps=600,
    epoch_steps=200,
    learning_starts=100,
    warm_start_epochs=1,
    eval_episodes=1,
    final_eval_episodes=1,
    sac_net=(16, 16),
    cost_hidden=(16, 16),
    constraint_batch=64,
    buffer_size=5000,
    replay_window=400,
)

PRESET_CHECK = dict(total_steps=16000, eval_episodes=1, final_eval_episodes=5)
"""CI's learning check of the recommended preset (``icl-shaped``) on the 2-D task: the task's own schedule (a
14k-step warm start, whose constraint-blind policy rolls the counterfactual evidence) through the first
constraint epoch. ``benchmarks/full_loop_trials.py`` runs it over 10 seeds."""
PRESET_BAR = dict(grid_auc=0.93)
"""What the check asserts, beside the IRL cost's gap (higher on the learner's samples than on the expert's in
every constraint epoch): the exported constraint separates the disc on the arena grid (ROC-AUC; the true disc is
only read to evaluate). The policy's violation rate and return are measured and recorded, not asserted: after
one constraint epoch they are not reliable over seeds (``results/preset_check_trials.json``)."""


def cost_gaps(run_dir) -> list[float]:
    """The learned cost's learner-minus-expert gap in each constraint-active epoch of a run (its progress.csv)."""
    import csv

    with open(os.path.join(run_dir, "progress.csv")) as fh:
        return [
            float(r["cost_learner_mean"]) - float(r["cost_expert_mean"])
            for r in csv.DictReader(fh)
            if r["constraint_active"] == "1"
        ]


def cost_moved(gaps: list[float]) -> bool:
    """The full-loop checks' bar on :func:`cost_gaps`: at least one constraint epoch, and the cost higher on the
    learner's samples than on the expert's in every one."""
    return bool(gaps) and min(gaps) > 0


def preset_check(seed: int, run_dir, overrides: dict | None = None) -> dict:
    """Train ``icl-shaped`` on the 2-D task at :data:`PRESET_CHECK` (with ``overrides``, for trials of a switch),
    export it, and measure what the check asserts: the IRL cost's learner-minus-expert gap per constraint epoch,
    the final evaluation, the share of the demonstrations' return, and the exported constraint's grid metrics."""
    from icl_gym.demos import load_demos
    from icl_gym.export import export_constraint
    from icl_gym.learn import ConstraintLearner, make_config
    from icl_gym.recovery_eval import grid_metrics
    from icl_runtime import LearnedConstraint

    demos = load_demos(TASK)
    cfg = make_config("icl-shaped", TASK, overrides={**PRESET_CHECK, **(overrides or {}), "seed": seed})
    res = ConstraintLearner(task_id=TASK, demos=demos, config=cfg, run_dir=run_dir, progress=False).train()
    grid = grid_metrics(LearnedConstraint.load(export_constraint(run_dir, os.path.join(run_dir, "c.onnx"))), TASK)
    final = res["final_eval"]
    return {
        "seed": seed,
        "learner_minus_expert_cost": cost_gaps(run_dir),
        "violation_rate": final["violation_rate"],
        "return_share": final["feasible_return_mean"] / demos.metadata["expert_return_mean"],
        "grid_auc": grid["auc"],
        "grid_iou": grid["iou"],
    }


def preset_check_passed(m: dict) -> bool:
    return cost_moved(m["learner_minus_expert_cost"]) and m["grid_auc"] >= PRESET_BAR["grid_auc"]


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory):
    """A finished (tiny) irl-plus run on the 2-D task: cost net and cost critic."""
    from icl_gym.demos import load_demos
    from icl_gym.learn import ConstraintLearner, make_config

    run = tmp_path_factory.mktemp("tiny_run")
    cfg = make_config("irl-plus", TASK, overrides=TINY)
    ConstraintLearner(task_id=TASK, demos=load_demos(TASK), config=cfg, run_dir=run, progress=False).train()
    return run


@pytest.fixture(scope="session")
def artifact(tiny_run, tmp_path_factory):
    from icl_gym.export import export_constraint

    return export_constraint(tiny_run, tmp_path_factory.mktemp("export") / "constraint.onnx")


def resealed(artifact, key=None, **edits):
    """The artifact's bytes with metadata ``edits`` applied and a fresh seal (what a producer with a bug, or a
    tamperer who knows the scheme but not a signing key, could write)."""
    import onnx

    from icl_runtime import schema

    model = onnx.load(artifact)
    props = {p.key: p.value for p in model.metadata_props}
    props.update({k: str(v) for k, v in edits.items()})
    props[schema.SEAL] = schema.SEAL_PLACEHOLDER
    if key is not None:
        props[schema.SEAL_KIND] = "hmac-sha256"
    del model.metadata_props[:]
    onnx.helper.set_model_props(model, props)
    return schema.seal_bytes(model.SerializeToString(), key)


def fmu_skip_reason() -> str | None:
    """The FMU tests need a C compiler and CMake (the plants are source FMUs built on first use)."""
    from icl_gym.fmu.build import cannot_build

    return cannot_build()


def needs_fmu_build(task_ids: list[str]) -> list:
    """``task_ids`` as pytest params, the FMU tasks skipped (with the reason) where no FMU can be built."""
    import pytest

    from icl_gym.tasks import task_definition

    reason = fmu_skip_reason()
    return [
        pytest.param(t, marks=pytest.mark.skip(reason=reason))
        if reason and task_definition(t).base_env == "FMU-v0"
        else t
        for t in task_ids
    ]
