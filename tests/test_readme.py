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


def test_docs_results_md_is_current():
    """docs/results.md is generated from results/ by benchmarks/report.py; rerun it after a benchmark."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("report", README.parent / "benchmarks" / "report.py")
    assert spec is not None and spec.loader is not None
    report = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(report)
    assert (README.parent / "docs" / "results.md").read_text() == report.render()
