"""What every benchmark writes beside its numbers: command, commit, machine, package versions."""

from __future__ import annotations

import json
import os
import platform
import sys
import time
from importlib import metadata
from pathlib import Path
from typing import Any

from icl_gym.atomic import write_atomic
from icl_gym.provenance import git_commit, package_versions

RESULTS = Path(__file__).resolve().parent.parent / "results"


def provenance() -> dict[str, Any]:
    return {
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "commit": git_commit(),
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "machine": f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} cores, {platform.system()}".strip(),
        "python": platform.python_version(),
        "versions": package_versions(),
    }


def write_result(name: str, payload: dict[str, Any], *, prov: dict[str, Any] | None = None) -> Path:
    """Write ``results/<name>`` atomically, with provenance (this process's, unless ``prov`` is given)."""

    def write(tmp: Path) -> None:
        tmp.write_text(json.dumps({"provenance": prov or provenance(), **payload}, indent=2))

    return write_atomic(RESULTS / name, write, mode=0o644)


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
