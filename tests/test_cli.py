"""`walker-ros <exe>` runs the same executables without a ROS install."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from walker_ros import cli
from walker_ros.testing import next_domain_id

WALKER_ROS = Path(sys.executable).with_name("walker-ros")


def test_unknown_verb_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli.main(["fly"])
    assert exit_info.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


def test_every_executable_prints_its_usage_for_help_and_starts_nothing(tmp_path, capsys):
    from walker_ros.executables import EXECUTABLES
    from walker_ros.nodes import entry

    for name in EXECUTABLES:
        for args in ([name, "--help"], [name, "-h", "--ros-args", "-p", "seed:=1"]):
            assert entry.start(name, args) == 0
            text = capsys.readouterr().out
            assert text.startswith(f"usage: ros2 run walker_ros {name} ")
            assert f"`ros2 param describe /{name} NAME`" in " ".join(text.split()), text
    assert not entry.help_asked(["--ros-args", "-r", "__node:=x", "-h"])  # a ROS argument
    assert entry.help_asked(["--ros-args", "-r", "__node:=x", "--", "--help"])
    # As a process, the recorder's --help writes no bag (it used to start recording).
    for argv in (
        [str(WALKER_ROS), "recorder", "--help"],
        [str(WALKER_ROS.with_name("recorder")), "-h"],
    ):
        out = subprocess.run(argv, capture_output=True, text=True, timeout=60, cwd=tmp_path)
        assert out.returncode == 0 and out.stdout.startswith("usage: "), out.stderr
    assert not list(tmp_path.iterdir())


def test_ros_arguments_pass_through_and_bad_parameters_end_in_one_line():
    out = subprocess.run(
        [str(WALKER_ROS), "sim", "--ros-args", "-p", "mode:=fast", "-r", "__ns:=/w1"],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "ROS_DOMAIN_ID": str(next_domain_id())},
    )
    assert out.returncode == 2
    assert out.stderr.strip().splitlines()[-1].startswith("error: parameter mode must be")
    assert "Traceback" not in out.stderr
