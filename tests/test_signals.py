"""Stops that never hang: every executable exits cleanly within 2 s of SIGINT or SIGTERM at any
moment (imports, rclpy.init, a model load, discovery, idle, busy); a second signal right after
the first (a launch without a tty sends two) continues the stop, one ESCALATION_GRACE later
exits at once; a slow stop dumps the Python stacks.

WALKER_ROS_STOPS sets the stops per executable (5 here; `make stress-stops`: 100)."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path
from statistics import median

import pytest
from processes import CpuWait, Process

from walker_ros.executables import EXECUTABLES
from walker_ros.nodes.stopping import ESCALATION_GRACE, STOP_DEADLINE
from walker_ros.testing import next_domain_id

STOPS = int(os.environ.get("WALKER_ROS_STOPS", "5"))
TWICE = 0.25  # the share of stops with a second signal right after the first
MAX_DELAY = 15.0  # s: the latest random moment, however slow the start-up
HANG = 60.0  # s: a stop this long is a hang, however loaded the machine


def run_script(code: str, domain_id: int) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", textwrap.dedent(code)],
        env={**os.environ, "ROS_DOMAIN_ID": str(domain_id)},
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def finished_script(code: str, timeout: float) -> tuple[int, str]:
    """`run_script` on a fresh domain, waited for: its exit code and output."""
    proc = run_script(code, next_domain_id())
    try:
        output, _ = proc.communicate(timeout=timeout)
    finally:
        proc.kill()
    return proc.returncode, output


# The executor adds a done callback to the future it waits on at every spin, under the future's
# lock: a SIGINT delivered right there ran a handler that completed the same future, and waited
# on that lock forever (the sim that hung until SIGKILL).
SIGNAL_INSIDE_THE_FUTURE_LOCK = """
    import signal, threading
    from rclpy.node import Node
    from rclpy.task import Future
    from walker_ros.nodes.spin import run

    add_done_callback = Future.add_done_callback
    sent = []

    def add_done_callback_and_signal(self, callback):
        with self._lock:
            if not sent:
                sent.append(signal.pthread_kill(threading.main_thread().ident, signal.SIGINT))
                (lambda: None)()  # Python code: the handler runs here, in the lock
                print("signalled inside the lock", flush=True)
        return add_done_callback(self, callback)

    Future.add_done_callback = add_done_callback_and_signal
    raise SystemExit(run(lambda: Node("idle")))
"""


def test_a_signal_while_the_executor_holds_a_future_lock_still_stops():
    code, output = finished_script(SIGNAL_INSIDE_THE_FUTURE_LOCK, timeout=20)
    assert code == 0, output
    assert "signalled inside the lock" in output


# A start-up stop that cut a Box2D joint definition's constructor short left an object with no
# C++ side, whose __del__ printed a TypeError traceback (the sim's stop-test flake of 2026-12-17).
SIGNAL_INSIDE_A_BOX2D_CONSTRUCTOR = """
    import os, signal, sys
    import rclpy
    from walker_ros.nodes import stopping
    from walker_ros.nodes.sim import SimNode

    def signal_in_a_joint_def(frame, event, arg):
        code = frame.f_code
        if event == "call" and code.co_name == "__init__" and "JointDef" in code.co_qualname:
            sys.settrace(None)
            os.kill(os.getpid(), signal.SIGINT)  # the handler runs in the constructor
            print("signalled inside", code.co_qualname, flush=True)

    stopping.install()
    rclpy.init()
    sys.settrace(signal_in_a_joint_def)
    try:
        SimNode()
    except KeyboardInterrupt:
        print("interrupted", flush=True)
    stopping.requested()  # as every executable's exit: no retry alarm left
"""


def test_a_start_up_stop_inside_a_box2d_constructor_leaves_no_broken_object():
    code, output = finished_script(SIGNAL_INSIDE_A_BOX2D_CONSTRUCTOR, timeout=60)
    assert code == 0, output
    assert "signalled inside b2RevoluteJointDef.__init__" in output
    assert "interrupted" in output
    assert "Traceback" not in output and "Exception ignored" not in output, output


# torch's import runs Python from C++: a KeyboardInterrupt raised there is a pybind11 error
# that aborts the process (exit -6). A policy node loads its model inside exits_at_once().
SIGNAL_INSIDE_A_TORCH_IMPORT = """
    import os, signal, sys
    from walker_ros.nodes import stopping

    stopping.install()
    with stopping.exits_at_once():
        os.kill(os.getpid(), signal.SIGTERM)
        import torch  # the retries (SIGALRM) land in here if the signal did not end it at once
    print("the block went on")
    sys.exit(3)
"""


def test_a_start_up_stop_inside_a_torch_import_exits_at_once_and_cleanly():
    code, output = finished_script(SIGNAL_INSIDE_A_TORCH_IMPORT, timeout=60)
    assert code == 0, output
    assert "went on" not in output and "terminate called" not in output, output


# A process whose stops are slow by design (a trainer's last updates and checkpoint) says so,
# before the stop or during it: no stack dump in that time.
SLOW_BY_DESIGN = """
    import os, signal, time
    from walker_ros.nodes import stopping

    stopping.install()
    stopping.requested()  # polled: a signal only sets the flag
    before = BEFORE
    if before:
        stopping.set_stop_deadline(stopping.STOP_DEADLINE + 3.0)
    os.kill(os.getpid(), signal.SIGINT)
    if not before:
        stopping.set_stop_deadline(stopping.STOP_DEADLINE + 3.0)
    time.sleep(stopping.STOP_DEADLINE + 1.0)
    print("saved", stopping.requested(), flush=True)
"""


@pytest.mark.slow
@pytest.mark.parametrize("before", [True, False])
def test_a_process_whose_stops_are_slow_dumps_no_stacks_in_their_time(before):
    code, output = finished_script(SLOW_BY_DESIGN.replace("BEFORE", str(before)), timeout=60)
    assert code == 0 and "saved True" in output, output
    assert "Timeout" not in output and "Thread" not in output, output


# A clean-up that hangs: the stop dumps the stacks after STOP_DEADLINE; a second signal at once
# continues it, one after ESCALATION_GRACE ends it.
SLOW_CLEAN_UP = """
    import time
    from rclpy.node import Node
    from walker_ros.nodes.spin import run

    class Stuck(Node):
        def __init__(self):
            super().__init__("stuck")
            self.timer = self.create_timer(0.01, self.spinning)

        def spinning(self):
            self.timer.cancel()
            print("spinning", flush=True)

        def destroy_node(self):
            time.sleep(60)

    raise SystemExit(run(Stuck))
"""


@pytest.mark.slow
def test_a_slow_stop_dumps_its_stacks_and_only_a_late_second_signal_exits_at_once():
    proc = run_script(SLOW_CLEAN_UP, next_domain_id())
    lines: list[str] = []
    try:
        assert proc.stdout.readline().strip() == "spinning"
        proc.send_signal(signal.SIGINT)
        first = time.monotonic()
        time.sleep(0.03)
        proc.send_signal(signal.SIGTERM)  # as launch's own, right after the group's SIGINT
        for line in iter(proc.stdout.readline, ""):  # the dump comes STOP_DEADLINE later
            lines.append(line)
            if "in destroy_node" in line:
                break
        assert any(line.startswith("Timeout (0:00:02)!") for line in lines), lines
        assert proc.poll() is None  # the second signal did not end the stop
        time.sleep(max(0.0, first + ESCALATION_GRACE + 0.2 - time.monotonic()))
        proc.send_signal(signal.SIGTERM)
        start = time.monotonic()
        assert proc.wait(timeout=10) == -signal.SIGTERM  # ended by it
        assert time.monotonic() - start < 1.0
    finally:
        proc.kill()
        proc.communicate()


def handles_sigterm(pid: int) -> bool:
    """Whether the process caught SIGTERM yet (/proc: SigCgt): before `stopping.install`
    runs, about 40 ms after the exec, the interpreter's own start-up has the defaults."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except FileNotFoundError:
        return True  # gone: the exit code tells
    caught = next(line for line in status.splitlines() if line.startswith("SigCgt:"))
    return bool(int(caught.split()[1], 16) & (1 << (signal.SIGTERM - 1)))


@dataclass
class Stop:
    delay: float  # s after the executable caught its signals (the first: after "ready")
    sig: int
    twice: bool
    code: int | None = None
    seconds: float = 0.0  # from the first signal to the exit
    own: float = 0.0  # the same, less the time its threads waited for a CPU
    ok: bool = False
    output: str = ""

    def describe(self, exe: str) -> str:
        twice = " twice" if self.twice else ""
        return (
            f"{exe}: {signal.Signals(self.sig).name}{twice} at {self.delay:.2f} s: exit "
            f"{self.code} after {self.seconds:.2f} s ({self.own:.2f} s not waiting for a CPU)"
            f"\n{self.output}"
        )


def wait_or_exit(process: Process, seconds: float) -> bool:
    """Let `process` run `seconds` (the random moment); False if it exited meanwhile."""
    try:
        process.proc.wait(timeout=seconds)
    except subprocess.TimeoutExpired:
        return True
    return False


def signal_and_time(process: Process, stop: Stop, rng: random.Random) -> Stop:
    """Signal `process` as `stop` says (a second signal within 0.1 s) and time its exit. The
    deadline counts the time it ran or slept, not the time its threads waited for a CPU (on an
    idle machine the two are the same), so the test holds under load; past it the stacks are
    dumped and the process killed."""
    proc = process.proc
    if not wait_or_exit(process, stop.delay):
        stop.code, stop.output = proc.returncode, process.output() + "exited before the signal\n"
        return stop
    start, cpu_wait = time.monotonic(), CpuWait(proc.pid)
    proc.send_signal(stop.sig)
    second_sent = stop.twice and wait_or_exit(process, rng.uniform(0.0, 0.1))
    if second_sent:
        proc.send_signal(stop.sig)
    waited = 0.0
    while proc.poll() is None:
        stop.seconds = time.monotonic() - start
        if stop.seconds - waited > STOP_DEADLINE or stop.seconds > HANG:
            proc.send_signal(signal.SIGUSR1)
            process.wait_for("Current thread", timeout=10)  # (and its own dump at 2 s)
            proc.kill()
            break
        waited = cpu_wait.since_start()
        time.sleep(0.01)
    stop.code = proc.wait()
    stop.seconds = time.monotonic() - start
    stop.own = stop.seconds - min(waited, stop.seconds)
    output = process.output()
    stop.ok = stop.code == 0 and stop.own <= STOP_DEADLINE and "Traceback" not in output
    stop.output = "" if stop.ok else output
    return stop


def stop_once(args: list[str], domain_id: int, cwd: Path, stop: Stop, rng: random.Random) -> Stop:
    """Start `args`, then signal `stop.delay` s after it caught its signals."""
    process = Process(args, domain_id, cwd)
    deadline = time.monotonic() + 30
    while not handles_sigterm(process.proc.pid) and time.monotonic() < deadline:
        time.sleep(0.002)
    return signal_and_time(process, stop, rng)


def executable_args(exe: str, tmp_path: Path, index: int, rng: random.Random) -> list[str]:
    if exe == "sim":  # realtime x2, or lockstep as fast as the partner answers
        if rng.random() < 0.5:
            return ["sim", "--ros-args", "-p", "real_time_factor:=2.0"]
        return ["sim", "--ros-args", "-p", "mode:=lockstep"]
    if exe == "recorder":
        return ["recorder", "--ros-args", "-p", f"output:={tmp_path / f'bag_{index}'}"]
    if exe == "trainer":  # learning from step 100: stops land in TD3 updates too
        output = tmp_path / f"run_{index}"
        return ["trainer", "--ros-args", "-p", f"output:={output}", "-p", "learning_starts:=100"]
    return [exe]


# What keeps each one busy: a policy answering the sim, a sim for the policies, both for the
# recorder; the trainer is busy on its own.
PARTNERS = {
    "sim": [["random_policy"]],
    "recorder": [["sim", "--ros-args", "-p", "mode:=lockstep"], ["random_policy"]],
    "trainer": [],
}
POLICY_PARTNERS = [["sim", "--ros-args", "-p", "mode:=lockstep"]]


def stress(exe: str, tmp_path: Path, stops: int, rng: random.Random) -> list[Stop]:
    """`stops` stops of `exe`: the first once it is ready, the others at random moments up to
    1.5 x its start-up time (MAX_DELAY at most), SIGINT or SIGTERM, some signalled twice."""
    domain_id = next_domain_id()
    partners = [Process(a, domain_id, tmp_path) for a in PARTNERS.get(exe, POLICY_PARTNERS)]
    results = []
    try:
        first = Process(executable_args(exe, tmp_path, 0, rng), domain_id, tmp_path)
        assert first.wait_for("ready", timeout=120), first.output()
        startup = time.monotonic() - first.started
        signals = [signal.SIGINT, signal.SIGTERM]
        idle = Stop(rng.uniform(0.0, 1.0), rng.choice(signals), rng.random() < TWICE)
        results.append(signal_and_time(first, idle, rng))  # ready, idle or busy
        for index in range(1, stops):
            delay = rng.uniform(0.0, min(1.5 * startup, MAX_DELAY))
            stop = Stop(delay, rng.choice(signals), rng.random() < TWICE)
            results.append(
                stop_once(
                    executable_args(exe, tmp_path, index, rng), domain_id, tmp_path, stop, rng
                )
            )
    finally:
        for partner in partners:
            partner.stop(signal.SIGTERM)
    return results


def summary(exe: str, results: list[Stop]) -> str:
    seconds, own = [r.seconds for r in results], [r.own for r in results]
    return (
        f"{exe}: {len(results)} stops, exit after median {median(seconds):.2f} s, "
        f"max {max(seconds):.2f} s; not waiting for a CPU: median {median(own):.2f} s, "
        f"max {max(own):.2f} s"
    )


@pytest.mark.slow
@pytest.mark.parametrize("exe", list(EXECUTABLES))
def test_every_executable_stops_within_the_deadline_at_any_moment(exe, tmp_path):
    seed = random.randrange(1 << 30)
    results = stress(exe, tmp_path, STOPS, random.Random(seed))
    print(summary(exe, results))
    failures = [r.describe(exe) for r in results if not r.ok]
    assert not failures, f"seed {seed}\n" + "\n".join(failures)
