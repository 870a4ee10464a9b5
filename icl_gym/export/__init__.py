"""Export: a finished run's cost net (and cost critic) -> a verified, self-contained ONNX artifact."""

from icl_gym.export.onnx_export import ExportVerificationError, export_constraint, load_run, weights_digest

__all__ = ["ExportVerificationError", "export_constraint", "load_run", "weights_digest"]
