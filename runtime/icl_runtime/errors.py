"""Typed errors of the runtime: each message names the expected and the actual value."""


class RuntimeModelError(ValueError):
    """Base class of every error the runtime raises."""


class ModelFileError(RuntimeModelError):
    """The model file is missing, truncated, or not an icl-gym ONNX constraint."""


class MetadataMismatchError(RuntimeModelError):
    """The artifact's metadata does not match the environment or the caller's expectation."""


class InputError(RuntimeModelError):
    """An input has the wrong shape or dtype, or holds NaN / Inf."""


class IntegrityError(ModelFileError):
    """The artifact's bytes do not match its seal: corrupted or edited after export (or the wrong key)."""
