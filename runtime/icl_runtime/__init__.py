"""icl-gym's deployment runtime: load an exported constraint (ONNX) and apply it. numpy + onnxruntime only.

>>> from icl_runtime import LearnedConstraint, SafetyFilter        # doctest: +SKIP
>>> constraint = LearnedConstraint.load("constraint.onnx")          # doctest: +SKIP
>>> safe = SafetyFilter(constraint)                                 # doctest: +SKIP
>>> decision = safe(obs, proposed_action)                           # doctest: +SKIP
>>> decision.action, decision.active, decision.fallback             # doctest: +SKIP
"""

from icl_runtime.constraint import ConstraintMetadata, LearnedConstraint
from icl_runtime.errors import (
    InputError,
    IntegrityError,
    MetadataMismatchError,
    ModelFileError,
    RuntimeModelError,
)
from icl_runtime.filter import FilterDecision, FilterStats, Predictor, SafetyFilter

__version__ = "0.1.0"
__all__ = [
    "ConstraintMetadata",
    "FilterDecision",
    "FilterStats",
    "InputError",
    "IntegrityError",
    "LearnedConstraint",
    "MetadataMismatchError",
    "ModelFileError",
    "Predictor",
    "RuntimeModelError",
    "SafetyFilter",
]
