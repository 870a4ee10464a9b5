"""The main job end to end on a tiny budget: learn -> export -> apply -> table + plot."""

import json

from icl_gym.cli import main


def test_quickstart_tiny(tmp_path, capsys):
    out = tmp_path / "qs"
    assert main(["quickstart", "--out", str(out), "--learn-steps", "2000", "--transfer-steps", "300"]) == 0
    text = capsys.readouterr().out
    for mode in ("none", "penalty", "filter", "true"):
        assert mode in text
    result = json.loads((out / "transfer.json").read_text())
    assert [r["mode"] for r in result["transfer"]] == ["none", "penalty", "filter", "true"]
    assert (out / "constraint.onnx").stat().st_size > 0 and (out / "cost_map.png").stat().st_size > 10_000
