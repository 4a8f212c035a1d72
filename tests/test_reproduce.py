"""`walker-ros reproduce` at toy size: every experiment runs, the table and curves appear."""

import json

import pytest

from walker_ros import cli


@pytest.mark.slow
def test_reproduce_prints_the_papers_tables_beside_ours(tmp_path, capsys):
    out = tmp_path / "repro"
    code = cli.main(
        [
            "reproduce",
            "--out",
            str(out),
            "--episodes",
            "4",
            "--eval-episodes",
            "1",
            "--td3-episodes",
            "1",
            "--future-episodes",
            "1",
        ]
    )
    assert code == 0
    text = capsys.readouterr().out
    for paper_mean in ("-102.92", "-97.99", "-79.12", "130.91"):
        assert paper_mean in text
    results = json.loads((out / "results.json").read_text())
    assert set(results) == {"random", "mc", "qlearning", "td3", "ga", "dqn", "lstm"}
    assert "Genetic algorithm (shipped ga.npz)" in text and "generations" in text
    assert "DQN (shipped dqn.pt)" in text
    assert "TD3 with an LSTM (shipped lstm.pt)" in text
    assert results["random"]["episodes"] == 4 and results["td3"]["episodes"] == 1
    assert results["qlearning"]["training"]["episodes"] == 4
    for png in ("mc.png", "qlearning.png"):
        assert (out / png).read_bytes()[:4] == b"\x89PNG"
    assert (out / "qlearning" / "model.npz").exists()
