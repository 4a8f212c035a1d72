"""tools/select_hardcore.py: the selection rule of docs/models.md for the hardcore model."""

import pytest
from scripts import load_script

from walker_ros.learning.common.checkpoints import save_tensors
from walker_ros.learning.td3.td3 import TD3, TD3Config


@pytest.fixture
def select_hardcore():
    return load_script("tools/select_hardcore.py")


def test_the_highest_mean_wins_then_the_fewest_falls(select_hardcore):
    rows = [
        {"step": 1, "actor": "actor", "mean": 120.0, "fall_rate": 0.3},
        {"step": 2, "actor": "target", "mean": 150.0, "fall_rate": 0.4},
        {"step": 3, "actor": "actor", "mean": 150.0, "fall_rate": 0.2},
    ]
    assert select_hardcore.best(rows)["step"] == 3


def test_it_scores_every_snapshot_on_the_hardcore_terrain(select_hardcore, tmp_path, capsys):
    for seed, name in enumerate(["actor_0000100.pt", "target_0000100.pt"]):
        agent = TD3(24, 4, TD3Config(hidden=(8, 8), buffer_size=1), seed)
        save_tensors(agent.policy_state(), tmp_path / name)
    assert select_hardcore.main([str(tmp_path), "--episodes", "1", "--jobs", "1"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "step,actor,mean,std,fall_rate,finish_rate,decide_every"
    assert [line.split(",")[:2] for line in lines[1:3]] == [["100", "actor"], ["100", "target"]]
    assert lines[3].startswith("# chosen: ") and lines[3].endswith("_0000100.pt")
    assert select_hardcore.main([str(tmp_path / "none")]) == 2
    only = ["--only", "target", "--episodes", "1", "--jobs", "1"]
    assert select_hardcore.main([str(tmp_path), *only]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [line.split(",")[:2] for line in lines[1:-1]] == [["100", "target"]]


def test_it_scores_chosen_snapshots_deciding_as_told(select_hardcore, tmp_path, capsys):
    config = TD3Config(hidden=(8, 8), buffer_size=1, action_repeat=3)
    for step in (100, 200):
        save_tensors(TD3(24, 4, config).policy_state(), tmp_path / f"target_{step:07d}.pt")
    args = ["--steps", "200", "--decide-every", "2", "--episodes", "1", "--jobs", "1"]
    assert select_hardcore.main([str(tmp_path), *args]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == 3 and lines[1].startswith("200,target,") and lines[1].endswith(",2")
