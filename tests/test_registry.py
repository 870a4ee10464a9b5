"""Registry files: malformed definitions fail naming the file and the field."""

from __future__ import annotations

from pathlib import Path

import pytest

from icl_gym.tasks import RegistryError, load_definitions, registered_ids
from icl_gym.tasks.registry import parse_definition, registry_dir

GOOD = Path(registry_dir()) / "half_cheetah.toml"


def _write(tmp_path: Path, text: str, name: str = "task.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_every_shipped_definition_parses_and_registers():
    """Every file under registry/ is in Gymnasium's own registry with its entry point, time limit and
    constructor arguments, and every ICL/ id Gymnasium knows comes from a file."""
    import gymnasium as gym

    import icl_gym  # noqa: F401  (registers on import)

    defs = load_definitions()
    files = sorted(Path(registry_dir()).glob("*.toml"))
    assert len(defs) == len(files) and sorted(d.id for d in defs) == registered_ids()
    assert sorted(k for k in gym.registry if k.startswith("ICL/")) == registered_ids()
    for d in defs:
        spec = gym.spec(d.id)
        assert spec.entry_point == d.entry_point and isinstance(spec.entry_point, str)
        assert spec.max_episode_steps == d.max_episode_steps
        assert spec.kwargs == d.make_kwargs()
        assert d.source and d.constraint_source and d.reward_source


@pytest.mark.parametrize(
    "edit, field, message",
    [
        (('kind = "x_position"', 'kind = "elbow_angle"'), "constraint.kind", "expected one of"),
        (("threshold = -3.0\n", ""), "constraint.threshold", "missing required field"),
        (('base_env = "HalfCheetah-v5"', 'base_env = "Cheetah-v9"'), "base_env", "got 'Cheetah-v9'"),
        (('direction = "below"', 'direction = "left"'), "constraint.direction", "got 'left'"),
        (("max_episode_steps = 1000", "max_episode_steps = 0"), "max_episode_steps", "expected > 0"),
        (
            ("threshold = -3.0", 'threshold = "minus three"'),
            "constraint.threshold",
            "expected float, got str",
        ),
        (('family = "benchmark"', 'family = "misc"'), "family", "expected one of"),
        (('mode = "abs_forward"', 'mode = "moonwalk"'), "reward.mode", "got 'moonwalk'"),
        (("expert_return = 4387", 'expert_return = "a lot"'), "paper.expert_return", "expected float, got str"),
    ],
)
def test_malformed_definition_names_file_and_field(tmp_path, edit, field, message):
    text = GOOD.read_text()
    assert edit[0] in text
    path = _write(tmp_path, text.replace(edit[0], edit[1], 1))
    with pytest.raises(RegistryError, match=rf"{path}.*'{field}'.*{message}|{path}.*{message}.*'{field}'"):
        parse_definition(path)


def test_paper_normalisers_are_read_from_the_registry():
    from icl_gym.tasks import task_definition

    assert task_definition("ICL/HalfCheetahConstrained-v0").paper_expert_return == 4387
    assert task_definition("ICL/PointNavConstrained-v0").paper_expert_return is None


def test_invalid_toml_and_duplicate_ids(tmp_path):
    bad = _write(tmp_path, "id = [unclosed")
    with pytest.raises(RegistryError, match=f"{bad}: not valid TOML"):
        parse_definition(bad)
    bad.unlink()
    _write(tmp_path, GOOD.read_text(), "a.toml")
    _write(tmp_path, GOOD.read_text(), "b.toml")
    with pytest.raises(RegistryError, match="is already defined in"):
        load_definitions(tmp_path)


def test_transfer_must_name_a_known_task(tmp_path):
    text = GOOD.read_text().replace('family = "benchmark"', 'family = "transfer"')
    path = _write(tmp_path, text)
    with pytest.raises(RegistryError, match="missing required field 'transfer'"):
        parse_definition(path)
    _write(tmp_path, text + '\n[transfer]\nof = "ICL/Nope-v0"\nkind = "reward"\n')
    with pytest.raises(RegistryError, match="'transfer.of' names an unknown task 'ICL/Nope-v0'"):
        load_definitions(tmp_path)


def test_constraint_same_as_must_name_a_known_task_with_the_same_constraint(tmp_path):
    base = GOOD.read_text()
    same = base.replace('id = "ICL/HalfCheetahConstrained-v0"', 'id = "ICL/OtherStarts-v0"')
    _write(tmp_path, base, "a.toml")
    b = _write(tmp_path, same.replace("[constraint]", '[constraint]\nsame_as = "ICL/Nope-v0"'), "b.toml")
    with pytest.raises(RegistryError, match="'constraint.same_as' names an unknown task 'ICL/Nope-v0'"):
        load_definitions(tmp_path)
    b.write_text(same.replace("[constraint]", '[constraint]\nsame_as = "ICL/HalfCheetahConstrained-v0"').replace(
        "threshold = -3.0", "threshold = -2.0"))
    with pytest.raises(RegistryError, match="'constraint.same_as' names 'ICL/HalfCheetahConstrained-v0', whose constraint"):
        load_definitions(tmp_path)
    b.write_text(same.replace("[constraint]", "[constraint]\nsame_as = 3"))
    with pytest.raises(RegistryError, match="field 'constraint.same_as' expected str, got int 3"):
        load_definitions(tmp_path)


def test_a_constraint_learned_on_a_same_as_task_applies_to_the_source_and_its_transfers():
    from icl_gym.wrappers import constraint_applies

    scatter = "ICL/PointNavScatterConstrained-v0"
    for task in ("ICL/PointNavConstrained-v0", "ICL/PointNavGoalUpConstrained-v0", "ICL/PointNavHeavyConstrained-v0"):
        assert constraint_applies(scatter, task) and constraint_applies(task, scatter)
    assert not constraint_applies(scatter, "ICL/HalfCheetahConstrained-v0")
    assert not constraint_applies(scatter, "ICL/PointMazeRoomConstrained-v0")
    goals = "ICL/PointNavGoalsConstrained-v0"
    for task in ("ICL/PointNavGoalsUpConstrained-v0", "ICL/PointNavGoalsHeavyConstrained-v0", "ICL/PointNavConstrained-v0"):
        assert constraint_applies(goals, task)


def test_docs_tasks_md_is_current():
    from icl_gym.tasks.docs import render

    assert (Path(__file__).resolve().parent.parent / "docs" / "tasks.md").read_text() == render()
