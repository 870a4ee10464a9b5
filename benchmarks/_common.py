"""What every benchmark writes beside its numbers: command, commit, machine, package versions."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from importlib import metadata
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent.parent / "results"


def provenance() -> dict[str, Any]:
    try:
        commit = subprocess.run(
            ["git", "rev-parse", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = bool(
            subprocess.run(
                ["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True
            ).stdout.strip()
        )
    except (OSError, subprocess.CalledProcessError):
        commit, dirty = "unknown", False
    versions = {}
    for pkg in ("gymnasium", "mujoco", "stable-baselines3", "torch", "onnxruntime", "numpy"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            pass
    return {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "commit": commit + ("+dirty" if dirty else ""),
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores, {platform.system()}".strip(),
        "python": platform.python_version(),
        "versions": versions,
    }


def write_result(name: str, payload: dict[str, Any], *, prov: dict[str, Any] | None = None) -> Path:
    """Write ``results/<name>`` atomically, with provenance (this process's, unless ``prov`` is given)."""
    target = RESULTS / name
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=target.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        json.dump({"provenance": prov or provenance(), **payload}, fh, indent=2)
    os.chmod(tmp, 0o644)
    os.replace(tmp, target)
    return target


def restat(name: str, summarize: Any) -> Path:
    """Recompute the summary of a committed result file from its per-run rows (no rerun): ``summarize(payload)``
    returns the updated payload; the runs' provenance is kept and this recomputation is recorded beside it."""
    payload = json.loads((RESULTS / name).read_text())
    prov = payload.pop("provenance")
    payload = summarize(payload)
    here = provenance()
    payload["summary_provenance"] = {k: here[k] for k in ("command", "commit", "date")}
    payload["summary_provenance"]["rliable"] = metadata.version("rliable")
    return write_result(name, payload, prov=prov)
