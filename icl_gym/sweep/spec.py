"""A sweep specification: tasks x variants x seeds x budgets, read from TOML and checked before any run starts.

::

    name = "five-task"
    tasks = ["ICL/HalfCheetahConstrained-v0", "ICL/AntConstrained-v0"]
    seeds = [0, 1, 2]
    budgets = [200000]          # total env steps per run (a whole number of each task's epochs)
    reference = "irl-plus"      # optional: probability of improvement of every variant over this one

    [overrides]                 # LearnerConfig fields for every run
    final_eval_episodes = 10

    # variants: a list (variants = ["irl-plus", "sac"]: presets or "sac") or one table per variant
    [variants.irl-plus]
    [variants.icl-stable-abs]   # a named variant: a preset plus overrides
    preset = "icl-stable"
    absorbing_cost = true
    [variants.irl-plus-mix50]   # ... and, optionally, its own demonstrations (a dataset path; default: the task's)
    preset = "irl-plus"
    demos = "icl_gym/demos/data/suboptimal/HalfCheetahConstrained-v0-mix50.npz"

    [task_overrides."ICL/AntConstrained-v0"]
    eval_episodes = 3

Precedence of a run's config: preset, the task's ``task_configs.toml``, ``[overrides]``, the task's
``[task_overrides]``, the named variant's overrides, then ``total_steps = budget`` and ``seed``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from icl_gym.atomic import read_toml
from icl_gym.learn.config import VARIANTS, ConfigError, LearnerConfig, make_config, merged_overrides

PLAIN_SAC = "sac"
"""The variant name of plain SAC on the true reward, run by the same harness (the constraint never switches on)."""

_KEYS = {"name", "tasks", "variants", "seeds", "budgets", "reference", "overrides", "task_overrides"}
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.+-]*$")


class SweepError(ValueError):
    """A malformed sweep specification, a result folder that does not match it, or failed runs."""


@dataclass(frozen=True)
class RunKey:
    """One run of a sweep."""

    task: str
    variant: str
    seed: int
    budget: int

    @property
    def run_id(self) -> str:
        """File-name-safe and unique within a sweep: ``PointNavConstrained-v0.irl-plus.s0.n40000``."""
        return f"{self.task.split('/')[-1]}.{self.variant}.s{self.seed}.n{self.budget}"


@dataclass(frozen=True)
class VariantSpec:
    name: str
    preset: str
    overrides: dict[str, Any] = field(default_factory=dict)
    demos: str | None = None
    """A dataset path the variant learns from instead of each task's shipped demonstrations."""


@dataclass(frozen=True)
class SweepSpec:
    """What to run. Build with :func:`load_spec` / :meth:`from_dict` (both validate every run's config)."""

    name: str
    tasks: tuple[str, ...]
    variants: tuple[VariantSpec, ...]
    seeds: tuple[int, ...]
    budgets: tuple[int, ...]
    reference: str | None = None
    overrides: dict[str, Any] = field(default_factory=dict)
    task_overrides: dict[str, dict[str, Any]] = field(default_factory=dict)

    def runs(self) -> list[RunKey]:
        """Every run, budgets outermost then tasks, variants, seeds (so a partial sweep has whole cells)."""
        return [
            RunKey(t, v.name, s, b)
            for b in self.budgets
            for t in self.tasks
            for v in self.variants
            for s in self.seeds
        ]

    def variant(self, name: str) -> VariantSpec:
        for v in self.variants:
            if v.name == name:
                return v
        raise SweepError(f"unknown variant {name!r}; the sweep has {[v.name for v in self.variants]}")

    def demos_source(self, key: RunKey) -> str:
        """What the run learns from: its variant's dataset, or the task's shipped demonstrations (the task id)."""
        return self.variant(key.variant).demos or key.task

    def config(self, key: RunKey) -> LearnerConfig:
        """The learner config of one run (see the module docstring for the precedence)."""
        v = self.variant(key.variant)
        extra = merged_overrides(
            self.overrides,
            self.task_overrides.get(key.task, {}),
            v.overrides,
            {"loop.total_steps": key.budget, "seed": key.seed, "variant": v.name},
        )
        if v.preset == PLAIN_SAC:
            return make_config(
                "irl+l2", key.task, overrides={**extra, "loop.warm_start": True, "loop.warm_start_epochs": 10**9}
            )
        return make_config(v.preset, key.task, overrides=extra)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "tasks": list(self.tasks),
            "variants": {
                v.name: {"preset": v.preset, **({"demos": v.demos} if v.demos else {}), **v.overrides}
                for v in self.variants
            },
            "seeds": list(self.seeds),
            "budgets": list(self.budgets),
            "reference": self.reference,
            "overrides": dict(self.overrides),
            "task_overrides": {k: dict(v) for k, v in self.task_overrides.items()},
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, where: str = "sweep spec") -> SweepSpec:
        unknown = sorted(set(data) - _KEYS)
        if unknown:
            raise SweepError(f"{where}: unknown keys {unknown}; expected some of {sorted(_KEYS)}")
        for req in ("name", "tasks", "variants", "seeds", "budgets"):
            if req not in data:
                raise SweepError(f"{where}: missing required key {req!r}")
        name = data["name"]
        if not isinstance(name, str) or not _NAME.match(name):
            raise SweepError(f"{where}: 'name' expected letters, digits and _ . + -, got {name!r}")
        tasks = _list_of(data["tasks"], str, "tasks", where)
        seeds = _list_of(data["seeds"], int, "seeds", where)
        budgets = _list_of(data["budgets"], int, "budgets", where)
        if any(b <= 0 for b in budgets):
            raise SweepError(f"{where}: 'budgets' expected positive env-step counts, got {budgets}")
        variants = _variants(data["variants"], where)
        overrides = _table(data.get("overrides", {}), "overrides", where)
        task_overrides = {
            t: _table(o, f"task_overrides.{t}", where)
            for t, o in _table(data.get("task_overrides", {}), "task_overrides", where).items()
        }
        stray = sorted(set(task_overrides) - set(tasks))
        if stray:
            raise SweepError(f"{where}: task_overrides for tasks not in 'tasks': {stray}")
        for label, table in [("overrides", overrides)] + [
            (f"task_overrides.{t}", o) for t, o in task_overrides.items()
        ] + [(f"variants.{v.name}", v.overrides) for v in variants]:
            try:
                names = set(merged_overrides(table))
            except ConfigError as exc:
                raise SweepError(f"{where}: {label}: {exc}") from None
            taken = sorted(names & {"loop.total_steps", "seed", "variant"})
            if taken:
                raise SweepError(f"{where}: {label}.{taken[0]}: set by the sweep (budgets, seeds, variant names)")
        reference = data.get("reference")
        if reference is not None and reference not in [v.name for v in variants]:
            raise SweepError(f"{where}: reference {reference!r} is not one of the variants {[v.name for v in variants]}")
        spec = cls(
            name=name,
            tasks=tuple(tasks),
            variants=tuple(variants),
            seeds=tuple(seeds),
            budgets=tuple(budgets),
            reference=reference,
            overrides=overrides,
            task_overrides=task_overrides,
        )
        _check_configs(spec, where)
        return spec


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a TOML sweep specification."""
    return SweepSpec.from_dict(read_toml(path, SweepError, "sweep spec"), where=str(path))


def _list_of(value: Any, kind: type, key: str, where: str) -> list[Any]:
    if (
        not isinstance(value, list)
        or not value
        or not all(isinstance(v, kind) and not isinstance(v, bool) for v in value)
    ):
        raise SweepError(f"{where}: {key!r} expected a non-empty list of {kind.__name__}, got {value!r}")
    if len(set(value)) != len(value):
        raise SweepError(f"{where}: {key!r} has duplicates: {value!r}")
    return list(value)


def _table(value: Any, key: str, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise SweepError(f"{where}: {key!r} expected a table, got {type(value).__name__} {value!r}")
    return dict(value)


def _variants(value: Any, where: str) -> list[VariantSpec]:
    known = sorted([*VARIANTS, PLAIN_SAC])
    if isinstance(value, list):
        names = _list_of(value, str, "variants", where)
        table: dict[str, Any] = {n: {} for n in names}
    else:
        table = _table(value, "variants", where)
        if not table:
            raise SweepError(f"{where}: 'variants' expected at least one variant")
    out = []
    for name, body in table.items():
        body = _table(body, f"variants.{name}", where)
        if not _NAME.match(name):
            raise SweepError(f"{where}: variant name expected letters, digits and _ . + -, got {name!r}")
        preset = body.pop("preset", name)
        if preset not in known:
            raise SweepError(f"{where}: variant {name!r}: preset {preset!r} unknown; expected one of {known}")
        demos = body.pop("demos", None)
        if demos is not None and not (isinstance(demos, str) and demos):
            raise SweepError(f"{where}: variant {name!r}: demos expected a dataset path, got {demos!r}")
        out.append(VariantSpec(name, preset, body, demos))
    return out


def _check_configs(spec: SweepSpec, where: str) -> None:
    """Make every (task, variant, budget) config now, so a bad field or budget stops the sweep before it runs."""
    from icl_gym.demos import DemoError, load_demos
    from icl_gym.tasks import task_definition

    for t in spec.tasks:
        task_definition(t)  # UnknownTaskError names the registered ids
    for v in spec.variants:
        if v.demos is None:
            continue
        for t in spec.tasks:
            try:
                load_demos(v.demos, task_id=t)
            except (DemoError, OSError) as exc:
                raise SweepError(f"{where}: variant {v.name!r}: demos {v.demos!r} for {t}: {exc}") from exc
    for key in {RunKey(t, v.name, spec.seeds[0], b) for t in spec.tasks for v in spec.variants for b in spec.budgets}:
        try:
            spec.config(key)
        except ConfigError as exc:
            raise SweepError(f"{where}: run {key.run_id}: {exc}") from exc
