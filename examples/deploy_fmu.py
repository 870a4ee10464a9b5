"""Deployment beside an FMU plant: fmpy steps the plant, onnxruntime scores the learned constraint.

Imports numpy, fmpy and icl_runtime only (no torch, gymnasium or icl_gym):

pip install "./runtime[fmu]"                     # icl-gym-runtime with fmpy
icl-gym fmu build oven --out oven.fmu            # the plant, once (any co-simulation FMU will do)
python examples/deploy_fmu.py oven.fmu export/fmu_oven_constraint.onnx

A constraint-blind controller runs the curing oven's heater at full power (it would burn the product at
T_product > 80 degC). The filter looks 15 steps (150 s) ahead in the FMU itself (state saved, each candidate
simulated, state restored) with "heater off" as the backup, and keeps the product below the limit.
Exits 1 if the product burns.
"""

import sys
import time

import numpy as np

from icl_runtime import LearnedConstraint, SafetyFilter
from icl_runtime.fmu import FmuLookahead, FmuPlant

LIMIT = 80.0  # the true limit, for the printout only: the filter never sees it


def controller(obs: np.ndarray) -> np.ndarray:
    """Heater at full power, always: the fastest cure, and it overheats."""
    return np.array([1.0])


def heater_off(obs: np.ndarray) -> np.ndarray:
    """The backup the filter may hand over to after the candidate action: heater off."""
    return np.zeros((len(np.atleast_2d(obs)), 1))


def main(fmu_path: str, onnx_path: str, steps: int = 100) -> int:
    constraint = LearnedConstraint.load(onnx_path, expected_task="ICL/FmuOvenConstrained-v0")
    plant = FmuPlant(fmu_path, inputs=["u"], outputs=["T_heater", "T_product"], step_size=10.0)
    print(f"plant {fmu_path}: FMI {plant.fmi_version}, constraint {onnx_path}: outputs {constraint.output_names}")
    safe = SafetyFilter(
        constraint,
        predictor=FmuLookahead(plant),
        horizon=15,
        backup=heater_off,
        n_candidates=32,
        no_safe_action="least_cost",
    )
    obs = plant.reset({"T_heater": 25.0, "T_product": 25.0})
    peak, heat, t0 = -np.inf, 0.0, time.perf_counter()
    for _ in range(steps):
        decision = safe(obs, controller(obs))
        obs = plant.step(decision.action)
        peak, heat = max(peak, float(obs[1])), heat + float(decision.action[0])
    wall = time.perf_counter() - t0
    plant.close()
    stats = safe.stats.as_dict()
    print(
        f"{steps} steps ({steps * 10:.0f} s of plant time) in {wall:.2f} s: product peak {peak:.2f} degC "
        f"(limit {LIMIT}), mean heater command {heat / steps:.2f}, filter active in "
        f"{stats['intervention_rate']:.0%} of steps"
    )
    return 0 if peak <= LIMIT else 1


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    sys.exit(main(sys.argv[1], sys.argv[2]))
