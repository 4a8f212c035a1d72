"""`walker-ros` executables as subprocesses in a test's own domain, with output to wait on."""

from __future__ import annotations

import contextlib
import itertools
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from walker_ros import bags

WALKER_ROS = Path(sys.executable).with_name("walker-ros")


class Process:
    """A `walker-ros ARGS...` subprocess (or `program ARGS...`); its output (stdout and
    stderr) is read on a thread."""

    def __init__(
        self,
        args: list[str],
        domain_id: int,
        cwd: Path,
        *,
        program: Path = WALKER_ROS,
        env: dict | None = None,
    ):
        env = {**(os.environ if env is None else env), "ROS_DOMAIN_ID": str(domain_id)}
        self.proc = subprocess.Popen(
            [str(program), *args],
            env=env,
            cwd=cwd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        self.started = time.monotonic()
        self.lines: list[str] = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        for line in iter(self.proc.stdout.readline, ""):
            self.lines.append(line)

    def wait_for(self, text: str, timeout: float) -> bool:
        """Whether a line with `text` came within `timeout` s (False at once if it exited)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(text in line for line in self.lines):
                return True
            if self.proc.poll() is not None:
                self.reader.join(timeout=5)
                return any(text in line for line in self.lines)
            time.sleep(0.02)
        return False

    def stop(self, sig: int = signal.SIGINT, timeout: float = 20.0) -> int:
        """Send `sig` and wait for the exit code (SIGKILL after `timeout` s)."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait()

    def output(self) -> str:
        self.reader.join(timeout=5)
        return "".join(self.lines)


def wait_for_bag(
    out: Path, scratch: Path, check: Callable[[Path], bool], timeout: float = 120.0
) -> bool:
    """Whether the files of the bag `out`, still being written, pass `check` within `timeout`
    s: a copy of them is reindexed (as after a kill) and checked, every quarter second. The
    recorder flushes every second, and a reliable writer repairs what a starved reader lost
    only at its next heartbeat (Fast DDS: every 3 s), so what is sent is in the bag later."""
    deadline = time.monotonic() + timeout
    for attempt in itertools.count():
        copy = scratch / f"{out.name}_copy_{attempt}"
        shutil.copytree(out, copy)
        with contextlib.suppress(bags.BagError):
            bags.reindex(copy)
            if check(copy):
                return True
        shutil.rmtree(copy)
        if time.monotonic() > deadline:
            return False
        time.sleep(0.25)
    return False


class CpuWait:
    """Seconds the threads of a process waited for a CPU (/proc/PID/task/*/schedstat), kept
    for threads that have ended too (a stop's DDS threads starved by load slow it as well),
    and this thread's own wait: while it waits, an exit goes unnoticed."""

    def __init__(self, pid: int):
        self.pid = pid
        self.threads: dict[str, int] = {}
        self.start = self.read()

    def read(self) -> float:
        tasks = [*Path(f"/proc/{self.pid}/task").glob("*"), Path("/proc/thread-self")]
        for task in tasks:
            with contextlib.suppress(OSError):
                self.threads[str(task)] = int((task / "schedstat").read_text().split()[1])
        return sum(self.threads.values()) / 1e9

    def since_start(self) -> float:
        return self.read() - self.start
