"""Does a result regenerate unchanged? A result file as committed at an earlier revision beside the same file
made again now, leaf by leaf.

    python benchmarks/regeneration.py results/robotics_maze/s0.json --before 0adaec0
    python benchmarks/regeneration.py --runs RUN_BEFORE RUN_AFTER --name NAME --command "how both were made"

The second form compares two run folders of the same preset, task and seed made by two revisions of the code
(a git worktree of the earlier one on ``PYTHONPATH``): ``final_eval.json`` leaf by leaf, ``progress.csv``
column by column (wall time left out) and every tensor of ``cost_net.pt``, ``feasibility_net.pt`` and
``cost_critic.pt`` (largest absolute difference); writes ``results/regeneration/NAME.json``.

Every numeric leaf both versions have is compared (provenance, wall times and other timings left out: they
measure the machine, not the method); the figure is the largest absolute difference, with the leaves that
differ by more than ``--tol`` listed, and the leaves only one side has (a transfer task added since, say).
Writes ``results/regeneration/<path with / as __>.json``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
from pathlib import Path
from typing import Any

from _common import write_result

ROOT = Path(__file__).resolve().parent.parent
def is_timing(key: str) -> bool:
    """Leaf names that are timings (ending in ``_s`` or ``_ms``, or naming wall time, latency, overhead): not
    compared."""
    return key.endswith(("_s", "_ms")) or any(t in key for t in ("wall", "latency", "overhead"))


def leaves(d: Any, prefix: str = "") -> dict[str, float]:
    """The numeric leaves of a JSON value, by their dotted path (lists by index), provenance left out."""
    out: dict[str, float] = {}
    if isinstance(d, dict):
        for k, v in d.items():
            if k == "provenance" or is_timing(k):
                continue
            out.update(leaves(v, f"{prefix}{k}."))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            out.update(leaves(v, f"{prefix}{i}."))
    elif isinstance(d, bool) or d is None:
        pass
    elif isinstance(d, (int, float)):
        out[prefix.rstrip(".")] = float(d)
    return out


def compare(before: dict, after: dict, tol: float) -> dict[str, Any]:
    a, b = leaves(before), leaves(after)
    shared = sorted(set(a) & set(b))
    diffs = {k: abs(a[k] - b[k]) for k in shared if not (a[k] != a[k] and b[k] != b[k])}  # NaN == NaN here
    worst = max(diffs.values(), default=0.0)
    return {
        "n_compared": len(shared),
        "max_abs_diff": worst,
        "tolerance": tol,
        "unchanged": worst <= tol,
        "differing": {k: {"before": a[k], "after": b[k]} for k, v in sorted(diffs.items()) if v > tol},
        "only_before": sorted(set(a) - set(b)),
        "only_after": sorted(set(b) - set(a)),
    }


def compare_runs(before: Path, after: Path, tol: float) -> dict[str, Any]:
    import csv

    import torch as th

    out: dict[str, Any] = {
        "final_eval": compare(json.loads((before / "final_eval.json").read_text()),
                              json.loads((after / "final_eval.json").read_text()), tol),
    }

    def rows(run: Path) -> dict[str, list[float]]:
        with open(run / "progress.csv") as f:
            table = list(csv.DictReader(f))
        return {k: [float(r[k]) for r in table] for k in table[0] if not is_timing(k)} if table else {}

    out["progress"] = compare(rows(before), rows(after), tol)
    nets: dict[str, float] = {}
    for name in ("cost_net.pt", "feasibility_net.pt", "cost_critic.pt"):
        if (before / name).exists() and (after / name).exists():
            a, b = th.load(before / name, weights_only=True), th.load(after / name, weights_only=True)
            if a.keys() != b.keys() or any(a[k].shape != b[k].shape for k in a):
                nets[name] = float("inf")
            else:
                nets[name] = max((float((a[k].double() - b[k].double()).abs().max()) for k in a), default=0.0)
    out["tensors_max_abs_diff"] = nets
    out["unchanged"] = bool(out["final_eval"]["unchanged"] and out["progress"]["unchanged"]
                            and all(v <= tol for v in nets.values()))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("path", nargs="?", help="a result file, relative to the project root")
    ap.add_argument("--before", help="the git revision holding the earlier version")
    ap.add_argument("--runs", nargs=2, metavar=("BEFORE", "AFTER"), help="two run folders to compare instead")
    ap.add_argument("--name", help="with --runs: the result's name")
    ap.add_argument("--command", default="", help="with --runs: how the two runs were made (recorded)")
    ap.add_argument("--tol", type=float, default=1e-9)
    args = ap.parse_args()
    if args.runs:
        if not args.name:
            ap.error("--runs needs --name")
        res = {"runs": args.runs, "command": args.command, **compare_runs(Path(args.runs[0]), Path(args.runs[1]), args.tol)}
        print({k: res[k] for k in ("unchanged", "tensors_max_abs_diff")},
              {k: res[k]["max_abs_diff"] for k in ("final_eval", "progress")})
        print(write_result(f"regeneration/{args.name}.json", res))
        return
    if not (args.path and args.before):
        ap.error("give a result path and --before REV, or --runs BEFORE AFTER")
    old = subprocess.run(
        ["git", "show", f"{args.before}:{args.path}"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout
    before, after = json.loads(old), json.loads((ROOT / args.path).read_text())
    row = {
        "path": args.path,
        "before": {"revision": args.before, "provenance": before.get("provenance")},
        **compare(before, after, args.tol),
    }
    print({k: v for k, v in row.items() if k not in ("only_before", "only_after")})
    name = args.path.removeprefix("results/").replace("/", "__")
    print(write_result(f"regeneration/{name}", row))


if __name__ == "__main__":
    main()
