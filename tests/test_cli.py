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
