"""The main job end to end on a tiny budget: learn -> export -> apply -> table + plot."""

import json

from icl_gym.cli import main


def test_quickstart_tiny(tmp_path, capsys):
    out = tmp_path / "qs"
    assert main(["quickstart", "--out", str(out), "--learn-steps", "2000", "--transfer-steps", "300"]) == 0
    text = capsys.readouterr().out
    modes = ["none", "filter", "oracle_filter", "penalty", "true"]
    for mode in modes:
        assert mode in text
    assert "filter row:" in text
    result = json.loads((out / "transfer.json").read_text())
    assert [r["mode"] for r in result["transfer"]] == modes
    assert isinstance(result["filter_safe"], bool) and result["learn"]["recovery"]["n_counterfactual_states_rolled"] > 0
    assert (out / "constraint.onnx").stat().st_size > 0 and (out / "cost_map.png").stat().st_size > 10_000
