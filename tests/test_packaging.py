"""A wheel built from the repo carries the registry, the shipped demonstrations and the runtime, and works
from outside the repository folder."""

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.mark.slow
def test_wheel_works_outside_the_repo(tmp_path):
    from conftest import fmu_skip_reason

    if fmu_skip_reason():
        pytest.skip(fmu_skip_reason())
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(tmp_path / "dist"), str(ROOT)],
        check=True,
        timeout=300,
    )
    wheel = next((tmp_path / "dist").glob("icl_gym-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    assert any(n.startswith("icl_gym/_registry/") and n.endswith(".toml") for n in names)
    assert any(n.startswith("icl_gym/demos/data/") and n.endswith(".npz") for n in names)
    assert "icl_runtime/filter.py" in names and "icl_gym/learn/task_configs.toml" in names
    assert "icl_gym/fmu/plants/oven/model.c" in names and "icl_gym/fmu/plants/csrc/fmi3_stubs.c" in names
    target = tmp_path / "site"
    subprocess.run(
        [sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
        check=True,
        timeout=300,
    )
    code = (
        "import icl_gym, gymnasium as gym; from icl_gym.tasks.registry import registry_dir;"
        "from icl_gym.demos import load_demos; print(icl_gym.__file__); print(registry_dir());"
        "e = gym.make('ICL/AntConstrained-v0'); e.reset(seed=0); print(e.step(e.action_space.sample())[4]['cost']);"
        "print(load_demos('ICL/PointNavConstrained-v0').n_episodes);"
        "f = gym.make('ICL/FmuCartConstrained-v0'); f.reset(seed=0); print(f.step(f.action_space.sample())[4]['cost'])"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        env={**os.environ, "PYTHONPATH": str(target), "ICL_GYM_CACHE": str(tmp_path / "cache")},
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.split()
    assert lines[0].startswith(str(target)) and lines[1] == str(target / "icl_gym" / "_registry")
    assert lines[2] in ("0.0", "1.0") and lines[3] == "50" and lines[4] in ("0.0", "1.0")
    assert list((tmp_path / "cache" / "fmu").glob("cart-*.fmu"))  # built from the wheel's sources
