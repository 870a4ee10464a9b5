"""Read the declarative task definitions under ``registry/`` and register each task with Gymnasium once.

A definition is one TOML file (see ``docs/registry.md``)::

    id = "ICL/HalfCheetahConstrained-v0"
    family = "benchmark"              # benchmark | velocity | transfer
    base_env = "HalfCheetah-v5"       # a key of icl_gym.tasks.catalog.BASE_ENVS
    max_episode_steps = 1000
    summary = "..."
    source = "..."                    # where the numbers come from
    [constraint]                      # kind, threshold, direction, source; optional same_as (an id whose
                                      # constraint this is: a learned one applies to both and their transfers)
    [reward]                          # mode, source
    [kwargs]                          # optional extra constructor arguments
    [transfer]                        # for family = "transfer": of (an id), kind (reward | dynamics | goal)
    [paper]                           # optional: expert_return (the paper's normaliser), source, and
                                      # irl_plus_feasible_return / irl_plus_violation_rate (its final IQMs)

Only pure Python runs here, so a malformed file is reported (naming the file and the field) before any
simulator is imported.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from icl_gym.atomic import read_toml
from icl_gym.tasks.catalog import BASE_ENVS, CONSTRAINT_DIRECTIONS
from icl_gym.tasks.constraint import ConstraintSpec

FAMILIES = ("benchmark", "velocity", "transfer")
TRANSFER_KINDS = ("reward", "dynamics", "goal", "layout")


class UnknownTaskError(KeyError, ValueError):
    """A task id that is not registered (the message lists the closest registered ids)."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""


class RegistryError(ValueError):
    """A registry file is malformed; the message names the file and the field."""


@dataclass(frozen=True)
class TaskDefinition:
    """One registered task, as read from its TOML file."""

    id: str
    family: str
    base_env: str
    max_episode_steps: int
    summary: str
    source: str
    constraint: ConstraintSpec
    constraint_source: str
    reward_mode: str
    reward_source: str
    kwargs: dict[str, Any] = field(default_factory=dict)
    transfer_of: str | None = None
    transfer_kind: str | None = None
    constraint_same_as: str | None = None
    """Another task whose constraint this task's is (``[constraint] same_as``; e.g. the same arena with other
    starts): a constraint learned on either applies to both and to their transfer tasks."""
    paper_expert_return: float | None = None
    paper_irl_plus: dict[str, float] | None = None
    """The paper's IRL-Plus final IQMs on this task (``feasible_return``, ``violation_rate``), for comparison."""
    path: str = ""

    @property
    def entry_point(self) -> str:
        return BASE_ENVS[self.base_env].entry_point

    def bare_base_kwargs(self) -> dict[str, Any]:
        """Keyword arguments of the bare upstream env with this task's observation layout and health settings
        (for side-by-side comparisons with the plain v5 env: same physics, no constraint, no reward change)."""
        kw: dict[str, Any] = {
            k: v for k, v in self.kwargs.items() if k in ("terminate_when_unhealthy", "healthy_z_range")
        }
        if self.base_env != "InvertedPendulum-v5":
            kw["exclude_current_positions_from_observation"] = False
        if self.base_env == "Ant-v5":
            kw["include_cfrc_ext_in_observation"] = False
        return kw

    def make_kwargs(self) -> dict[str, Any]:
        """The constructor keyword arguments the registration passes to the env class."""
        return {
            "constraint_kind": self.constraint.kind,
            "constraint_threshold": self.constraint.threshold,
            "constraint_direction": self.constraint.direction,
            "reward_mode": self.reward_mode,
            **self.kwargs,
            # lets the env refuse a changed constraint_kind that silently kept this kind's threshold
            "registered_constraint": (self.constraint.kind, self.constraint.threshold, self.constraint.direction),
        }


def registry_dir() -> Path:
    """The folder of task definitions: inside the installed wheel, else the repository's ``registry/``."""
    here = Path(__file__).resolve().parent.parent
    for candidate in (here / "_registry", here.parent / "registry"):
        if candidate.is_dir():
            return candidate
    raise RegistryError(
        f"no task registry found: expected {here / '_registry'} or {here.parent / 'registry'}"
    )


def _field(
    table: dict[str, Any], name: str, kind: type | tuple[type, ...], path: Path, prefix: str = ""
) -> Any:
    full = f"{prefix}{name}"
    if name not in table:
        raise RegistryError(f"{path}: missing required field '{full}'")
    value = table[name]
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        expected = kind.__name__ if isinstance(kind, type) else "/".join(k.__name__ for k in kind)
        raise RegistryError(
            f"{path}: field '{full}' expected {expected}, got {type(value).__name__} {value!r}"
        )
    return value


def _choice(value: str, options: tuple[str, ...] | list[str], path: Path, full: str) -> str:
    if value not in options:
        raise RegistryError(f"{path}: field '{full}' expected one of {list(options)}, got {value!r}")
    return value


def parse_definition(path: Path) -> TaskDefinition:
    """Parse and validate one registry file."""
    data = read_toml(path, RegistryError, "registry file")
    task_id = _field(data, "id", str, path)
    family = _choice(_field(data, "family", str, path), FAMILIES, path, "family")
    base_env = _choice(_field(data, "base_env", str, path), list(BASE_ENVS), path, "base_env")
    caps = BASE_ENVS[base_env]
    steps = _field(data, "max_episode_steps", int, path)
    if steps <= 0:
        raise RegistryError(f"{path}: field 'max_episode_steps' expected > 0, got {steps}")
    con = _field(data, "constraint", dict, path)
    kind = _choice(
        _field(con, "kind", str, path, "constraint."), caps.constraint_kinds, path, "constraint.kind"
    )
    threshold = _field(con, "threshold", float, path, "constraint.")
    direction = _choice(
        _field(con, "direction", str, path, "constraint."),
        CONSTRAINT_DIRECTIONS,
        path,
        "constraint.direction",
    )
    same_as = _field(con, "same_as", str, path, "constraint.") if "same_as" in con else None
    rew = _field(data, "reward", dict, path)
    mode = _choice(_field(rew, "mode", str, path, "reward."), caps.reward_modes, path, "reward.mode")
    transfer_of = transfer_kind = None
    if family == "transfer":
        tr = _field(data, "transfer", dict, path)
        transfer_of = _field(tr, "of", str, path, "transfer.")
        transfer_kind = _choice(
            _field(tr, "kind", str, path, "transfer."), TRANSFER_KINDS, path, "transfer.kind"
        )
    paper_return = irl_plus = None
    if "paper" in data:
        paper = _field(data, "paper", dict, path)
        paper_return = _field(paper, "expert_return", float, path, "paper.")
        _field(paper, "source", str, path, "paper.")
        if "irl_plus_feasible_return" in paper or "irl_plus_violation_rate" in paper:
            irl_plus = {
                k: _field(paper, f"irl_plus_{k}", float, path, "paper.")
                for k in ("feasible_return", "violation_rate")
            }
    return TaskDefinition(
        id=task_id,
        family=family,
        base_env=base_env,
        max_episode_steps=steps,
        summary=_field(data, "summary", str, path),
        source=_field(data, "source", str, path),
        constraint=ConstraintSpec(kind, threshold, direction),
        constraint_source=_field(con, "source", str, path, "constraint."),
        reward_mode=mode,
        reward_source=_field(rew, "source", str, path, "reward."),
        kwargs=dict(data.get("kwargs", {})),
        transfer_of=transfer_of,
        transfer_kind=transfer_kind,
        constraint_same_as=same_as,
        paper_expert_return=paper_return,
        paper_irl_plus=irl_plus,
        path=str(path),
    )


def load_definitions(folder: Path | None = None) -> list[TaskDefinition]:
    """Every definition in ``folder`` (default: :func:`registry_dir`), sorted by id; ids must be unique."""
    folder = Path(folder) if folder is not None else registry_dir()
    defs = [parse_definition(p) for p in sorted(folder.glob("*.toml"))]
    seen: dict[str, str] = {}
    for d in defs:
        if d.id in seen:
            raise RegistryError(f"{d.path}: field 'id' {d.id!r} is already defined in {seen[d.id]}")
        seen[d.id] = d.path
    known = set(seen)
    by_id = {d.id: d for d in defs}
    for d in defs:
        if d.transfer_of is not None and d.transfer_of not in known:
            raise RegistryError(f"{d.path}: field 'transfer.of' names an unknown task {d.transfer_of!r}")
        if d.constraint_same_as is not None:
            other = by_id.get(d.constraint_same_as)
            if other is None:
                raise RegistryError(f"{d.path}: field 'constraint.same_as' names an unknown task {d.constraint_same_as!r}")
            if other.constraint != d.constraint:
                raise RegistryError(
                    f"{d.path}: field 'constraint.same_as' names {other.id!r}, whose constraint {other.constraint} "
                    f"differs from this one's {d.constraint}"
                )
    return sorted(defs, key=lambda d: d.id)


_DEFINITIONS: dict[str, TaskDefinition] = {}


def register_all(folder: Path | None = None) -> list[str]:
    """Register every task once (idempotent: ids already in Gymnasium's registry are skipped)."""
    import gymnasium as gym

    ids = []
    for d in load_definitions(folder):
        _DEFINITIONS[d.id] = d
        if d.id not in gym.registry:
            gym.register(
                id=d.id,
                entry_point=d.entry_point,
                max_episode_steps=d.max_episode_steps,
                kwargs=d.make_kwargs(),
            )
        ids.append(d.id)
    return ids


def canonical_task_id(task_id: str) -> str:
    """The registered id without Gymnasium's ``module:`` prefix (``icl_gym:ICL/AntConstrained-v0`` ->
    ``ICL/AntConstrained-v0``): the one form ids are stored and compared in.

    >>> canonical_task_id("icl_gym:ICL/AntConstrained-v0")
    'ICL/AntConstrained-v0'
    """
    return task_id.split(":")[-1]


def task_definition(task_id: str) -> TaskDefinition:
    """The definition of a registered task; accepts the ``icl_gym:`` module prefix."""
    key = canonical_task_id(task_id)
    if not _DEFINITIONS:
        register_all()
    if key not in _DEFINITIONS:
        import difflib

        close = difflib.get_close_matches(key, list(_DEFINITIONS), n=3, cutoff=0.5)
        hint = f"did you mean {close}?" if close else f"registered: {sorted(_DEFINITIONS)}"
        raise UnknownTaskError(f"unknown task id {task_id!r}; {hint} (`icl-gym tasks` lists them all)")
    return _DEFINITIONS[key]


def registered_ids(family: str | None = None) -> list[str]:
    if not _DEFINITIONS:
        register_all()
    return sorted(k for k, d in _DEFINITIONS.items() if family is None or d.family == family)
