"""Issue 12's command-line findings: one error boundary (typed errors are one line and exit 3, --debug shows
the traceback), validation before work starts, safe output folders, no crash leftovers."""

from __future__ import annotations

import subprocess
import sys

import pytest

from icl_gym.cli import EXIT_USER_ERROR, main

from conftest import TASK, TINY


def _err(capsys, argv):
    rc = main(argv)
    return rc, capsys.readouterr().err.strip()


def test_typed_errors_are_one_line_with_a_distinct_exit_code(capsys, tmp_path):
    rc, err = _err(capsys, ["export", str(tmp_path), "--out", str(tmp_path / "c.onnx")])
    assert rc == EXIT_USER_ERROR and err.startswith("icl-gym: error: RunDirError: run file not found")
    assert len(err.splitlines()) == 1


def test_debug_shows_the_traceback(tmp_path):
    from icl_gym.learn import RunDirError

    with pytest.raises(RunDirError):
        main(["--debug", "export", str(tmp_path), "--out", str(tmp_path / "c.onnx")])


def test_unknown_task_names_close_matches(capsys):
    rc, err = _err(capsys, ["train", "ICL/PointNavConstraint-v0", "--out", "x"])
    assert rc == EXIT_USER_ERROR
    assert "unknown task id 'ICL/PointNavConstraint-v0'; did you mean ['ICL/PointNavConstrained-v0'" in err


@pytest.mark.parametrize(
    "argv, match",
    [
        (["train", TASK, "--out", "x", "--steps", "0"], "--steps: expected a positive number, got 0"),
        (["train", TASK, "--out", "x", "--steps", "3000"], "total_steps: expected a whole number of epochs"),
        (["train", TASK, "--out", "x", "--set", "head=softplus"], "--set head: the value must be JSON"),
        (["train", TASK, "--out", "x", "--set", "nonsense"], "--set: expected FIELD=JSON"),
        (["train", TASK, "--out", "x", "--set", "hed=1"], "unknown config field 'hed'"),
        (["transfer", TASK, "--model", "m.onnx", "--steps", "-5"], "--steps: expected a positive number, got -5"),
        (["transfer", TASK, "--model", "m.onnx", "--penalty-ramp", "20", "10"],
         "--penalty-ramp: expected START END with 0 <= START <= END, got 20 10"),
        (["transfer", TASK, "--model", "m.onnx", "--penalty-ramp", "-1", "10"],
         "--penalty-ramp: expected START END with 0 <= START <= END, got -1 10"),
        (["transfer", TASK, "--model", "m.onnx", "--penalty-select", "best"],
         "--penalty-select best: expected --penalty-ramp START END with it"),
        (["export", "run", "--out", "c.onnx", "--threshold-quantile", "2"], "--threshold-quantile: expected a number in"),
        (["demos", "make", TASK, "--episodes", "0"], "--episodes: expected a positive number, got 0"),
    ],
)
def test_bad_flags_fail_before_any_work(capsys, argv, match):
    import re

    rc, err = _err(capsys, argv)
    assert rc == EXIT_USER_ERROR and re.search(match, err), err


def _tiny_train(out, *extra):
    sets = []
    for k, v in TINY.items():
        v = list(v) if isinstance(v, tuple) else v
        sets += ["--set", f"{k}={v}".replace("(", "[").replace(")", "]").replace("'", '"')]
    return ["train", TASK, "--variant", "irl-plus", "--out", str(out), *sets, *extra]


def test_train_refuses_a_non_empty_folder_and_never_deletes_foreign_files(tmp_path, capsys):
    out = tmp_path / "mine"
    (out / "checkpoints" / "epoch_00099").mkdir(parents=True)
    (out / "notes.txt").write_text("mine")
    (out / "checkpoints" / "epoch_00099" / "important.txt").write_text("keep me")
    rc, err = _err(capsys, _tiny_train(out))
    assert rc == EXIT_USER_ERROR and "expected an empty or new folder for a new run" in err
    assert not (out / "config.json").exists()
    assert main(_tiny_train(out, "--overwrite")) == 0
    assert (out / "notes.txt").read_text() == "mine"
    assert (out / "checkpoints" / "epoch_00099" / "important.txt").read_text() == "keep me"
    assert (out / "cost_net.pt").exists()


def test_resume_without_a_run_is_a_clear_error(tmp_path, capsys):
    rc, err = _err(capsys, _tiny_train(tmp_path / "none", "--resume"))
    assert rc == EXIT_USER_ERROR and "nothing to resume (no config.json)" in err


def test_stale_temp_files_are_removed_on_the_next_start(tmp_path):
    from icl_gym.demos import load_demos

    d = load_demos("ICL/InvertedPendulumConstrained-v0")
    (tmp_path / ".set.npz.abc123.tmp").write_bytes(b"half written")
    d.save(tmp_path / "set.npz")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["set.npz"]


def test_a_crash_in_the_final_save_leaves_no_truncated_file(tmp_path, monkeypatch):
    """kill -9 during th.save is simulated by an exception inside it: nothing appears at the final name."""
    import torch as th

    from icl_gym.learn.rundir import save_torch_atomic

    def boom(obj, f, *a, **k):
        with open(f, "wb") as fh:
            fh.write(b"\x00" * 3)
        raise KeyboardInterrupt

    monkeypatch.setattr(th, "save", boom)
    with pytest.raises(KeyboardInterrupt):
        save_torch_atomic({"w": 1}, tmp_path / "cost_net.pt")
    assert list(tmp_path.iterdir()) == []


def test_console_script_exit_code():
    out = subprocess.run(
        [sys.executable, "-m", "icl_gym.cli", "train", "ICL/Nope-v0", "--out", "x"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == EXIT_USER_ERROR and "Traceback" not in out.stderr
    assert "unknown task id 'ICL/Nope-v0'" in out.stderr


def test_demos_info_of_an_unknown_task_says_so(capsys):
    rc, err = _err(capsys, ["demos", "info", "ICL/AntConstrainted-v0"])
    assert rc == EXIT_USER_ERROR and "unknown task id 'ICL/AntConstrainted-v0'; did you mean" in err


def test_export_can_sign_with_a_key_file(tiny_run, tmp_path, capsys):
    from icl_runtime import IntegrityError, LearnedConstraint

    key = tmp_path / "key"
    key.write_bytes(b"0123456789abcdef0123")
    out = tmp_path / "signed.onnx"
    assert main(["export", str(tiny_run), "--out", str(out), "--sign-key-file", str(key), "--card"]) == 0
    assert LearnedConstraint.load(out, key=b"0123456789abcdef0123").metadata.raw["icl_seal_kind"] == "hmac-sha256"
    card = out.with_suffix(".md").read_text()
    assert "# Constraint card: `signed.onnx`" in card and "file seal (hmac-sha256)" in card
    with pytest.raises(IntegrityError):
        LearnedConstraint.load(out)
    (tmp_path / "short").write_bytes(b"abc")
    rc, err = _err(capsys, ["export", str(tiny_run), "--out", str(out), "--sign-key-file", str(tmp_path / "short")])
    assert rc == EXIT_USER_ERROR and "at least 16 bytes, got 3" in err


def test_a_live_writers_temp_file_is_not_removed_by_a_second_writer(tmp_path):
    """Two processes writing the same file at once (sweep shards writing its spec): the second's clean-up
    leaves the first's temp file alone while that process runs, and removes it once it is gone."""
    from icl_gym.atomic import read_json, remove_stale_temps, write_json_atomic

    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    try:
        mine = tmp_path / f".spec.json.{live.pid}-ab_12cd.tmp"
        gone = tmp_path / f".spec.json.{dead.pid}-ab_12cd.tmp"
        for f in (mine, gone):
            f.write_text("{")
        write_json_atomic(tmp_path / "spec.json", {"a": 1})
        assert mine.exists() and not gone.exists()
        assert read_json(tmp_path / "spec.json", ValueError) == {"a": 1}
        remove_stale_temps(tmp_path)
        assert mine.exists()
    finally:
        live.kill()
        live.wait()
    remove_stale_temps(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["spec.json"]
