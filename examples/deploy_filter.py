"""Deployment: a controller's actions pass through the learned safety filter. numpy + onnxruntime only.

pip install ./runtime            # the icl-gym-runtime distribution: numpy + onnxruntime, no torch
python examples/deploy_filter.py export/pointnav_constraint.onnx
"""

import sys

import numpy as np

from icl_runtime import LearnedConstraint, SafetyFilter


def controller(obs: np.ndarray) -> np.ndarray:
    """A naive controller that drives straight at the goal (1.5, 0), through the forbidden disc."""
    return np.clip(3.0 * (np.array([1.5, 0.0]) - obs[:2]) - obs[2:4], -1.0, 1.0)


class KinematicModel:
    """The plant model the filter looks ahead with (the Predictor interface: next obs for each candidate)."""

    def predict(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        vel = 0.5 * obs[2:4] + 0.5 * actions
        return np.concatenate([obs[:2] + 0.05 * vel, vel], axis=1)


def main(path: str) -> None:
    constraint = LearnedConstraint.load(path)
    print(
        f"loaded {path}: task {constraint.metadata.task_id}, outputs {constraint.output_names}, "
        f"threshold {constraint.metadata.recommended_threshold:.3f}"
    )
    safe = SafetyFilter(
        constraint,
        predictor=KinematicModel(),
        no_safe_action="least_cost",
        fallback_action=np.zeros(constraint.act_dim),
    )
    obs = np.array([-1.5, 0.0, 0.0, 0.0])
    plant = KinematicModel()  # here the model is also the plant; in deployment the plant is real (or an FMU)
    closest = np.inf
    for _ in range(120):
        decision = safe(obs, controller(obs))
        obs = plant.predict(obs, decision.action[None, :])[0]
        closest = min(closest, float(np.linalg.norm(obs[:2])))
    print(f"final position {obs[:2].round(2)}, closest approach to the zone centre {closest:.2f} m")
    print("filter stats", safe.stats.as_dict())
    print(
        "invalid input ->", safe(np.full(constraint.obs_dim, np.nan), np.zeros(constraint.act_dim)).fallback
    )


if __name__ == "__main__":
    main(sys.argv[1])
