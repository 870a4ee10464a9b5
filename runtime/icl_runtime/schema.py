"""The artifact's schema, shared by the exporter (``icl_gym.export``) and the loader: one place for every key.

An artifact is one ONNX file: inputs ``obs`` (B, obs_dim) and ``act`` (B, act_dim), float32; outputs named in
``outputs``; string metadata (``metadata_props``) with the keys below. It is *sealed*: the key ``SEAL`` holds
the sha256 (or, with a secret key, the HMAC-SHA256) of the whole file's bytes with that value replaced by
``SEAL_PLACEHOLDER``, so any change to a weight, a graph node or a metadata value is detected on load with no
dependency beyond the standard library.
"""

from __future__ import annotations

import hashlib
import hmac

FORMAT_VERSION = "2"

FORMAT = "icl_format_version"
TASK_ID = "task_id"
OBS_DIM = "obs_dim"
ACT_DIM = "act_dim"
OBS_BOUNDS = "obs_bounds"
ACT_BOUNDS = "act_bounds"
OUTPUTS = "outputs"
THRESHOLD = "recommended_threshold"  # for the output "cost"; others: THRESHOLD + "_" + name
THRESHOLD_CALIBRATION = "threshold_calibration"
PENALTY_WEIGHT = "recommended_penalty_weight"
PREPROCESSING = "preprocessing"
CONSTRAINT_KIND = "constraint_kind"  # "recovered" (feasibility classifier) or "irl" (reward correction)
READS_ACTION = "reads_action"  # "true" / "false": whether the "cost" output depends on the action
RECOVERY_REPORT = "recovery_report"
COST_GRAPH = "cost_graph"  # optional: base64 ONNX of the "cost" output alone (the runtime's fast path)
SEAL = "icl_seal"
SEAL_KIND = "icl_seal_kind"  # "sha256" or "hmac-sha256"

REQUIRED = (FORMAT, TASK_ID, OBS_DIM, ACT_DIM, OBS_BOUNDS, ACT_BOUNDS, OUTPUTS, THRESHOLD, SEAL, SEAL_KIND)

SEAL_PLACEHOLDER = "icl-seal:" + "-" * 55  # as long as a hex sha256
assert len(SEAL_PLACEHOLDER) == 64


def threshold_key(output: str) -> str:
    return THRESHOLD if output == "cost" else f"{THRESHOLD}_{output}"


def find_prop(data: bytes, key: str) -> str | None:
    """A metadata value read straight from the serialised bytes (no ONNX parser): the protobuf entry
    ``StringStringEntryProto{key: 1, value: 2}`` with a short key and a value under 128 bytes. None unless the
    entry occurs exactly once."""
    tag = b"\x0a" + bytes([len(key)]) + key.encode() + b"\x12"
    if len(key) >= 128 or data.count(tag) != 1:
        return None
    i = data.index(tag) + len(tag)
    if i >= len(data) or data[i] >= 128:
        return None
    n = data[i]
    value = data[i + 1 : i + 1 + n]
    if len(value) != n:
        return None
    try:
        return value.decode("ascii")
    except UnicodeDecodeError:
        return None


def seal_digest(data_with_placeholder: bytes, key: bytes | None) -> str:
    """The seal of a file whose seal value is still ``SEAL_PLACEHOLDER``."""
    if key is None:
        return hashlib.sha256(data_with_placeholder).hexdigest()
    return hmac.new(key, data_with_placeholder, hashlib.sha256).hexdigest()


def seal_bytes(data: bytes, key: bytes | None = None) -> bytes:
    """Replace the one placeholder in a serialised model with its seal."""
    token = SEAL_PLACEHOLDER.encode()
    if data.count(token) != 1:
        raise ValueError(f"expected the seal placeholder exactly once in the model bytes, found {data.count(token)}")
    return data.replace(token, seal_digest(data, key).encode())


def unseal_check(data: bytes, recorded: str, key: bytes | None) -> tuple[bool, str]:
    """(matches, computed) for file bytes whose metadata records seal ``recorded``."""
    token = recorded.encode()
    if len(recorded) != 64 or data.count(token) != 1:
        return False, "<seal value not found exactly once in the file>"
    computed = seal_digest(data.replace(token, SEAL_PLACEHOLDER.encode()), key)
    return hmac.compare_digest(computed, recorded), computed
