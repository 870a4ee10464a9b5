"""Deployment code refuses a corrupted or edited artifact (issue 12, finding 1), validates every metadata value,
and survives random corruption: the fuzz tier counts its cases in the output."""

from __future__ import annotations

import numpy as np
import pytest

from icl_runtime import (
    IntegrityError,
    LearnedConstraint,
    MetadataMismatchError,
    ModelFileError,
    RuntimeModelError,
    schema,
)

from conftest import resealed


def _weight_offset(data: bytes) -> int:
    """A byte inside a weight tensor: the middle of the largest run of non-ASCII bytes."""
    best, start, run = (0, 0), None, 0
    for i, b in enumerate(data):
        if b >= 128 or b == 0:
            start = i if run == 0 else start
            run += 1
            if run > best[1]:
                best = (start or 0, run)
        else:
            run = 0
    return best[0] + best[1] // 2


def test_one_flipped_weight_bit_is_refused(artifact, tmp_path):
    data = bytearray(artifact.read_bytes())
    data[_weight_offset(bytes(data))] ^= 0x10
    bad = tmp_path / "flipped.onnx"
    bad.write_bytes(bytes(data))
    with pytest.raises(IntegrityError, match="modified after export"):
        LearnedConstraint.load(bad)


@pytest.mark.parametrize(
    "key, value",
    [("recommended_threshold", "1e+30"), ("act_bounds", '{"low": [-10, -10], "high": [10, 10]}'),
     ("task_id", "ICL/AntConstrained-v0")],
)
def test_edited_metadata_is_refused(artifact, tmp_path, key, value):
    import onnx

    model = onnx.load(artifact)
    for p in model.metadata_props:
        if p.key == key:
            p.value = value
    bad = tmp_path / "edited.onnx"
    onnx.save(model, bad)
    with pytest.raises(IntegrityError, match="modified after export"):
        LearnedConstraint.load(bad)


def test_signed_artifacts_need_the_key(artifact, tmp_path):
    signed = tmp_path / "signed.onnx"
    signed.write_bytes(resealed(artifact, key=b"secret"))
    assert LearnedConstraint.load(signed, key=b"secret").metadata.raw[schema.SEAL_KIND] == "hmac-sha256"
    with pytest.raises(IntegrityError, match="pass key= to verify it"):
        LearnedConstraint.load(signed)
    with pytest.raises(IntegrityError, match="modified after export"):
        LearnedConstraint.load(signed, key=b"wrong")
    with pytest.raises(IntegrityError, match="only sealed with 'sha256'"):
        LearnedConstraint.load(artifact, key=b"secret")  # no silent downgrade to an unsigned file


@pytest.mark.parametrize(
    "edits, match",
    [
        ({"obs_dim": "four"}, "'obs_dim': expected a positive integer, got 'four'"),
        ({"act_bounds": "not json"}, "'act_bounds': expected JSON"),
        ({"act_bounds": '{"low": [1, 1], "high": [-1, -1]}'}, "expected low <= high"),
        ({"act_bounds": '{"low": [-1], "high": [1]}'}, "expected 2 bounds per side"),
        ({"recommended_threshold": "nan"}, "expected a finite number"),
        ({"outputs": '["cost"]'}, "graph outputs .* disagree with metadata outputs"),
        ({"icl_format_version": "1"}, "format version expected 2"),
        ({"reads_action": "maybe"}, "expected 'true' or 'false'"),
    ],
)
def test_malformed_metadata_is_a_typed_error(artifact, tmp_path, edits, match):
    bad = tmp_path / "malformed.onnx"
    bad.write_bytes(resealed(artifact, **edits))
    with pytest.raises((MetadataMismatchError, ModelFileError), match=match):
        LearnedConstraint.load(bad)


def test_fuzz_corrupted_artifacts_are_refused_or_harmless(artifact, tmp_path, capsys):
    """>= 1000 random corruptions (bit flips, byte runs, truncations, insertions): each is refused with a typed
    error, or loads and gives outputs identical to the original's (a change outside what the seal covers)."""
    data = artifact.read_bytes()
    ref = LearnedConstraint.load(artifact)
    rng = np.random.default_rng(0)
    probe_o, probe_a = rng.normal(0, 1, (16, 4)), rng.uniform(-1, 1, (16, 2))
    want = ref.evaluate(probe_o, probe_a)
    refused = harmless = 0
    path = tmp_path / "fuzz.onnx"
    n = 1000
    for i in range(n):
        buf = bytearray(data)
        kind = i % 4
        if kind == 0:
            for _ in range(int(rng.integers(1, 4))):
                j = int(rng.integers(len(buf)))
                buf[j] ^= 1 << int(rng.integers(8))
        elif kind == 1:
            j = int(rng.integers(len(buf) - 8))
            buf[j : j + 8] = rng.integers(0, 256, 8, dtype=np.uint8).tobytes()
        elif kind == 2:
            buf = buf[: int(rng.integers(len(buf)))]
        else:
            j = int(rng.integers(len(buf)))
            buf[j:j] = rng.integers(0, 256, int(rng.integers(1, 5)), dtype=np.uint8).tobytes()
        path.write_bytes(bytes(buf))
        try:
            c = LearnedConstraint.load(path)
        except RuntimeModelError:
            refused += 1
            continue
        got = c.evaluate(probe_o, probe_a)
        assert all(np.array_equal(got[k], want[k]) for k in want), f"case {i}: loaded with different outputs"
        harmless += 1
    with capsys.disabled():
        print(f"\nartifact fuzz: {n} corruptions, {refused} refused with a typed error, {harmless} harmless")
    assert refused + harmless == n and refused > 0.99 * n


def test_fuzz_corrupted_datasets_are_refused_or_identical(tmp_path, capsys):
    """>= 1000 random corruptions of a shipped dataset: a DemoError, or arrays identical to the original's."""
    from icl_gym.demos import load_demos
    from icl_gym.demos.dataset import DemoError, shipped_path

    src = shipped_path("ICL/InvertedPendulumConstrained-v0")
    data = src.read_bytes()
    ref = load_demos(src)
    rng = np.random.default_rng(1)
    path = tmp_path / "fuzz.npz"
    refused = identical = 0
    n = 1000
    for i in range(n):
        buf = bytearray(data)
        if i % 3 == 0:
            j = int(rng.integers(len(buf)))
            buf[j] ^= 1 << int(rng.integers(8))
        elif i % 3 == 1:
            buf = buf[: int(rng.integers(len(buf)))]
        else:
            j = int(rng.integers(len(buf) - 16))
            buf[j : j + 16] = rng.integers(0, 256, 16, dtype=np.uint8).tobytes()
        path.write_bytes(bytes(buf))
        try:
            ds = load_demos(path, task_id="ICL/InvertedPendulumConstrained-v0")
        except DemoError:
            refused += 1
            continue
        assert ds.checksum() == ref.checksum(), f"case {i}: loaded different data"
        identical += 1
    with capsys.disabled():
        print(f"\ndataset fuzz: {n} corruptions, {refused} refused with DemoError, {identical} identical")
    assert refused + identical == n


def test_values_beyond_float32_are_an_input_error(artifact):
    from icl_runtime import InputError

    c = LearnedConstraint.load(artifact)
    with pytest.raises(InputError, match="outside float32's range"):
        c.cost(np.array([1e39, 0.0, 0.0, 0.0]), np.zeros(2))


def test_fallback_decisions_report_the_fallback_score(artifact):
    from icl_runtime import SafetyFilter

    c = LearnedConstraint.load(artifact)
    f = SafetyFilter(c, threshold=-1.0)  # nothing passes: every decision falls back
    d = f(np.zeros(4), np.array([0.5, 0.5]))
    assert d.fallback and np.isfinite(d.score)
    assert d.score == pytest.approx(float(f.score(np.zeros(4), f.fallback_action[None, :])[0]))


def test_penalty_and_signal_wrappers_clip_out_of_bounds_actions(artifact):
    import gymnasium as gym

    from icl_gym.wrappers import LearnedCostPenalty, LearnedCostSignal

    for wrapper in (LearnedCostPenalty, LearnedCostSignal):
        env = wrapper(gym.make("ICL/PointNavConstrained-v0"), artifact)
        ref = gym.make("ICL/PointNavConstrained-v0")
        o1, _ = env.reset(seed=0)
        ref.reset(seed=0)
        o, *_ = env.step(np.array([50.0, -50.0]))
        o_ref, *_ = ref.step(np.array([1.0, -1.0]))
        np.testing.assert_allclose(o, o_ref)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"constraint_threshold": float("nan")}, "constraint_threshold: expected a finite number, got nan"),
        ({"constraint_threshold": "abc"}, "constraint_threshold: expected a finite number, got 'abc'"),
        ({"terminate_on_violation": "no"}, "terminate_on_violation: expected True or False, got 'no'"),
    ],
)
def test_env_kwargs_are_checked_and_named(kwargs, match):
    import gymnasium as gym

    from icl_gym.tasks import TaskConfigError

    for task in ("ICL/HalfCheetahConstrained-v0", "ICL/PointNavConstrained-v0"):
        with pytest.raises(TaskConfigError, match=match):
            gym.make(task, **kwargs)


def test_a_changed_constraint_kind_needs_its_own_threshold():
    import gymnasium as gym

    from icl_gym.tasks import TaskConfigError

    with pytest.raises(TaskConfigError, match="constraint_kind 'x_velocity' replaces the registered 'x_position'"):
        gym.make("ICL/HalfCheetahConstrained-v0", constraint_kind="x_velocity")
    env = gym.make(
        "ICL/HalfCheetahConstrained-v0", constraint_kind="x_velocity", constraint_threshold=3.0,
        constraint_direction="above",
    )
    assert env.unwrapped.constraint.describe() == "x_velocity > 3"
