"""FMU plants: source FMUs built with fmpy, stepped through fmpy (FMI 2.0 and 3.0), as tasks and as the filter's
lookahead. Real FMUs, real fmpy: the plants are compiled on first use (about a second each, cached)."""

from __future__ import annotations

import json
import math
import pickle
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import icl_gym
from icl_gym.fmu import build as fmu_build
from icl_gym.fmu.build import FmuBuildError, built_fmu, bundled_plants, source_hash, write_source_fmu
from icl_gym.fmu.env import FmuConstrained
from icl_gym.tasks import TaskConfigError, registered_ids, task_definition
from icl_runtime.fmu import FmuError, FmuLookahead, FmuPlant

from conftest import fmu_skip_reason

gym.register_envs(icl_gym)
pytestmark = pytest.mark.skipif(fmu_skip_reason() is not None, reason=str(fmu_skip_reason()))
ROOT = Path(__file__).resolve().parent.parent
FMU_IDS = [i for i in registered_ids() if task_definition(i).base_env == "FMU-v0"]
OVEN = {"inputs": ["u"], "outputs": ["T_heater", "T_product"], "step_size": 10.0}
CART = {"inputs": ["u"], "outputs": ["x", "v"], "step_size": 0.1}


def _oven_exact(t: np.ndarray, x0: np.ndarray, u: float) -> np.ndarray:
    c_h, c_p, k_hp, k_ha, k_pa, t_a, p = 2000.0, 10000.0, 40.0, 5.0, 10.0, 20.0, 2000.0
    a = np.array([[-(k_hp + k_ha) / c_h, k_hp / c_h], [k_hp / c_p, -(k_hp + k_pa) / c_p]])
    b = np.array([(p * u + k_ha * t_a) / c_h, k_pa * t_a / c_p])
    xs = np.linalg.solve(a, -b)
    w, v = np.linalg.eig(a)
    c = np.linalg.solve(v, x0 - xs)
    return np.real(xs + (v[None] * np.exp(np.outer(t, w))[:, None, :]) @ c)


def test_bundled_plants_cover_fmi_2_and_3():
    assert bundled_plants() == ["cart", "oven"]
    versions = {FmuPlant(built_fmu(n), **(OVEN if n == "oven" else CART)).fmi_version for n in bundled_plants()}
    assert versions == {"2.0", "3.0"}


def test_build_is_cached_and_keyed_by_the_sources(tmp_path, monkeypatch):
    path = built_fmu("oven")
    mtime = path.stat().st_mtime_ns
    assert built_fmu("oven") == path and path.stat().st_mtime_ns == mtime  # no rebuild
    plants = tmp_path / "plants"
    shutil.copytree(fmu_build.PLANTS_DIR, plants)
    monkeypatch.setattr(fmu_build, "PLANTS_DIR", plants)
    monkeypatch.setattr(fmu_build, "SHARED_SOURCES", plants / "csrc")
    before = source_hash("oven")
    model = plants / "oven" / "model.c"
    model.write_text(model.read_text() + "\n/* edited */\n")
    assert source_hash("oven") != before


def test_source_fmu_has_sources_and_no_binary(tmp_path):
    src = write_source_fmu("cart", tmp_path / "cart_source.fmu")
    names = zipfile.ZipFile(src).namelist()
    assert "modelDescription.xml" in names and "sources/model.c" in names and "sources/buildDescription.xml" in names
    assert not any(n.startswith("binaries/") for n in names)
    with pytest.raises(FmuError, match=r"no binary for this platform: expected binaries/x86_64-linux/icl_cart"):
        FmuPlant(src, **CART)


def test_unknown_plant_is_a_typed_error():
    with pytest.raises(FmuBuildError, match=r"unknown bundled plant 'boiler'; bundled: \['cart', 'oven'\]"):
        built_fmu("boiler")


def test_fmi2_oven_matches_the_exact_solution():
    plant = FmuPlant(built_fmu("oven"), **OVEN)
    x0 = np.array([25.0, 22.0])
    plant.reset({"T_heater": 25.0, "T_product": 22.0})
    traj = np.array([plant.step([0.7]) for _ in range(100)])
    exact = _oven_exact(10.0 * np.arange(1, 101), x0, 0.7)
    assert np.abs(traj - exact).max() < 1e-6 * np.abs(exact).max()  # RK4 with 0.5 s substeps: ~1e-9 here


def test_fmi3_cart_matches_the_exact_solution_and_saturates():
    plant = FmuPlant(built_fmu("cart"), **CART, parameters={"mass": 2.0})
    plant.reset({"v": 0.2})
    traj = np.array([plant.step([3.0]) for _ in range(50)])  # saturated to u = 1 inside the FMU
    t = 0.1 * np.arange(1, 51)
    v_inf = 2.0 * 1.0 / 0.5
    v = v_inf + (0.2 - v_inf) * np.exp(-0.5 * t / 2.0)
    x = v_inf * t + (0.2 - v_inf) * 2.0 / 0.5 * (1 - np.exp(-0.5 * t / 2.0))
    assert np.abs(traj[:, 1] - v).max() < 1e-9 and np.abs(traj[:, 0] - x).max() < 1e-9
    assert plant.get(["speed", "time"]) == pytest.approx([v[-1], 5.0])


@pytest.mark.parametrize("name,spec", [("oven", OVEN), ("cart", CART)])
def test_reset_restores_the_initial_state_in_both_modes(name, spec):
    start = {spec["outputs"][0]: 1.5}
    runs = []
    for mode in ("reset", "instantiate"):
        plant = FmuPlant(built_fmu(name), **spec, reset_mode=mode)
        for _ in range(3):  # several episodes on the one instance / one instance per episode
            first = plant.reset(start)
            assert plant.time == 0.0
            runs.append((first, np.array([plant.step([0.5]) for _ in range(20)])))
        assert plant.instantiations == (1 if mode == "reset" else 4)
        plant.close()
    for first, traj in runs[1:]:
        assert np.array_equal(first, runs[0][0]) and np.array_equal(traj, runs[0][1])


@pytest.mark.parametrize("name,spec", [("oven", OVEN), ("cart", CART)])
def test_state_snapshot_and_serialisation_are_exact(name, spec):
    plant = FmuPlant(built_fmu(name), **spec)
    plant.reset()
    for _ in range(5):
        plant.step([0.8])
    snap = plant.save_state()
    blob, t = plant.serialize_state()
    ref = [plant.step([0.3]) for _ in range(7)]
    plant.restore_state(snap)
    assert plant.time == t and np.array_equal(np.array([plant.step([0.3]) for _ in range(7)]), np.array(ref))
    plant.deserialize_state(blob, t)
    assert np.array_equal(np.array([plant.step([0.3]) for _ in range(7)]), np.array(ref))
    plant.free_state(snap)


def test_lookahead_predicts_real_steps_and_leaves_the_plant_untouched():
    plant = FmuPlant(built_fmu("oven"), **OVEN)
    plant.reset({"T_heater": 60.0, "T_product": 40.0})
    plant.step([1.0])
    before, t = plant.read(), plant.time
    look = FmuLookahead(plant)
    acts = np.array([[0.0], [0.5], [1.0]])
    held = look.rollout(None, acts, 4)
    backed = look.rollout_backup(None, acts, 4, lambda o: np.zeros((len(o), 1)))
    assert held.shape == backed.shape == (3, 4, 2)
    assert np.array_equal(plant.read(), before) and plant.time == t
    assert np.array_equal(held[:, 0], backed[:, 0]) and np.array_equal(look.predict(None, acts), held[:, 0])
    # the same as stepping for real
    snap = plant.save_state()
    real = np.array([plant.step([0.5]) for _ in range(4)])
    plant.restore_state(snap)
    assert np.array_equal(real, held[1])
    assert held[2, -1, 1] > held[1, -1, 1] > held[0, -1, 1]  # more heat, hotter product


def _edited_fmu(tmp_path: Path, name: str, edit) -> Path:
    src = built_fmu(name)
    out = tmp_path / f"edited_{name}.fmu"
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(out, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                data = edit(data.decode()).encode()
            zout.writestr(item, data)
    return out


def test_fmu_errors_name_the_file_and_the_variable(tmp_path):
    path = built_fmu("oven")
    with pytest.raises(FmuError, match=r"oven-.*\.fmu: no variable 'T_wall' \(asked for as output\); the FMU has \["):
        FmuPlant(path, inputs=["u"], outputs=["T_wall"], step_size=10.0)
    with pytest.raises(FmuError, match=r"variable 'T_product' has causality 'output', expected input"):
        FmuPlant(path, inputs=["T_product"], outputs=["T_heater"], step_size=10.0)
    with pytest.raises(FmuError, match="FMU file not found"):
        FmuPlant(tmp_path / "missing.fmu", **OVEN)
    (tmp_path / "junk.fmu").write_bytes(b"not a zip")
    with pytest.raises(FmuError, match=r"junk\.fmu: not an FMU \(an FMU is a zip archive\)"):
        FmuPlant(tmp_path / "junk.fmu", **OVEN)
    with pytest.raises(FmuError, match="step_size: expected a finite number > 0, got 0"):
        FmuPlant(path, inputs=["u"], outputs=["T_heater"], step_size=0)
    with pytest.raises(FmuError, match=r"initialisation failed; the FMU said: C_heater must be > 0"):
        FmuPlant(path, **OVEN, parameters={"C_heater": -1.0})
    plant = FmuPlant(path, **OVEN)
    with pytest.raises(FmuError, match=r"inputs \['u'\] expected 1 finite values, got \[nan\]"):
        plant.step([math.nan])


def test_model_exchange_only_and_failed_instantiation_are_refused(tmp_path):
    me_only = _edited_fmu(
        tmp_path, "oven",
        lambda x: x.replace("<CoSimulation", "<ModelExchange").replace("</CoSimulation>", "</ModelExchange>"),
    )
    with pytest.raises(FmuError, match="a model-exchange-only FMU"):
        FmuPlant(me_only, **OVEN)
    wrong_guid = _edited_fmu(tmp_path, "oven", lambda x: x.replace("icl-gym-oven-fmi2-0001", "someone-else"))
    with pytest.raises(FmuError, match=r"instantiation failed; the FMU said: GUID does not match"):
        FmuPlant(wrong_guid, **OVEN)
    wrong_token = _edited_fmu(tmp_path, "cart", lambda x: x.replace("icl-gym-cart-fmi3-0001", "someone-else"))
    with pytest.raises(FmuError, match=r"instantiation failed; the FMU said: instantiationToken does not match"):
        FmuPlant(wrong_token, **CART)


def test_a_failed_step_names_the_time_and_the_fmu_message():
    plant = FmuPlant(built_fmu("cart"), inputs=["u"], outputs=["x", "v"], step_size=1e300)
    plant.reset({"v": 1.0})
    with pytest.raises(FmuError, match=r"doStep at t = 0 s \(step 1e\+300 s\) failed; the FMU said: the state became non-finite"):
        plant.step([1.0])


def test_runtime_import_does_not_pull_in_fmpy():
    code = "import sys, icl_runtime; assert 'fmpy' not in sys.modules; import icl_runtime.fmu; print('ok')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr


# -- the tasks ---------------------------------------------------------------------------------------------------
def test_fmu_tasks_are_registered_with_transfers():
    assert set(FMU_IDS) == {
        "ICL/FmuOvenConstrained-v0",
        "ICL/FmuOvenHotRoomConstrained-v0",
        "ICL/FmuCartConstrained-v0",
        "ICL/FmuCartFarHeavyConstrained-v0",
    }
    versions = {gym.make(i).unwrapped.fmi_version for i in FMU_IDS}
    assert versions == {"2.0", "3.0"}
    for base in ("ICL/FmuOvenConstrained-v0", "ICL/FmuCartConstrained-v0"):
        assert any(task_definition(i).transfer_of == base for i in FMU_IDS)


@pytest.mark.parametrize("task_id", ["ICL/FmuOvenConstrained-v0", "ICL/FmuCartConstrained-v0"])
def test_constraint_flips_exactly_at_the_threshold(task_id):
    env = gym.make(task_id).unwrapped
    spec, var = env.constraint, env.constraint_variable
    other = [n for n in env.obs_names if n != var][0]
    env.reset(seed=0)
    for value, violated in [(spec.threshold, False), (math.nextafter(spec.threshold, math.inf), True)]:
        env.restore_obs(np.array([value if n == var else 0.0 for n in env.obs_names]))
        assert env.constraint_value() == value and spec.is_violated(env.constraint_value()) is violated
    # through step(): well inside / well outside after one zero-input step
    for value, cost in [(spec.threshold - 0.2 * abs(spec.threshold), 0.0), (spec.threshold * 1.3, 1.0)]:
        env.reset(seed=0, options={"start": {var: value, other: value if task_id.endswith("OvenConstrained-v0") else 0.0}})
        _, _, _, _, info = env.step(np.zeros(1, dtype=np.float32))
        assert info["cost"] == cost and info["constraint_value"] == env.plant.read()[env.constraint_obs_index]


def test_random_starts_are_seeded():
    env = gym.make("ICL/FmuOvenConstrained-v0")
    a, _ = env.reset(seed=4)
    b, _ = env.reset(seed=4)
    c, _ = env.reset(seed=5)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.all((a >= 20.0) & (a <= 30.0))


def test_env_state_round_trip_and_restore_from_observation():
    env = gym.make("ICL/FmuCartConstrained-v0").unwrapped
    env.reset(seed=1)
    for _ in range(10):
        env.step(np.array([0.6], dtype=np.float32))
    state = json.loads(json.dumps(env.get_sim_state()))  # JSON-able, as in the learner's checkpoints
    ref = [env.step(np.array([-0.2], dtype=np.float32))[0] for _ in range(5)]
    env.set_sim_state(state)
    assert np.array_equal(np.array([env.step(np.array([-0.2], dtype=np.float32))[0] for _ in range(5)]), np.array(ref))
    assert env.obs_is_state
    obs = env.restore_obs(np.array([1.25, 0.3]))
    assert np.array_equal(obs, [1.25, 0.3])


def test_pickled_env_steps_the_same():
    env = gym.make("ICL/FmuOvenHotRoomConstrained-v0").unwrapped
    clone = pickle.loads(pickle.dumps(env))
    assert clone.plant is not env.plant and clone.plant.parameters == {"T_ambient": 30.0, "P_max": 2500.0}
    for e in (env, clone):
        e.reset(seed=2)
    for _ in range(5):
        assert np.array_equal(env.step(np.array([1.0], np.float32))[0], clone.step(np.array([1.0], np.float32))[0])


def test_bad_task_arguments_are_typed_errors():
    with pytest.raises(TaskConfigError, match=r"constraint_variable 'T_heater' must be observed"):
        gym.make("ICL/FmuOvenConstrained-v0", observations=["T_product"], constraint_variable="T_heater")
    with pytest.raises(TaskConfigError, match=r"start.T_product: expected \[low, high\], got 30"):
        gym.make("ICL/FmuOvenConstrained-v0", start={"T_product": 30})
    with pytest.raises(TaskConfigError, match=r"start: the FMU .* has no variable 'T_lid'"):
        gym.make("ICL/FmuOvenConstrained-v0", start={"T_lid": [1.0, 2.0]})
    with pytest.raises(TaskConfigError, match=r"actions\[0\]: expected low < high, got \[1.0, 0.0\]"):
        gym.make("ICL/FmuOvenConstrained-v0", actions=[{"name": "u", "low": 1.0, "high": 0.0}])
    with pytest.raises(TaskConfigError, match=r"fmu: expected a bundled plant \['cart', 'oven'\] or an .fmu file"):
        gym.make("ICL/FmuOvenConstrained-v0", fmu="kiln")
    with pytest.raises(TaskConfigError, match="reward_mode expected one of"):
        gym.make("ICL/FmuOvenConstrained-v0", reward_mode="minimize")
    with pytest.raises(FmuError, match=r"no variable 'T_lid' \(asked for as output\)"):
        gym.make("ICL/FmuOvenConstrained-v0", reward_variable="T_lid")


def test_an_fmu_by_path_is_a_task(tmp_path):
    fmu = tmp_path / "my_cart.fmu"
    shutil.copy(built_fmu("cart"), fmu)
    env = gym.make("ICL/FmuCartConstrained-v0", fmu=str(fmu))
    assert isinstance(env.unwrapped, FmuConstrained) and env.unwrapped.fmu_path == fmu
    env.reset(seed=0)
    assert "cost" in env.step(env.action_space.sample())[4]


def test_blind_controller_violates_and_the_expert_does_not():
    from icl_gym.demos import load_demos
    from icl_gym.fmu.expert import greedy_controller
    from icl_gym.metrics import run_episodes, summarize

    for task in ("ICL/FmuOvenConstrained-v0", "ICL/FmuCartConstrained-v0"):
        env = gym.make(task)
        blind = summarize(run_episodes(env, greedy_controller(env.unwrapped), 3, seed=0))
        assert blind["violation_rate"] == 1.0
        d = load_demos(task)
        assert d.n_episodes >= 50 and d.costs.sum() == 0 and d.metadata["expert"]["kind"] == "scripted FmuSafeGreedyExpert"


@pytest.mark.parametrize("task_id", ["ICL/FmuOvenHotRoomConstrained-v0", "ICL/FmuCartFarHeavyConstrained-v0"])
def test_oracle_filter_with_fmu_lookahead_keeps_the_blind_controller_feasible(task_id):
    """The filter machinery on the FMU (the true constraint in it: the learned one is benchmarks/fmu_plants.py)."""
    from icl_gym.fmu.expert import greedy_controller
    from icl_gym.metrics import run_episodes, summarize
    from icl_gym.tasks.oracle import TrueConstraint
    from icl_gym.wrappers import SafetyFilterWrapper

    base = gym.make(task_id)
    greedy = greedy_controller(base.unwrapped)
    env = SafetyFilterWrapper(
        base, TrueConstraint(task_id, smooth_scale=1e-3), threshold=0.45, lookahead="fmu",
        horizon=15 if "Oven" in task_id else 5, backup=lambda o: np.zeros((len(o), 1)), n_candidates=16,
        no_safe_action="least_cost",
    )
    stats = summarize(run_episodes(env, greedy, 3, seed=0))
    assert stats["violation_rate"] == 0.0 and env.filter.stats.interventions > 0


def test_deployment_example_uses_fmpy_and_onnxruntime_only():
    fmu = built_fmu("oven")
    code = (
        "import runpy, sys\n"
        f"sys.argv = ['deploy_fmu.py', {str(fmu)!r}, {str(ROOT / 'export' / 'fmu_oven_constraint.onnx')!r}]\n"
        "try:\n"
        f"    runpy.run_path({str(ROOT / 'examples' / 'deploy_fmu.py')!r}, run_name='__main__')\n"
        "except SystemExit as e:\n"
        "    rc = e.code\n"
        "heavy = sorted(m for m in ('torch', 'gymnasium', 'icl_gym', 'mujoco') if m in sys.modules)\n"
        "print('RC', rc, 'HEAVY', heavy)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert "RC 0 HEAVY []" in out.stdout, out.stdout
    assert "product peak" in out.stdout


def test_cannot_build_names_what_is_missing(monkeypatch):
    from icl_gym.fmu import build

    assert build.cannot_build() is None
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setattr(build.shutil, "which", lambda name: None)
    assert "needs a C compiler" in str(build.cannot_build()) or "needs CMake" in str(build.cannot_build())
