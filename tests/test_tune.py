"""`walker-ros tune`: a search file's checks, and four tiny trials under ASHA whose best
becomes a params file the trainer starts from."""

from __future__ import annotations

import csv

import pytest
import rclpy
import yaml

from walker_ros import cli
from walker_ros.learning.td3 import tune as tune_module
from walker_ros.learning.td3.tune import SearchError, read_search
from walker_ros.nodes.trainer import TrainerNode
from walker_ros.testing import next_domain_id

TINY = """
total_steps: 600
eval_interval: 200
eval_episodes: 1
samples: 4
grace_period: 200
space:
  actor_lr: {loguniform: [0.0003, 0.003]}
  batch_size: {choice: [16, 32]}
  hidden: [16, 16]
  layer_norm: false  # the trials as ASHA was first seen to stop them (below)
  learning_starts: 100
"""


@pytest.mark.parametrize(
    "text, message",
    [
        ("samples: 2\nspeed: 3\nspace: {actor_lr: 0.001}", "unknown setting 'speed'"),
        ("space: {critic_lr: 0.001}", "'critic_lr' is not tunable"),
        ("space: {actor_lr: {normal: [0, 1]}}", "expected one of ['loguniform'"),
        ("recipe: big\nspace: {actor_lr: 0.001}", "recipe 'big'"),
        ("samples: 2", "`space` must map trainer parameters"),
        ("space: [1, 2", "while parsing"),
    ],
)
def test_a_bad_search_file_is_one_error_line(tmp_path, capsys, text, message):
    path = tmp_path / "space.yaml"
    path.write_text(text)
    with pytest.raises(SearchError, match=message.replace("[", r"\[")):
        read_search(path)
    assert cli.main(["tune", "--space", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and message in err
    assert not (tmp_path / "out").exists()


def test_a_search_whose_trials_cannot_evaluate_is_refused_before_it_starts(tmp_path, capsys):
    path = tmp_path / "space.yaml"
    path.write_text("space: {actor_lr: 0.001}")
    args = ["tune", "--space", str(path), "--out", str(tmp_path / "out"), "--total-steps", "5000"]
    assert cli.main(args) == 2
    assert "need 0 < eval_interval <= grace_period <= total_steps" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_the_defaults_fill_what_the_file_leaves_out(tmp_path):
    path = tmp_path / "space.yaml"
    path.write_text("space: {fall_reward: {uniform: [-30, -5]}}")
    search = read_search(path)
    assert search.settings["recipe"] == "fast" and search.settings["samples"] == 8
    assert read_search("config/tune_td3.yaml").space["learning_starts"] == 10000


@pytest.mark.slow
def test_four_tiny_trials_under_asha_give_a_table_and_the_trainers_params(
    tmp_path, capsys, monkeypatch
):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.setattr(tune_module, "PROGRESS_EVERY_S", 0.0)  # a progress line every step
    space = tmp_path / "space.yaml"
    space.write_text(TINY)
    out = tmp_path / "out"
    assert cli.main(["tune", "--space", str(space), "--out", str(out), "--jobs", "1"]) == 0
    printed = capsys.readouterr()
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4
    for row in rows:  # each trial a trainer run in its own folder
        evals = (out / "trials" / row["trial"] / "evals.csv").read_text().splitlines()
        assert len(evals) - 1 == int(row["last_step"]) // 200
    # One trial at a time and seeded training: ASHA stops the same two at the first rung.
    assert sorted(r["status"] for r in rows) == ["completed"] * 2 + ["stopped by ASHA"] * 2
    # The best: of those that went furthest, the highest last evaluation.
    best = max(rows, key=lambda r: (int(r["last_step"]), float(r["eval_mean"])))
    assert best["status"] == "completed"
    table = [line for line in printed.out.splitlines() if ": eval " in line]
    assert len(table) == 4 and table[0].startswith(f"{best['trial']}: eval")
    # While it runs: the TensorBoard folder under --out, each trial as it ends, and progress.
    err = printed.err
    assert f"TensorBoard: tensorboard --logdir {out.resolve() / 'ray' / 'tune'}" in err
    assert "--logdir" not in printed.out  # Tune's header named its temporary folder
    assert list((out / "ray" / "tune").glob("*/events.out.tfevents.*"))
    ended = [line for line in err.splitlines() if line.startswith("tune: trial ")]
    assert sorted(line.split(", ")[1].split(":")[0] for line in ended) == sorted(
        r["status"] for r in rows
    )
    assert any(" trials ended, 1 running" in line for line in err.splitlines())

    params = yaml.safe_load((out / "best.yaml").read_text())["trainer"]["ros__parameters"]
    assert params["actor_lr"] == pytest.approx(float(best["param.actor_lr"]))
    context = rclpy.Context()
    args = ["walker-ros", "--ros-args", "--params-file", str(out / "best.yaml")]
    rclpy.init(args=args, context=context, domain_id=next_domain_id())
    try:
        node = TrainerNode(context=context)
        assert node.actor_lr == params["actor_lr"] and node.hidden == [16, 16]
        assert node.layer_norm is False
        assert node.batch_size == int(best["param.batch_size"])
        assert node.output == str(out.resolve() / "best_run")
        node.destroy_node()
    finally:
        context.try_shutdown()
