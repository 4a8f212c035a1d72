"""Stops that keep the data, whoever sends the signals: a launch without a tty (a script, CI,
systemd, `docker run`) signals the process group and every child again, so each node gets
two signals a few ms apart. The recorder's bag stays complete and the trainer writes its
checkpoint every time; a trainer whose sims stopped first still ends with its checkpoint.
WALKER_ROS_REPEATS sets the stops of each kind (3 here; `make stress-stops`: 50)."""

from __future__ import annotations

import os
import random
import signal
import time
from functools import partial
from pathlib import Path

import numpy as np
import pytest
from processes import CpuWait, Process, wait_for_bag
from rosbags.highlevel import AnyReader

from walker_ros import bags
from walker_ros.learning.common.checkpoints import load_tensors
from walker_ros.testing import next_domain_id

pytestmark = pytest.mark.slow
REPEATS = int(os.environ.get("WALKER_ROS_REPEATS", "3"))
SIM_LEFT_DEADLINE = 5.0  # s from the sims' exit to the trainer's, not counting CPU waits


def stopped_twice(process: Process, under_way, rng: random.Random, label: str) -> str:
    """Once `under_way()`, a random moment later: SIGINT, then 10-50 ms later SIGINT or
    SIGTERM (the group's and launch's). Asserts a clean exit; returns the output."""
    try:
        assert under_way(), f"{label}\n{process.output()}"
        time.sleep(rng.uniform(0.0, 0.5))
        process.proc.send_signal(signal.SIGINT)
        time.sleep(rng.uniform(0.01, 0.05))
        process.proc.send_signal(rng.choice([signal.SIGINT, signal.SIGTERM]))
        code = process.proc.wait(timeout=60)
    finally:
        process.stop(signal.SIGKILL)
    output = process.output()
    assert code == 0 and "Traceback" not in output, f"{label}: exit {code}\n{output}"
    return output


def test_two_signals_to_the_recorder_leave_a_complete_bag_every_time(tmp_path):
    rng = random.Random()
    domain_id = next_domain_id()
    partners = [
        Process(["sim", "--ros-args", "-p", "mode:=lockstep"], domain_id, tmp_path),
        Process(["random_policy"], domain_id, tmp_path),
    ]
    try:
        for run in range(REPEATS):
            out = tmp_path / f"bag_{run}"
            recorder = Process(
                ["recorder", "--ros-args", "-p", f"output:={out}"], domain_id, tmp_path
            )

            def recording(recorder=recorder, out=out) -> bool:
                ready = recorder.wait_for("ready", timeout=60)
                return ready and wait_for_bag(out, tmp_path, lambda b: bags.info(b).messages > 0)

            output = stopped_twice(recorder, recording, rng, f"run {run}")
            assert (out / "metadata.yaml").is_file(), f"run {run}\n{output}"
            info = bags.info(out)
            with AnyReader([out]) as reader:
                assert sum(1 for _ in reader.messages()) == info.messages > 0, f"run {run}"
    finally:
        for partner in partners:
            partner.stop(signal.SIGTERM)


def trainer_args(out: Path, *extra: str) -> list[str]:
    """A TD3 run that learns from step 100 and checkpoints only when it stops."""
    params = [f"output:={out}", "learning_starts:=100", "checkpoint_interval:=1000000"]
    params += ["eval_interval:=0", *extra]
    return ["trainer", "--ros-args", *[arg for p in params for arg in ("-p", p)]]


def checkpoint_step(out: Path) -> int:
    return int(load_tensors(out / "checkpoint.pt")["step"])


def test_two_signals_to_the_trainer_leave_a_fresh_checkpoint_every_time(tmp_path):
    rng = random.Random()
    domain_id = next_domain_id()
    for run in range(REPEATS):
        out = tmp_path / f"run_{run}"
        parallel = "parallel:=true" if run % 2 else "parallel:=false"
        trainer = Process(trainer_args(out, parallel), domain_id, tmp_path)
        learning = partial(trainer.wait_for, "episode 0:", timeout=120)
        output = stopped_twice(trainer, learning, rng, f"run {run}")
        assert checkpoint_step(out) > 0, f"run {run}\n{output}"
        assert "stopping: writing what the run learned" in output, f"run {run}\n{output}"


@pytest.fixture
def trainer_on_a_sim(tmp_path):
    """A lockstep sim in /w1 and a trainer learning from it over ROS, both under way."""
    domain_id = next_domain_id()
    sim = Process(
        ["sim", "--ros-args", "-r", "__ns:=/w1", "-p", "mode:=lockstep"], domain_id, tmp_path
    )
    out = tmp_path / "run"
    ros_source = ("source:=ros", "namespaces:=[/w1]", "parallel:=false")
    trainer = Process(trainer_args(out, *ros_source), domain_id, tmp_path)
    try:
        assert trainer.wait_for("episode 0:", timeout=120), trainer.output() + sim.output()
        yield sim, trainer, out
    finally:
        trainer.stop(signal.SIGKILL)
        sim.stop(signal.SIGKILL)


def seconds_to_exit(process: Process) -> float:
    """From now to the exit, less the time its threads waited for a CPU."""
    start, cpu_wait = time.monotonic(), CpuWait(process.proc.pid)
    waited = 0.0
    while process.proc.poll() is None and time.monotonic() - start < 60:
        waited = cpu_wait.since_start()
        time.sleep(0.01)
    return time.monotonic() - start - waited


@pytest.mark.parametrize("signalled", [True, False], ids=["signalled", "alone"])
def test_a_trainer_whose_sims_stopped_first_exits_with_its_checkpoint(trainer_on_a_sim, signalled):
    """As a launch's Ctrl-C signals every node and the sims end first (signalled), or a sim
    that dies mid-run. The trainer is signalled first: had it seen its sim leave before the
    signal came, exit code 1 would be right."""
    sim, trainer, out = trainer_on_a_sim
    if signalled:
        trainer.proc.send_signal(signal.SIGINT)
    assert sim.stop(signal.SIGINT) == 0
    seconds = seconds_to_exit(trainer)
    output = trainer.output()
    assert seconds < SIM_LEFT_DEADLINE, output
    assert trainer.proc.returncode == (0 if signalled else 1), output
    assert "Traceback" not in output, output
    assert checkpoint_step(out) > 0, output
    if not signalled:
        assert "the sim left" in output and "training ends with a checkpoint" in output, output


@pytest.mark.parametrize("jobs", [1, 2])
def test_two_signals_to_the_genetic_algorithm_keep_its_population(tmp_path, jobs):
    """In process (jobs 1) or on a local Ray (jobs 2): the generation in progress is dropped,
    the checkpoint keeps the one before, and the same output resumes from it."""
    rng = random.Random()
    domain_id = next_domain_id()
    out = tmp_path / "ga"
    params = [f"output:={out}", "algorithm:=ga", f"jobs:={jobs}", "ga.eval_interval:=0"]
    params += ["ga.population:=16", "ga.elite:=4"]  # generations of a second, not of five
    args = ["trainer", "--ros-args", *[arg for p in params for arg in ("-p", p)]]
    for run in range(REPEATS if jobs == 1 else max(2, REPEATS - 1)):  # a Ray start: ~10 s
        trainer = Process(args, domain_id, tmp_path)
        evolving = partial(trainer.wait_for, "generation", timeout=120)
        output = stopped_twice(trainer, evolving, rng, f"run {run}")
        with np.load(out / "checkpoint.npz") as state:
            generation = int(state["generation"])
        assert generation > 0, f"run {run}\n{output}"
        if run:
            assert f"resumed from {out / 'checkpoint.npz'} at generation" in output, output
