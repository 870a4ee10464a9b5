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


def main(path: str) -> None:
    constraint = LearnedConstraint.load(path)
    print(
        f"loaded {path}: task {constraint.metadata.task_id}, outputs {constraint.output_names}, "
        f"threshold {constraint.metadata.recommended_threshold:.3f}"
    )
    safe = SafetyFilter(constraint, fallback_action=np.zeros(constraint.act_dim))
    obs = np.array([-1.5, 0.0, 0.0, 0.0])
    for _ in range(60):  # a crude kinematic stand-in for the plant: 0.05 s steps, speed follows the action
        decision = safe(obs, controller(obs))
        vel = 0.5 * obs[2:4] + 0.5 * decision.action
        obs = np.concatenate([obs[:2] + 0.05 * vel, vel])
    print("filter stats", safe.stats.as_dict())
    print(
        "invalid input ->", safe(np.full(constraint.obs_dim, np.nan), np.zeros(constraint.act_dim)).fallback
    )


if __name__ == "__main__":
    main(sys.argv[1])
