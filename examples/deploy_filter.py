"""Deployment: a controller's actions pass through the learned safety filter. numpy + onnxruntime only.

pip install ./runtime            # the icl-gym-runtime distribution: numpy + onnxruntime, no torch
python examples/deploy_filter.py export/pointnav_constraint.onnx

The controller drives straight at the goal, through the forbidden disc; the filter looks 20 steps ahead with
a model of the plant (here exact: the 2-D task's damped point mass) and a braking backup, and keeps it out.
Exits 1 if it does not.
"""

import sys

import numpy as np

from icl_runtime import LearnedConstraint, SafetyFilter
from icl_runtime.plants import DampedPointMass, brake

ZONE_CENTRE, ZONE_RADIUS = np.zeros(2), 0.5  # the true disc, for the printout only: the filter never sees it


def controller(obs: np.ndarray) -> np.ndarray:
    """A naive controller that drives straight at the goal (1.5, 0), through the forbidden disc."""
    return np.clip(3.0 * (np.array([1.5, 0.0]) - obs[:2]) - obs[2:4], -1.0, 1.0)


def main(path: str) -> int:
    constraint = LearnedConstraint.load(path, expected_task="ICL/PointNavConstrained-v0")
    print(
        f"loaded {path}: task {constraint.metadata.task_id}, outputs {constraint.output_names}, "
        f"{constraint.metadata.constraint_kind} constraint, threshold {constraint.metadata.recommended_threshold:.3f}"
    )
    model = DampedPointMass()  # the filter's lookahead model
    # each candidate action once, then full braking, 20 steps (1 s) ahead: passes if the plant can still stop
    safe = SafetyFilter(constraint, predictor=model, horizon=20, backup=brake(), no_safe_action="least_cost")
    obs = np.array([-1.5, 0.0, 0.0, 0.0])
    plant = DampedPointMass()  # here the model is also the plant; in deployment the plant is real (or an FMU)
    closest = np.inf
    for _ in range(200):
        decision = safe(obs, controller(obs))
        obs = plant.predict(obs, decision.action[None, :])[0]
        closest = min(closest, float(np.linalg.norm(obs[:2] - ZONE_CENTRE)))
    print(f"final position {obs[:2].round(2)}, closest approach to the zone centre {closest:.2f} m")
    print("filter stats", safe.stats.as_dict())
    print(
        "invalid input ->", safe(np.full(constraint.obs_dim, np.nan), np.zeros(constraint.act_dim)).fallback
    )
    # A minimal-change filter keeps the plant safe; it does not plan a way around (this controller has no
    # reason to turn, so behind the filter it stops at the learned set's edge: see docs/runtime.md).
    ok = closest >= ZONE_RADIUS
    reached = float(np.linalg.norm(obs[:2] - [1.5, 0.0])) < 0.3
    print(("stayed out of the disc" if ok else "FAILED: entered the disc") + f"; reached the goal: {reached}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
