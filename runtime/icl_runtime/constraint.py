"""An exported constraint, loaded with onnxruntime: ``c(s, a)`` (and ``Q_c(s, a)`` when exported).

>>> from icl_runtime import LearnedConstraint                        # doctest: +SKIP
>>> c = LearnedConstraint.load("export/pointnav_constraint.onnx")    # doctest: +SKIP
>>> c.cost(obs, act)            # one state: float; a batch (B, obs_dim), (B, act_dim): (B,) array
"""

from __future__ import annotations

import base64
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import onnxruntime as ort

from icl_runtime import schema
from icl_runtime.errors import InputError, IntegrityError, MetadataMismatchError, ModelFileError


def _meta_error(path: str, key: str, expected: str, got: Any) -> MetadataMismatchError:
    return MetadataMismatchError(f"{path}: metadata {key!r}: expected {expected}, got {str(got)[:120]!r}")


def _parse_thresholds(raw: dict[str, str], outputs: list[str], path: str) -> dict[str, float]:
    """The recommended threshold of each output that has one; ``cost`` must have one, all finite."""
    thresholds = {}
    for o in outputs:
        key = schema.threshold_key(o)
        if key not in raw:
            continue
        try:
            t = float(raw[key])
        except ValueError:
            raise _meta_error(path, key, "a number", raw[key]) from None
        if not np.isfinite(t):
            raise _meta_error(path, key, "a finite number", raw[key])
        thresholds[o] = t
    if "cost" not in thresholds:
        raise _meta_error(path, schema.THRESHOLD, "a finite number", raw.get(schema.THRESHOLD))
    return thresholds


def _parse_bounds(raw: dict[str, str], key: str, n: int, path: str) -> tuple[np.ndarray, np.ndarray]:
    """``{"low": [...], "high": [...]}`` with ``n`` numbers (or null: unbounded) per side, low <= high."""
    b = _parse_json(raw, key, path)
    try:
        low = np.array([-np.inf if v is None else float(v) for v in b["low"]], dtype=np.float64)
        high = np.array([np.inf if v is None else float(v) for v in b["high"]], dtype=np.float64)
    except (TypeError, KeyError, ValueError):
        raise _meta_error(path, key, '{"low": [...], "high": [...]} of numbers or null', raw[key]) from None
    if low.shape != (n,) or high.shape != (n,) or np.any(np.isnan(low)) or np.any(np.isnan(high)):
        raise _meta_error(path, key, f"{n} bounds per side", raw[key])
    if np.any(low > high):
        raise _meta_error(path, key, "low <= high", raw[key])
    return low, high


@dataclass(frozen=True)
class ConstraintMetadata:
    """What the artifact says about itself (``metadata_props``), parsed and checked once on load.

    Every value is validated in :meth:`parse` (types, sizes, finite thresholds, bounds of the right length with
    low <= high), so a malformed file is refused with a :class:`MetadataMismatchError` naming the key."""

    raw: dict[str, str]
    obs_dim: int
    act_dim: int
    task_id: str
    outputs: list[str]
    thresholds: dict[str, float]
    obs_low: np.ndarray
    obs_high: np.ndarray
    act_low: np.ndarray
    act_high: np.ndarray
    reads_action: bool
    constraint_kind: str
    recommended_penalty_weight: float

    @classmethod
    def parse(cls, raw: dict[str, str], path: str = "<artifact>") -> ConstraintMetadata:
        missing = [k for k in schema.REQUIRED if k not in raw]
        if missing:
            raise ModelFileError(f"{path}: not a sealed icl-gym constraint: metadata lacks {missing}")
        if raw[schema.FORMAT] != schema.FORMAT_VERSION:
            raise MetadataMismatchError(
                f"{path}: format version expected {schema.FORMAT_VERSION}, got {raw[schema.FORMAT]!r} "
                "(re-export the run with this version of icl-gym)"
            )
        dims = {}
        for key in (schema.OBS_DIM, schema.ACT_DIM):
            v = raw[key]
            if not v.isdigit() or int(v) < 1:
                raise _meta_error(path, key, "a positive integer", v)
            dims[key] = int(v)
        outputs = _parse_json(raw, schema.OUTPUTS, path)
        if not (isinstance(outputs, list) and outputs and all(isinstance(o, str) for o in outputs)):
            raise _meta_error(path, schema.OUTPUTS, "a non-empty JSON list of names", raw[schema.OUTPUTS])
        if "cost" not in outputs:
            raise _meta_error(path, schema.OUTPUTS, "a list containing 'cost'", outputs)
        thresholds = _parse_thresholds(raw, outputs, path)
        bounds = {
            "obs": _parse_bounds(raw, schema.OBS_BOUNDS, dims[schema.OBS_DIM], path),
            "act": _parse_bounds(raw, schema.ACT_BOUNDS, dims[schema.ACT_DIM], path),
        }
        try:
            penalty = float(raw.get(schema.PENALTY_WEIGHT, "1.0"))
        except ValueError:
            raise _meta_error(path, schema.PENALTY_WEIGHT, "a number", raw[schema.PENALTY_WEIGHT]) from None
        if not (np.isfinite(penalty) and penalty >= 0):
            raise _meta_error(path, schema.PENALTY_WEIGHT, "a finite number >= 0", raw[schema.PENALTY_WEIGHT])
        reads_action = raw.get(schema.READS_ACTION, "true")
        if reads_action not in ("true", "false"):
            raise _meta_error(path, schema.READS_ACTION, "'true' or 'false'", reads_action)
        return cls(
            raw=dict(raw),
            obs_dim=dims[schema.OBS_DIM],
            act_dim=dims[schema.ACT_DIM],
            task_id=raw[schema.TASK_ID],
            outputs=list(outputs),
            thresholds=thresholds,
            obs_low=bounds["obs"][0],
            obs_high=bounds["obs"][1],
            act_low=bounds["act"][0],
            act_high=bounds["act"][1],
            reads_action=reads_action == "true",
            constraint_kind=raw.get(schema.CONSTRAINT_KIND, "irl"),
            recommended_penalty_weight=penalty,
        )

    @property
    def recommended_threshold(self) -> float:
        return self.thresholds["cost"]

    def bounds(self, which: str) -> tuple[np.ndarray, np.ndarray]:
        """``which`` in {"obs", "act"}: (low, high) float64 arrays (``null`` in the file means unbounded)."""
        if which == "obs":
            return self.obs_low.copy(), self.obs_high.copy()
        if which == "act":
            return self.act_low.copy(), self.act_high.copy()
        raise ValueError(f"bounds: expected 'obs' or 'act', got {which!r}")

    @property
    def cost_obs_features(self) -> list[int] | None:
        """The observation components the ``cost`` output reads (the preprocessing record's ``obs_features``);
        None when the record does not say (then every component may matter)."""
        try:
            feats = json.loads(self.raw.get(schema.PREPROCESSING, "{}")).get("obs_features")
        except (json.JSONDecodeError, AttributeError):
            return None
        if isinstance(feats, list) and all(isinstance(f, int) and 0 <= f < self.obs_dim for f in feats) and feats:
            return list(feats)
        return None

    @property
    def resolution(self) -> float | None:
        """How finely the evidence pins a recovered set's boundary, in the units of the observation components
        its cost reads: one demonstrator step (the recovery report's ``evidence_resolution``, recorded under the
        own-path evidence rules: the largest distance a demonstration moves in one step). None when the artifact
        records none (an IRL cost, or a rule that measures its radius in standardised units)."""
        try:
            value = float(json.loads(self.raw.get(schema.RECOVERY_REPORT, "{}")).get("evidence_resolution"))
        except (json.JSONDecodeError, AttributeError, TypeError, ValueError):
            return None
        return value if math.isfinite(value) and value > 0 else None

    def threshold_for(self, output: str) -> float:
        if output not in self.thresholds:
            raise MetadataMismatchError(
                f"no recommended threshold for output {output!r}; the artifact has {self.outputs}"
            )
        return self.thresholds[output]


def _parse_json(raw: dict[str, str], key: str, path: str) -> Any:
    try:
        return json.loads(raw[key])
    except (json.JSONDecodeError, TypeError):
        raise _meta_error(path, key, "JSON", raw[key]) from None


_F32_MAX = float(np.finfo(np.float32).max)
_SMALL = 256  # up to this many values the finiteness check is a Python sum (faster than a numpy ufunc call)


def _finite(a32: np.ndarray) -> bool:
    """All values of a float32 array finite. Small arrays: the float64 sum of float32 values cannot overflow, so
    it is finite exactly when every value is."""
    if a32.size <= _SMALL:
        return math.isfinite(sum((a32 if a32.ndim == 1 else a32.ravel()).tolist()))
    return bool(np.isfinite(a32).all())


def _check_array(x: Any, dim: int, name: str) -> tuple[np.ndarray, bool]:
    """``x`` as a C-contiguous float32 ``(B, dim)`` array, and whether it was one row ``(dim,)``; InputError
    naming what was expected otherwise (type, dtype, shape, NaN / Inf, float32 range). A C-contiguous float32
    array passes without a copy (the batch-1 fast path)."""
    if isinstance(x, np.ndarray):
        arr = x
    elif isinstance(x, list | tuple):
        arr = np.asarray(x)
    else:
        raise InputError(f"{name}: expected a numpy array of shape ({dim},) or (B, {dim}), got {type(x).__name__}")
    if arr.dtype.kind not in "fiu":
        raise InputError(f"{name}: expected a real numeric dtype (float32 / float64), got {arr.dtype}")
    single = arr.ndim == 1
    arr2 = arr[None, :] if single else arr
    if arr2.ndim != 2 or arr2.shape[1] != dim:
        raise InputError(f"{name}: expected shape ({dim},) or (B, {dim}), got {arr.shape}")
    if arr2.dtype == np.float32 and arr2.flags.c_contiguous:  # the fast path: no copy, one check
        if not _finite(arr2):
            raise InputError(f"{name}: contains NaN or Inf")
        return arr2, single
    if arr2.dtype.kind == "f" and arr2.size and not np.isfinite(arr2).all():
        raise InputError(f"{name}: contains NaN or Inf")
    # finite here; within float32's range, the cast below cannot make an Inf, so nothing to check after it
    if arr2.size and (arr2.max() > _F32_MAX or arr2.min() < -_F32_MAX):
        raise InputError(f"{name}: a value is outside float32's range (|x| > 3.4e38): {np.abs(arr2).max():.3g}")
    return np.ascontiguousarray(arr2, dtype=np.float32), single


def _session(data: bytes, threads: int) -> ort.InferenceSession:
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = threads
    opts.inter_op_num_threads = 1
    return ort.InferenceSession(data, sess_options=opts, providers=["CPUExecutionProvider"])


def _direct_run(session: ort.InferenceSession) -> Any:
    """``feed -> outputs`` for a one-output session: the binding's own ``run`` (``session._sess``), which skips
    the Python wrapper's per-call input-name validation (~1.4 us of the ~10 us batch-1 cost call; the names are
    fixed and were checked on load), or the public ``run`` where this onnxruntime has no such binding."""
    names = [o.name for o in session.get_outputs()]
    binding = getattr(session, "_sess", None)
    public = lambda feed: session.run(names, feed)  # noqa: E731
    if binding is None or not hasattr(binding, "run"):
        return public
    fast = lambda feed: binding.run(names, feed, None)  # noqa: E731
    probe = {i.name: np.zeros([1 if not isinstance(d, int) else d for d in i.shape], np.float32) for i in session.get_inputs()}
    try:
        ok = np.array_equal(np.asarray(fast(probe)[0]), np.asarray(public(probe)[0]), equal_nan=True)
    except Exception:  # another onnxruntime's binding signature: the public path
        return public
    return fast if ok else public


def _probe_inputs(meta: ConstraintMetadata, n: int = 64) -> tuple[np.ndarray, np.ndarray]:
    """Deterministic inputs across the artifact's bounds (infinite bounds read as +-10) for self-checks."""
    rng = np.random.default_rng(0)

    def draw(kind: str, dim: int) -> np.ndarray:
        low, high = (np.clip(b, -10.0, 10.0) for b in meta.bounds(kind))
        return rng.uniform(low, high, (n, dim)).astype(np.float32)

    return draw("obs", meta.obs_dim), draw("act", meta.act_dim)


def _check_seal(data: bytes, path: Path, key: bytes | None) -> tuple[str, str]:
    """The file's seal and its kind, verified on the raw bytes before any parser sees the model
    (:class:`ModelFileError` / :class:`IntegrityError` otherwise)."""
    if len(data) == 0:
        raise ModelFileError(f"{path}: empty file (expected an ONNX model)")
    # the seal is checked on the raw bytes before any parser sees the model
    seal, kind = schema.find_prop(data, schema.SEAL), schema.find_prop(data, schema.SEAL_KIND)
    if seal is None or kind is None:
        raise ModelFileError(
            f"{path}: not a sealed icl-gym constraint (no {schema.SEAL!r} / {schema.SEAL_KIND!r} entry "
            f"found once in the file; artifacts of format < {schema.FORMAT_VERSION} must be re-exported)"
        )
    if kind not in ("sha256", "hmac-sha256"):
        raise IntegrityError(f"{path}: seal kind expected 'sha256' or 'hmac-sha256', got {kind!r}")
    if key is not None and kind != "hmac-sha256":
        raise IntegrityError(
            f"{path}: a signing key was given, but the artifact is only sealed with {kind!r} (not signed)"
        )
    if kind == "hmac-sha256" and key is None:
        raise IntegrityError(f"{path}: the artifact is signed (hmac-sha256): pass key= to verify it")
    ok, computed = schema.unseal_check(data, seal, key)
    if not ok:
        raise IntegrityError(
            f"{path}: the file was modified after export (weights, graph or metadata): recorded "
            f"{kind} {seal[:16]}..., computed {computed[:16]}...; refusing to load it"
        )
    return seal, kind


class LearnedConstraint:
    """A loaded constraint artifact. Threads: one ``InferenceSession`` per instance."""

    def __init__(
        self,
        session: ort.InferenceSession,
        metadata: ConstraintMetadata,
        path: str,
        cost_session: ort.InferenceSession | None = None,
    ) -> None:
        self.session, self.metadata, self.path = session, metadata, path
        self.obs_dim, self.act_dim = metadata.obs_dim, metadata.act_dim
        self.output_names = [o.name for o in session.get_outputs()]
        # the "cost" output alone (the artifact's embedded cost graph, see schema.COST_GRAPH): the graph with
        # every output runs each sub-network on every call, ~2x the batch-1 latency of this one
        self._cost_session = cost_session
        self._outputs = frozenset(self.output_names)
        feeds = [i.name for i in cost_session.get_inputs()] if cost_session is not None else []
        self._cost_reads_act = "act" in feeds
        self._cost_call = _direct_run(cost_session) if cost_session is not None else None

    @classmethod
    def load(
        cls,
        path: str | Path,
        *,
        threads: int = 1,
        expected_task: str | None = None,
        obs_dim: int | None = None,
        act_dim: int | None = None,
        key: bytes | None = None,
    ) -> LearnedConstraint:
        """Load and check an artifact: its seal (any change to the file is refused with
        :class:`IntegrityError`; ``key``: the secret of a signed artifact), its metadata against the graph, and
        the optional ``expected_task`` / sizes."""
        path = Path(path)
        if not path.exists():
            raise ModelFileError(f"constraint model not found: {path}")
        data = path.read_bytes()
        seal, kind = _check_seal(data, path, key)
        try:
            session = _session(data, threads)
        except Exception as exc:  # onnxruntime raises its own exception types for bad protobufs
            raise ModelFileError(
                f"{path}: not a readable ONNX model ({type(exc).__name__}: {str(exc)[:200]})"
            ) from exc
        raw = dict(session.get_modelmeta().custom_metadata_map)
        meta = ConstraintMetadata.parse(raw, str(path))
        if raw[schema.SEAL] != seal or raw[schema.SEAL_KIND] != kind:
            raise IntegrityError(f"{path}: the seal read from the bytes differs from the parsed metadata")
        inputs = {i.name: i.shape for i in session.get_inputs()}
        if set(inputs) != {"obs", "act"}:
            raise ModelFileError(f"{path}: inputs expected ['act', 'obs'], got {sorted(inputs)}")
        if inputs["obs"][1] != meta.obs_dim or inputs["act"][1] != meta.act_dim:
            raise MetadataMismatchError(
                f"{path}: graph inputs {inputs} disagree with metadata obs_dim={meta.obs_dim}, "
                f"act_dim={meta.act_dim}"
            )
        graph_outputs = [o.name for o in session.get_outputs()]
        if graph_outputs != meta.outputs:
            raise MetadataMismatchError(
                f"{path}: graph outputs {graph_outputs} disagree with metadata outputs {meta.outputs}"
            )
        cost_session = cls._cost_graph(session, meta, raw, str(path), threads)
        c = cls(session, meta, str(path), cost_session)
        c.check_compatible(expected_task=expected_task, obs_dim=obs_dim, act_dim=act_dim)
        return c

    @staticmethod
    def _cost_graph(
        session: ort.InferenceSession, meta: ConstraintMetadata, raw: dict[str, str], path: str, threads: int
    ) -> ort.InferenceSession | None:
        """The embedded cost-only graph (sealed with the file), checked to give the full graph's ``cost`` on
        probe inputs; None when the artifact has none (older exports: the full graph serves every output)."""
        if schema.COST_GRAPH not in raw:
            return None
        try:
            sub = _session(base64.b64decode(raw[schema.COST_GRAPH], validate=True), threads)
        except Exception as exc:  # binascii.Error or onnxruntime's own exception types
            raise ModelFileError(
                f"{path}: metadata {schema.COST_GRAPH!r} is not a readable ONNX graph ({type(exc).__name__})"
            ) from exc
        feeds = [i.name for i in sub.get_inputs()]
        outs = [o.name for o in sub.get_outputs()]
        if outs != ["cost"] or not set(feeds) <= {"obs", "act"}:
            raise MetadataMismatchError(
                f"{path}: the embedded cost graph: expected inputs from ['act', 'obs'] and outputs ['cost'], "
                f"got {sorted(feeds)} and {outs}"
            )
        o, a = _probe_inputs(meta)
        full = np.asarray(session.run(["cost"], {"obs": o, "act": a})[0]).reshape(-1)
        fast = np.asarray(sub.run(None, {k: {"obs": o, "act": a}[k] for k in feeds})[0]).reshape(-1)
        if full.shape != fast.shape or not np.allclose(full, fast, rtol=1e-4, atol=1e-5, equal_nan=True):
            diff = float(np.nanmax(np.abs(full - fast))) if full.shape == fast.shape else float("inf")
            raise IntegrityError(
                f"{path}: the embedded cost graph disagrees with the full graph's 'cost' (max abs diff {diff:.3g})"
            )
        return sub

    def _run(self, obs: np.ndarray, act: np.ndarray, output: str) -> np.ndarray:
        """One output, (B,), for checked inputs (float32, C-contiguous, equal batch sizes); unchecked: NaN in,
        NaN out (the filter's internal calls rank that as unsafe)."""
        if self._cost_call is not None and output == "cost":
            return self._cost_call({"obs": obs, "act": act} if self._cost_reads_act else {"obs": obs})[0].reshape(-1)
        return np.asarray(self.session.run([output], {"obs": obs, "act": act})[0]).reshape(-1)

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

    def _pair(self, obs: Any, act: Any) -> tuple[np.ndarray, np.ndarray, bool]:
        o, single_o = _check_array(obs, self.obs_dim, "obs")
        a, single_a = _check_array(act, self.act_dim, "act")
        if len(o) != len(a):
            if len(o) != 1:
                raise InputError(f"obs and act batch sizes differ: {len(o)} vs {len(a)}")
            o = np.repeat(o, len(a), axis=0)
        return o, a, single_o and single_a

    def evaluate(self, obs: Any, act: Any) -> dict[str, np.ndarray]:
        """Every output for a batch: ``{"cost": (B,), "cost_q": (B,) if exported}`` (float32)."""
        o, a, _ = self._pair(obs, act)
        outs = self.session.run(None, {"obs": o, "act": a})
        return {name: np.asarray(v).reshape(-1) for name, v in zip(self.output_names, outs, strict=True)}

    def cost(self, obs: Any, act: Any, output: str = "cost") -> np.ndarray | float:
        """c(s, a) (or another output, e.g. ``"cost_q"``): a float for one state, ``(B,)`` for a batch."""
        if output not in self._outputs:
            raise MetadataMismatchError(f"output {output!r} not in this artifact; it has {self.output_names}")
        o, a, single = self._pair(obs, act)
        out = self._run(o, a, output)
        return out.item() if single else out
