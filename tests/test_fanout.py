"""The fan-out (walker_ros.evaluation.fanout): pieces run in process or as Ray tasks, and the
results equal the serial run's for the same seeds."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import textwrap

import pytest
from scripts import load_script

from walker_ros import cli
from walker_ros.deployment.policies import load_act
from walker_ros.evaluation import fanout
from walker_ros.evaluation.evaluate import evaluate, evaluate_in_pieces, split_reason
from walker_ros.evaluation.robustness import SUITE, run_suite
from walker_ros.learning.common.checkpoints import save_tensors
from walker_ros.learning.td3.td3 import TD3, TD3Config
from walker_ros.robot.perturbations import Conditions


def double(x: int) -> int:
    if x < 0:
        raise ValueError(f"negative: {x}")
    return 2 * x


def test_in_process_the_results_keep_the_pieces_order():
    seen = []
    results = fanout.Fanout().map(double, [(3,), (1,), (2,)], lambda i, r: seen.append((i, r)))
    assert results == [6, 2, 4]
    assert seen == [(0, 6), (1, 2), (2, 4)]


def test_in_process_a_failure_names_its_piece():
    with pytest.raises(fanout.TaskFailed, match="piece 1 failed: ValueError: negative: -1"):
        fanout.Fanout().map(double, [(1,), (-1,)])


def test_one_job_without_an_address_needs_no_ray(monkeypatch):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert not fanout.Fanout(1).uses_ray
    assert fanout.Fanout(2).uses_ray
    monkeypatch.setenv("RAY_ADDRESS", "10.0.0.1:6379")
    assert fanout.Fanout(1).address == "10.0.0.1:6379"


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def test_no_ray_head_at_the_address_is_one_line_naming_it_and_what_to_check(capsys):
    address = f"127.0.0.1:{free_port()}"
    args = ["evaluate", "--policy", "td3", "--model", "nominal", "--episodes", "4"]
    assert cli.main([*args, "--address", address]) == 1
    err = capsys.readouterr().err
    (line,) = [line for line in err.splitlines() if line.startswith("error:")]
    assert f"no Ray head answers at {address}" in line and "RAY_AUTH_MODE=token" in line
    assert "interface address" in line and "Traceback" not in err
    with pytest.raises(fanout.ClusterUnreachable, match="HOST:PORT"):
        fanout.reach_head("head-without-port")


def test_what_cannot_split_into_pieces_says_why():
    nominal = Conditions()
    assert split_reason("td3", load_act("td3", "nominal"), nominal) is None
    assert "command history" in split_reason("td3", load_act("td3", "robust"), nominal)
    assert "RNG" in split_reason("random", load_act("random"), nominal)
    noisy = Conditions.parse({"effort_noise": 4.0})
    assert "draws at steps" in split_reason("td3", load_act("td3", "nominal"), noisy)
    assert not Conditions.parse({"command_delay": 1, "motor_strength": 0.8}).draws_at_steps


def test_a_piece_replays_the_resets_before_it():
    """Episodes 3 and 4 alone, from the resets before them, are the serial run's 3 and 4."""
    act = load_act("td3", "nominal")
    serial = evaluate(act, 5, seed=7, hardcore=True)
    piece = evaluate(act, 2, seed=7, hardcore=True, first=3)
    assert piece.returns == serial.returns[3:]
    assert piece.outcomes == serial.outcomes[3:]


@pytest.fixture(scope="module")
def local_ray():
    """One local Ray for the module (a Fanout started inside it uses it as it is)."""
    mp = pytest.MonkeyPatch()
    mp.delenv("RAY_ADDRESS", raising=False)
    fan = fanout.Fanout(2)
    with fan:
        yield fan
    mp.undo()


@pytest.mark.slow
def test_a_local_ray_stays_on_loopback_though_ray_was_imported_first(monkeypatch):
    import ray
    from ray._private import ray_constants

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    monkeypatch.delenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", raising=False)
    monkeypatch.setattr(ray_constants, "ENABLE_RAY_CLUSTER", True)  # as Linux imports it
    with fanout.Fanout(2) as fan:
        assert ray.util.get_node_ip_address() == "127.0.0.1"
        assert fan.map(fanout.this_node, [()]) == ["127.0.0.1"]
    assert ray_constants.ENABLE_RAY_CLUSTER is True  # the process as it was
    assert "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER" not in os.environ


STOP_AFTER_RAY = textwrap.dedent(
    """
    import signal
    from walker_ros.evaluation import fanout

    caught = []
    signal.signal(signal.SIGTERM, lambda signum, frame: caught.append(signum))
    with fanout.Fanout(2) as fan:
        fan.map(fanout.this_node, [()])
    signal.raise_signal(signal.SIGTERM)
    print("caught", caught)
    """
)


@pytest.mark.slow
def test_a_sigterm_after_the_local_ray_shut_down_reaches_the_process_handler():
    """As a stop's second signal does when it lands in or after ray.shutdown()."""
    env = {k: v for k, v in os.environ.items() if k != "RAY_ADDRESS"}
    run = subprocess.run(
        [sys.executable, "-c", STOP_AFTER_RAY], capture_output=True, text=True, timeout=300, env=env
    )
    assert run.returncode == 0, f"exit {run.returncode}\n{run.stdout}{run.stderr}"
    assert f"caught [{int(signal.SIGTERM)}]" in run.stdout, run.stdout + run.stderr


@pytest.mark.slow
def test_ray_pieces_run_on_loopback_and_fail_in_one_line(local_ray):
    assert local_ray.map(fanout.this_node, [(), ()]) == ["127.0.0.1", "127.0.0.1"]
    with pytest.raises(fanout.TaskFailed) as failed:
        local_ray.map(double, [(1,), (-2,)], names=["one", "minus two"])
    message = str(failed.value)
    assert message == "minus two failed on Ray node 127.0.0.1: ValueError: negative: -2"


@pytest.mark.slow
def test_episodes_in_ray_pieces_equal_the_serial_run(local_ray):
    act = load_act("td3", "nominal")
    serial = evaluate(act, 13, seed=11, hardcore=True)
    counted = []
    pieces = evaluate_in_pieces(
        local_ray, "td3", "nominal", 13, 11, True, Conditions(), lambda p: counted.append(p)
    )
    assert pieces.returns == serial.returns
    assert pieces.outcomes == serial.outcomes and pieces.steps == serial.steps
    assert sorted(len(p.returns) for p in counted) == [3, 10]


@pytest.mark.slow
def test_robustness_rows_on_ray_equal_the_serial_run_and_name_their_node(local_ray):
    rows = (SUITE[0], SUITE[2], SUITE[13], SUITE[17])  # nominal, noise, pushes, drops
    serial = run_suite("td3", "robust", 1, 5, rows=rows)
    progress = []
    on_ray = run_suite("td3", "robust", 1, 5, local_ray, progress.append, rows)
    assert {r.pop("node") for r in on_ray} == {"127.0.0.1"}
    assert on_ray == [{k: v for k, v in r.items() if k != "node"} for r in serial]
    assert sorted(r["condition"] for r in progress) == sorted(r["condition"] for r in serial)


@pytest.mark.slow
def test_the_evaluate_command_on_ray_prints_the_serial_result(local_ray, capsys):
    common = ["evaluate", "--policy", "td3", "--model", "nominal", "--episodes", "12", "--json"]
    assert cli.main([*common, "--seed", "3", "--jobs", "1"]) == 0
    serial = json.loads(capsys.readouterr().out)
    assert cli.main([*common, "--seed", "3", "--jobs", "2"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out) == serial
    assert "12/12" in err  # the bar counted every episode
    robust = ["evaluate", "--policy", "td3", "--episodes", "1", "--jobs", "2"]
    assert cli.main(robust) == 0
    assert "note: the episodes run in one piece" in capsys.readouterr().err


@pytest.mark.slow
def test_the_snapshot_selection_on_ray_equals_the_serial_one(local_ray, tmp_path, capsys):
    select_hardcore = load_script("tools/select_hardcore.py")
    for seed, name in enumerate(["actor_0000100.pt", "target_0000100.pt", "actor_0000200.pt"]):
        agent = TD3(24, 4, TD3Config(hidden=(8, 8), buffer_size=1), seed)
        save_tensors(agent.policy_state(), tmp_path / name)
    args = [str(tmp_path), "--episodes", "1"]
    assert select_hardcore.main([*args, "--jobs", "1"]) == 0
    serial = capsys.readouterr().out
    assert select_hardcore.main([*args, "--jobs", "2"]) == 0
    assert capsys.readouterr().out == serial
    (tmp_path / "target_0000100.pt").write_bytes(b"not a model")
    assert select_hardcore.main([*args, "--jobs", "2"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("error: target_0000100.pt failed on Ray node 127.0.0.1: ModelError:")
    assert len(err.splitlines()) == 1
