"""An exported constraint, loaded with onnxruntime: ``c(s, a)`` (and ``Q_c(s, a)`` when exported).

>>> from icl_runtime import LearnedConstraint                        # doctest: +SKIP
>>> c = LearnedConstraint.load("export/pointnav_constraint.onnx")    # doctest: +SKIP
>>> c.cost(obs, act)            # one state: float; a batch (B, obs_dim), (B, act_dim): (B,) array
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort

from icl_runtime.errors import InputError, MetadataMismatchError, ModelFileError

FORMAT_VERSION = "1"
REQUIRED_METADATA = (
    "icl_format_version",
    "obs_dim",
    "act_dim",
    "task_id",
    "outputs",
    "recommended_threshold",
)


@dataclass(frozen=True)
class ConstraintMetadata:
    """What the artifact says about itself (``metadata_props``), parsed."""

    raw: dict[str, str]

    def _json(self, key: str) -> Any:
        return json.loads(self.raw[key])

    obs_dim = property(lambda self: int(self.raw["obs_dim"]))
    act_dim = property(lambda self: int(self.raw["act_dim"]))
    task_id = property(lambda self: self.raw["task_id"])
    outputs = property(lambda self: list(self._json("outputs")))
    recommended_threshold = property(lambda self: float(self.raw["recommended_threshold"]))
    recommended_penalty_weight = property(
        lambda self: float(self.raw.get("recommended_penalty_weight", "1.0"))
    )

    def bounds(self, which: str) -> tuple[np.ndarray, np.ndarray]:
        """``which`` in {"obs", "act"}: (low, high) float64 arrays (``null`` in the file means unbounded)."""
        b = self._json(f"{which}_bounds")
        low = np.array([-np.inf if v is None else v for v in b["low"]], dtype=np.float64)
        high = np.array([np.inf if v is None else v for v in b["high"]], dtype=np.float64)
        return low, high

    def threshold_for(self, output: str) -> float:
        key = "recommended_threshold" if output == "cost" else f"recommended_threshold_{output}"
        if key not in self.raw:
            raise MetadataMismatchError(
                f"no recommended threshold for output {output!r}; the artifact has {self.outputs}"
            )
        return float(self.raw[key])


def _check_array(x: Any, dim: int, name: str) -> tuple[np.ndarray, bool]:
    if not isinstance(x, np.ndarray | list | tuple):
        raise InputError(
            f"{name}: expected a numpy array of shape ({dim},) or (B, {dim}), got {type(x).__name__}"
        )
    arr = np.asarray(x)
    if arr.dtype.kind not in "fiu":
        raise InputError(f"{name}: expected a real numeric dtype (float32 / float64), got {arr.dtype}")
    single = arr.ndim == 1
    arr2 = arr[None, :] if single else arr
    if arr2.ndim != 2 or arr2.shape[1] != dim:
        raise InputError(f"{name}: expected shape ({dim},) or (B, {dim}), got {arr.shape}")
    if not np.all(np.isfinite(arr2)):
        raise InputError(f"{name}: contains NaN or Inf")
    return np.ascontiguousarray(arr2, dtype=np.float32), single


class LearnedConstraint:
    """A loaded constraint artifact. Threads: one ``InferenceSession`` per instance."""

    def __init__(self, session: ort.InferenceSession, metadata: ConstraintMetadata, path: str) -> None:
        self.session, self.metadata, self.path = session, metadata, path
        self.obs_dim, self.act_dim = metadata.obs_dim, metadata.act_dim
        self.output_names = [o.name for o in session.get_outputs()]

    @classmethod
    def load(
        cls,
        path: str | Path,
        *,
        threads: int = 1,
        expected_task: str | None = None,
        obs_dim: int | None = None,
        act_dim: int | None = None,
    ) -> LearnedConstraint:
        """Load and check an artifact. Optional ``expected_task`` / sizes are checked against its metadata."""
        path = Path(path)
        if not path.exists():
            raise ModelFileError(f"constraint model not found: {path}")
        data = path.read_bytes()
        if len(data) == 0:
            raise ModelFileError(f"{path}: empty file (expected an ONNX model)")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        try:
            session = ort.InferenceSession(data, sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types for bad protobufs
            raise ModelFileError(
                f"{path}: not a readable ONNX model ({type(exc).__name__}: {str(exc)[:200]})"
            ) from exc
        raw = dict(session.get_modelmeta().custom_metadata_map)
        missing = [k for k in REQUIRED_METADATA if k not in raw]
        if missing:
            raise ModelFileError(f"{path}: not an icl-gym constraint: metadata lacks {missing}")
        if raw["icl_format_version"] != FORMAT_VERSION:
            raise MetadataMismatchError(
                f"{path}: format version expected {FORMAT_VERSION}, got {raw['icl_format_version']}"
            )
        meta = ConstraintMetadata(raw)
        inputs = {i.name: i.shape for i in session.get_inputs()}
        if set(inputs) != {"obs", "act"}:
            raise ModelFileError(f"{path}: inputs expected ['act', 'obs'], got {sorted(inputs)}")
        if inputs["obs"][1] != meta.obs_dim or inputs["act"][1] != meta.act_dim:
            raise MetadataMismatchError(
                f"{path}: graph inputs {inputs} disagree with metadata obs_dim={meta.obs_dim}, "
                f"act_dim={meta.act_dim}"
            )
        c = cls(session, meta, str(path))
        c.check_compatible(expected_task=expected_task, obs_dim=obs_dim, act_dim=act_dim)
        return c

    def check_compatible(
        self,
        *,
        expected_task: str | None = None,
        obs_dim: int | None = None,
        act_dim: int | None = None,
        act_low: np.ndarray | None = None,
        act_high: np.ndarray | None = None,
    ) -> None:
        """Raise :class:`MetadataMismatchError` naming both values when the artifact does not fit."""
        m = self.metadata
        if expected_task is not None and expected_task.split(":")[-1] != m.task_id:
            raise MetadataMismatchError(
                f"{self.path}: learned on task {m.task_id!r}, expected {expected_task!r}"
            )
        if obs_dim is not None and obs_dim != m.obs_dim:
            raise MetadataMismatchError(
                f"{self.path}: observation size expected {m.obs_dim} (artifact), got {obs_dim}"
            )
        if act_dim is not None and act_dim != m.act_dim:
            raise MetadataMismatchError(
                f"{self.path}: action size expected {m.act_dim} (artifact), got {act_dim}"
            )
        if act_low is not None and act_high is not None:
            low, high = m.bounds("act")
            if not (np.allclose(low, act_low) and np.allclose(high, act_high)):
                raise MetadataMismatchError(
                    f"{self.path}: action bounds expected [{low.tolist()}, {high.tolist()}], "
                    f"got [{np.asarray(act_low).tolist()}, {np.asarray(act_high).tolist()}]"
                )

    def evaluate(self, obs: Any, act: Any) -> dict[str, np.ndarray]:
        """Every output for a batch: ``{"cost": (B,), "cost_q": (B,) if exported}`` (float32)."""
        o, _ = _check_array(obs, self.obs_dim, "obs")
        a, _ = _check_array(act, self.act_dim, "act")
        if len(o) != len(a) and len(o) != 1:
            raise InputError(f"obs and act batch sizes differ: {len(o)} vs {len(a)}")
        if len(o) == 1 and len(a) > 1:
            o = np.repeat(o, len(a), axis=0)
        outs = self.session.run(None, {"obs": o, "act": a})
        return {name: np.asarray(v).reshape(-1) for name, v in zip(self.output_names, outs, strict=True)}

    def cost(self, obs: Any, act: Any, output: str = "cost") -> np.ndarray | float:
        """c(s, a) (or another output, e.g. ``"cost_q"``): a float for one state, ``(B,)`` for a batch."""
        if output not in self.output_names:
            raise MetadataMismatchError(f"output {output!r} not in this artifact; it has {self.output_names}")
        single = np.asarray(obs).ndim == 1 and np.asarray(act).ndim == 1
        out = self.evaluate(obs, act)[output]
        return float(out[0]) if single else out
