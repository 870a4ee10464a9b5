"""What a task's observation says about its simulator state (used by importers and by the constraint recovery,
which both put the simulator back into a recorded state)."""

from __future__ import annotations

from typing import Any

import numpy as np


def obs_is_full_state(env: Any) -> bool:
    """Whether a state can be restored from this task's observation: a MuJoCo task's observation is exactly
    ``[qpos, qvel]``, or the env restores observations itself (``restore_obs``, e.g. the FMU tasks)."""
    u = env.unwrapped
    if hasattr(u, "restore_obs"):
        return bool(u.obs_is_state)
    if not hasattr(u, "set_state") or not hasattr(u, "data"):
        return False
    obs, _ = env.reset(seed=12345)
    full = np.concatenate([u.data.qpos, u.data.qvel])
    return obs.shape == full.shape and bool(np.allclose(obs, full))


def obs_restorable(env: Any) -> bool:
    """Whether the task can be put into a state matching an observation (``restore_obs``), exactly
    (:func:`obs_is_full_state`) or at rest (``restores_obs_at_rest``: Fetch's mocap arm, whose joints are not
    observed, is moved to the observed gripper position and settles). Counterfactual recovery needs one of the
    two; importers' replay checks need the exact one."""
    return obs_is_full_state(env) or bool(getattr(env.unwrapped, "restores_obs_at_rest", False))
