"""Sweeps: tasks x variants x seeds x budgets, resumable, on a local process pool or a Ray cluster, one result
file per run, summarised with rliable and drawn (``icl-gym sweep SPEC``; docs/sweeps.md).

Needs the ``sweep`` extra for Ray and the ``stats`` extra for the summary (``pip install 'icl-gym[sweep,stats]'``).
"""

from icl_gym.sweep.runner import RESULT_SCHEMA, RESULT_SCHEMA_VERSION, comparable, read_results, run_sweep
from icl_gym.sweep.spec import PLAIN_SAC, RunKey, SweepError, SweepSpec, VariantSpec, load_spec

__all__ = [
    "PLAIN_SAC",
    "RESULT_SCHEMA",
    "RESULT_SCHEMA_VERSION",
    "RunKey",
    "SweepError",
    "SweepSpec",
    "VariantSpec",
    "comparable",
    "load_spec",
    "read_results",
    "run_sweep",
]
