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
