import json

from icl_gym.cli import main
from icl_gym.tasks import registered_ids


def test_tasks_table_lists_every_task(capsys):
    assert main(["tasks"]) == 0
    out = capsys.readouterr().out
    for task_id in registered_ids():
        assert task_id in out


def test_tasks_rollout_writes_json(tmp_path, capsys):
    path = tmp_path / "t.json"
    assert main(["tasks", "--family", "transfer", "--rollout", "1", "--json", str(path)]) == 0
    rows = json.loads(path.read_text())
    assert {r["id"] for r in rows} == set(registered_ids("transfer"))
    assert all(0.0 <= r["random_violation"] <= 1.0 for r in rows if "unavailable" not in r)
