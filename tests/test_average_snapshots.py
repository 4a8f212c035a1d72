"""tools/average_snapshots.py: a run's snapshots averaged into one policy file."""

import numpy as np
import pytest
import torch
from scripts import load_script

from walker_ros.deployment.policies import load_act
from walker_ros.learning.common.checkpoints import load_tensors, save_tensors
from walker_ros.learning.td3.td3 import TD3, TD3Config


@pytest.fixture
def average_snapshots():
    return load_script("tools/average_snapshots.py")


def snapshot(folder, name, seed, hidden=(8, 8)):
    agent = TD3(24, 4, TD3Config(hidden=hidden, buffer_size=1), seed)
    save_tensors(agent.policy_state(target=name.startswith("target")), folder / name)
    return load_tensors(folder / name)


def test_the_chosen_snapshots_are_averaged_weight_by_weight(average_snapshots, tmp_path, capsys):
    names = ["target_0000100.pt", "target_0000200.pt", "actor_0000200.pt", "target_0000300.pt"]
    states = {name: snapshot(tmp_path, name, seed) for seed, name in enumerate(names)}
    out = tmp_path / "averaged.pt"
    assert average_snapshots.main([str(tmp_path), "--from-step", "150", "--out", str(out)]) == 0
    averaged = load_tensors(out)
    for name, weight in averaged["actor"].items():
        pair = [states[f"target_0000{step}.pt"]["actor"][name] for step in (200, 300)]
        torch.testing.assert_close(weight, (pair[0] + pair[1]) / 2)
    assert averaged["obs_dim"] == 24 and averaged["format"] == "walker_ros.td3/1"
    assert load_act("td3", str(out))(np.zeros(24, np.float32)).shape == (4,)  # a policy file
    both = [str(tmp_path), "--kind", "both", "--to-step", "200", "--out", str(out)]
    assert average_snapshots.main(both) == 0
    assert "the mean of 3 actors (actor_0000200.pt, target_0000100.pt, target_0000200.pt)" in (
        capsys.readouterr().out
    )


def test_unusable_snapshots_are_one_error_line(average_snapshots, tmp_path, capsys):
    out = str(tmp_path / "averaged.pt")
    assert average_snapshots.main([str(tmp_path), "--out", out]) == 2  # none
    snapshot(tmp_path, "target_0000100.pt", 0)
    snapshot(tmp_path, "target_0000200.pt", 1, hidden=(16, 8))
    assert average_snapshots.main([str(tmp_path), "--out", out]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith("error: ") and "differs in shape" in err[-1]
    (tmp_path / "target_0000300.pt").write_bytes(b"not a torch file")
    assert average_snapshots.main([str(tmp_path), "--from-step", "300", "--out", out]) == 2
    assert "cannot read model file" in capsys.readouterr().err
