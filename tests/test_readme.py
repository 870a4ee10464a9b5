"""README's Python examples run as written (the runtime one against a freshly exported artifact)."""

import re
import shutil
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"


def _blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_python_examples_run(artifact, tmp_path, monkeypatch):
    blocks = _blocks()
    assert len(blocks) >= 2
    (tmp_path / "export").mkdir()
    shutil.copy(artifact, tmp_path / "export" / "pointnav_constraint.onnx")
    # the FMU block deploys the shipped oven constraint (made by benchmarks/fmu_plants.py, seed 0)
    shutil.copy(README.parent / "export" / "fmu_oven_constraint.onnx", tmp_path / "export")
    monkeypatch.chdir(tmp_path)
    from conftest import fmu_skip_reason

    for code in blocks:
        if "icl_runtime.fmu" in code and fmu_skip_reason():
            continue  # the FMU block needs a C compiler and CMake to build the plant
        exec(compile(code, str(README), "exec"), {})


def test_readme_names_the_commands_ci_runs():
    text = README.read_text()
    ci = (README.parent / ".ci" / "run").read_text()
    assert "bash quickstart.sh" in text and ".venv/bin/python -m pytest -q" in text
    assert 'pip install -e ".[dev]"' in ci and "python -m pytest -q" in ci


def _report():
    import importlib.util

    spec = importlib.util.spec_from_file_location("report", README.parent / "benchmarks" / "report.py")
    assert spec is not None and spec.loader is not None
    report = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(report)
    return report


def test_docs_results_md_is_current():
    """docs/results.md is generated from results/ by benchmarks/report.py; rerun it after a benchmark."""
    assert (README.parent / "docs" / "results.md").read_text() == _report().render()


def test_learning_curve_points_read_the_last_evaluation_at_or_before_each_point():
    report = _report()
    steps = list(range(2000, 200_001, 2000))
    run = {"budget": 200_000, "task": "ICL/T-v0", "variant": "v", "wall_s": 1800.0,
           "curve": {"env_steps": steps, "eval_feasible_return": [float(s) for s in steps]}}
    assert report.curve_points(run) == {50_000: 50_000.0, 100_000: 100_000.0, 200_000: 200_000.0}
    run["curve"]["eval_feasible_return"][steps.index(50_000)] = None  # a missing evaluation: the one before
    assert report.curve_points(run)[50_000] == 48_000.0
    short = {**run, "budget": 100_000}
    assert set(report.curve_points(short)) == {50_000, 100_000}
    table = report.curve_table([run], 200_000, {"ICL/T-v0": {"expert_return": 1000.0}})
    assert table[2] == "| task | variant | 50k steps | 100k steps | 200k steps | wall time per run, min |"
    assert table[4] == (
        "| `T-v0` | v | 48.00 [48.00, 48.00] (1) | 100.00 [100.00, 100.00] (1) | 200.00 [200.00, 200.00] (1) | 30 [30, 30] |"
    )
    assert report.curve_table([run], 30_000, {}) == []  # short budgets: the per-epoch curves plot only
