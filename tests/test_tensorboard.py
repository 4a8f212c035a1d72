"""TensorBoard scalars from the trainer, read back with TensorBoard's own reader, and the
progress bar that stays one line under the node's log lines on a terminal."""

import csv
import fcntl
import os
import pty
import re
import struct
import subprocess
import sys
import termios
from pathlib import Path

import pytest
from processes import WALKER_ROS
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
from tiny_runs import TINY, tiny_params

from walker_ros.learning.common.logs import CsvLog
from walker_ros.nodes.trainer import TrainerNode
from walker_ros.testing import next_domain_id

# Per learner: each log, its x axis, and the curves it must hold.
TD3_CURVES = {
    "episodes": ("step", ("return", "length", "steps_per_s", "critic_loss", "actor_loss")),
    "evals": ("step", ("mean", "std", "fall_rate")),
}
CURVES = {
    "td3": TD3_CURVES,
    "lstm": TD3_CURVES,
    "dqn": {
        "episodes": ("step", ("return", "length", "steps_per_s", "loss")),
        "evals": ("step", ("mean", "std", "fall_rate")),
    },
    "ga": {
        "generations": (
            "env_steps",
            ("best", "mean", "median", "worst", "shipped_fitness", "steps_per_s"),
        ),
        "evals": ("env_steps", ("mean", "std", "fall_rate")),  # the shipped candidate's
    },
    "qlearning": {"episodes": ("step", ("return", "length", "steps_per_s"))},
    "mc": {"episodes": ("step", ("return", "length", "steps_per_s"))},
}


def train(ros, algorithm: str, out, **extra):
    node = ros.add(TrainerNode, parameter_overrides=tiny_params(algorithm, out, **extra))
    node.train(lambda: False)
    return node


def scalars(folder) -> dict[str, list[tuple[int, float]]]:
    """Every scalar curve in a folder's event files, as (step, value) pairs, by tag."""
    events = EventAccumulator(str(folder), size_guidance={"scalars": 0})
    events.Reload()
    return {
        tag: [(e.step, e.value) for e in events.Scalars(tag)] for tag in events.Tags()["scalars"]
    }


def csv_rows(path) -> list[dict]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
@pytest.mark.parametrize("algorithm", list(TINY))
def test_every_learner_writes_its_logs_as_tensorboard_scalars(ros, tmp_path, capfd, algorithm):
    out = tmp_path / "run"
    train(ros, algorithm, out, tensorboard=True)
    assert f"TensorBoard: tensorboard --logdir {out / 'tensorboard'}" in capfd.readouterr().err
    curves = scalars(out / "tensorboard")
    for log, (x, fields) in CURVES[algorithm].items():
        rows = csv_rows(out / f"{log}.csv")
        assert rows, log
        for field in fields:
            tag = f"{log}/{field}"
            assert tag in curves, f"{tag} not among {sorted(curves)}"
            # Losses: none before the first update (an empty or nan cell, no point).
            logged = [(int(r[x]), float(r[field])) for r in rows if r[field] not in ("", "nan")]
            assert [s for s, _ in curves[tag]] == [s for s, _ in logged], tag
            assert [v for _, v in curves[tag]] == pytest.approx([v for _, v in logged]), tag


def test_tensorboard_log_names_a_folder_of_runs_as_sb3s(ros, tmp_path):
    out = tmp_path / "runs" / "q_seed3"
    train(ros, "qlearning", out, tensorboard_log=str(tmp_path / "board"))
    assert not (out / "tensorboard").exists()
    returns = scalars(tmp_path / "board" / "q_seed3")["episodes/return"]
    assert [v for _, v in returns] == pytest.approx(
        [float(r["return"]) for r in csv_rows(out / "episodes.csv")]
    )


def test_the_docs_picture_draws_a_runs_scalars(ros, tmp_path):
    train(ros, "qlearning", tmp_path / "run", tensorboard=True)
    script = Path(__file__).parents[1] / "docs" / "make_tensorboard_picture.py"
    out = tmp_path / "board.png"
    args = [sys.executable, str(script), str(tmp_path / "run" / "tensorboard"), "--out", str(out)]
    subprocess.run(args, check=True, capture_output=True)
    assert out.read_bytes().startswith(b"\x89PNG")


def test_no_scalars_unless_asked(ros, tmp_path):
    train(ros, "qlearning", tmp_path / "run")
    assert not (tmp_path / "run" / "tensorboard").exists()


def test_a_resumed_run_carries_on_its_curves(ros, tmp_path):
    out = tmp_path / "run"
    train(ros, "mc", out, tensorboard=True)
    train(ros, "mc", out, tensorboard=True, episodes=5)  # resumes: episodes 3 and 4
    steps = [s for s, _ in scalars(out / "tensorboard")["episodes/length"]]
    assert steps == [int(r["step"]) for r in csv_rows(out / "episodes.csv")]
    assert len(steps) == 5 and steps == sorted(steps)


def test_a_log_an_older_run_began_keeps_its_columns(tmp_path):
    path = tmp_path / "evals.csv"
    path.write_text("step,episode,mean,std,min,max,wall_s\n100,1,-90.0,0.0,-90.0,-90.0,3.0\n")
    log = CsvLog(path, ("step", "episode", "mean", "std", "min", "max", "fall_rate", "wall_s"))
    log.write(
        {
            "step": 200,
            "episode": 2,
            "mean": -80.0,
            "std": 0.0,
            "min": -80.0,
            "max": -80.0,
            "fall_rate": 1.0,
            "wall_s": 6.0,
        }
    )
    log.close()
    rows = csv_rows(path)
    assert list(rows[1]) == ["step", "episode", "mean", "std", "min", "max", "wall_s"]
    assert rows[1]["wall_s"] == "6.0"


def visible_lines(raw: bytes) -> list[str]:
    """What a terminal shows for `raw`: escape sequences dropped, a carriage return moving the
    cursor to the line's start, later characters overwriting earlier ones."""
    text = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", raw.decode(errors="replace"))
    lines = []
    for line in text.replace("\r\n", "\n").split("\n"):
        shown: list[str] = []
        cursor = 0
        for char in line:
            if char == "\r":
                cursor = 0
                continue
            if cursor < len(shown):
                shown[cursor] = char
            else:
                shown.append(char)
            cursor += 1
        lines.append("".join(shown).rstrip())
    return [line for line in lines if line]


@pytest.mark.slow
def test_on_a_terminal_the_progress_bar_stays_one_line_under_the_log_lines(tmp_path):
    settings = TINY["ga"] | {"ga.generations": 4, "output": tmp_path / "ga", "algorithm": "ga"}
    params = [x for k, v in settings.items() for x in ("-p", f"{k}:={v}")]
    leader, follower = pty.openpty()
    fcntl.ioctl(follower, termios.TIOCSWINSZ, struct.pack("HHHH", 30, 120, 0, 0))
    env = os.environ | {"ROS_DOMAIN_ID": str(next_domain_id()), "RCUTILS_COLORIZED_OUTPUT": "1"}
    process = subprocess.Popen(
        [str(WALKER_ROS), "trainer", "--ros-args", *params],
        stdin=follower,
        stdout=follower,
        stderr=follower,
        env=env,
    )
    os.close(follower)
    raw = b""
    while True:
        try:
            chunk = os.read(leader, 65536)
        except OSError:  # the child closed the terminal
            break
        if not chunk:
            break
        raw += chunk
    assert process.wait(timeout=120) == 0, raw.decode(errors="replace")
    lines = visible_lines(raw)
    logs = [line for line in lines if "[trainer]" in line]
    bars = [line for line in lines if "gen/s" in line or "s/gen" in line]
    assert any("eval mean" in line for line in logs), lines  # lines logged while the bar ran
    assert all(line.startswith("[INFO]") for line in logs), lines  # none after a bar's text
    assert len(bars) == 1 and "4/4" in bars[0], lines  # the bar's last state, once, at the end
    assert lines.index(bars[0]) > max(lines.index(line) for line in logs if "eval" in line)
