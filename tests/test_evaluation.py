"""`walker-ros evaluate`: the in-process env and the real nodes give the same returns."""

import json

import numpy as np
import pytest

from walker_ros import cli
from walker_ros.deployment.policies import load_act
from walker_ros.evaluation.evaluate import evaluate, evaluate_through_ros
from walker_ros.evaluation.results import Evaluation
from walker_ros.testing import next_domain_id


@pytest.fixture
def own_domain(monkeypatch):
    monkeypatch.setenv("ROS_DOMAIN_ID", str(next_domain_id()))


def leaning(obs):
    """Deterministic and driven by the observation: falls within a few dozen steps."""
    return np.clip(np.array([obs[0], -obs[4], obs[1], obs[9]]) * 8.0, -1.0, 1.0)


@pytest.mark.parametrize(
    "make_act, episodes",
    [
        (lambda: load_act("random", seed=8), 3),
        (lambda: leaning, 4),  # each step's action depends on that very observation
        (lambda: load_act("td3"), 1),
        (lambda: load_act("lstm"), 1),
        (lambda: load_act("dqn"), 1),
        (lambda: load_act("ga"), 1),
    ],
)
@pytest.mark.slow
def test_through_ros_gives_the_same_returns(own_domain, make_act, episodes):
    local = evaluate(make_act(), episodes, seed=8)
    through_ros = evaluate_through_ros(make_act(), episodes, seed=8)
    assert through_ros.returns == local.returns
    assert through_ros.outcomes == local.outcomes
    assert through_ros.steps == local.steps


def test_seeding_follows_the_gymnasium_rule():
    act = load_act("random", seed=0)
    first = evaluate(act, 2, seed=3)
    again = evaluate(load_act("random", seed=0), 2, seed=3)
    assert first.returns == again.returns
    assert evaluate(load_act("random", seed=0), 2, seed=4).returns != first.returns


def test_summary_rates():
    result = Evaluation()
    for r, outcome in ((-100.0, "fell"), (300.0, "finished"), (-10.0, "time_limit"), (0, "fell")):
        result.add(r, outcome, 10)
    summary = result.summary()
    assert summary["fall_rate"] == 0.5 and summary["finish_rate"] == 0.25
    assert summary["mean"] == pytest.approx(np.mean([-100, 300, -10, 0]))
    assert summary["min"] == -100.0 and summary["max"] == 300.0 and summary["episodes"] == 4


def test_json_output(capsys):
    assert cli.main(["evaluate", "--policy", "random", "--episodes", "2", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    keys = {"mean", "std", "min", "max", "fall_rate", "finish_rate", "episodes", "returns"}
    assert set(out) == keys | {"falls_at"}
    assert out["episodes"] == 2 and len(out["returns"]) == 2
    assert out["falls_at"] == {}  # no obstacles on the normal terrain


@pytest.mark.parametrize("policy, name", [("td3", "td3.pt"), ("ga", "ga.npz")])
@pytest.mark.parametrize("content", [None, b"", b"not a model file", b"PK\x03\x04garbage"])
def test_bad_model_file_is_one_line_and_exit_2(tmp_path, capsys, content, policy, name):
    model = tmp_path / name
    if content is not None:
        model.write_bytes(content)
    code = cli.main(["evaluate", "--policy", policy, "--model", str(model), "--episodes", "1"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2
    assert err[-1].startswith("error: ") and str(model) in err[-1]


def first_episode(model: str, fell: bool) -> tuple[int, Evaluation]:
    """The first seed from 11 whose one hardcore episode falls at an obstacle (or crosses
    without a fall) on this machine."""
    for seed in range(11, 61):
        result = evaluate(load_act("td3", model), 1, seed=seed, hardcore=True)
        if (result.outcomes == ["fell"]) == fell == bool(result.fell_at[0]):
            return seed, result
    pytest.fail(f"no episode of seeds 11..60 with fell={fell} for the {model} model")


@pytest.mark.slow
def test_the_hardcore_sim_through_ros_gives_the_in_process_crossing_and_fall(own_domain):
    """Stumps, pits and stairs in lockstep: the sim node with hardcore:=true and the policy
    node give the in-process returns exactly, and the same obstacle for a fall. The episodes
    are found on this machine: the hardcore model crosses about 95% of them, the robust model
    (normal terrain) falls in nearly all."""
    for model, fell in (("hardcore", False), ("robust", True)):
        seed, local = first_episode(model, fell)
        through_ros = evaluate_through_ros(load_act("td3", model), 1, seed=seed, hardcore=True)
        assert through_ros.returns == local.returns
        assert through_ros.outcomes == local.outcomes and through_ros.steps == local.steps
        assert through_ros.fell_at == local.fell_at
