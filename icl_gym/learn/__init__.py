"""Constraint learning: the cost network, the IRL learner on SAC, its variants and the three-level baseline."""

from icl_gym.learn.config import VARIANTS, ConfigError, LearnerConfig, make_config
from icl_gym.learn.cost_net import CostNet, irl_constraint_loss
from icl_gym.learn.rundir import RunDir, RunDirError
from icl_gym.learn.trainer import ConstraintLearner, constraint_update, open_run
from icl_gym.metrics import roc_auc

__all__ = [
    "VARIANTS",
    "ConfigError",
    "ConstraintLearner",
    "CostNet",
    "LearnerConfig",
    "RunDir",
    "RunDirError",
    "constraint_update",
    "irl_constraint_loss",
    "make_config",
    "open_run",
    "roc_auc",
]
