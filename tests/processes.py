"""`walker-ros` executables as subprocesses in a test's own domain, with output to wait on."""

from __future__ import annotations

import contextlib
import itertools
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from walker_ros import bags
from walker_ros.nodes.spin import fast_dds_lock_held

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
        """Send `sig` and wait for the exit code (`kill` after `timeout` s)."""
        if sig == signal.SIGKILL:
            return self.kill()
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            return self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return self.kill()

    def kill(self) -> int:
        """SIGKILL, then remove the shared memory it leaves (`remove_left_by`)."""
        left = fast_dds_files(self.proc.pid) if self.proc.poll() is None else set()
        self.proc.kill()
        code = self.proc.wait()
        remove_left_by(left)
        return code

    def output(self) -> str:
        self.reader.join(timeout=5)
        return "".join(self.lines)


def fast_dds_files(pid: int) -> set[Path]:
    """The Fast DDS shared-memory data segments (`fastrtps_<16 hex digits>`) that process `pid`
    has mapped: its own, and those of the peers it reads from."""
    try:
        maps = Path(f"/proc/{pid}/maps").read_text()
    except OSError:  # gone, or not Linux
        return set()
    return {Path(path) for path in re.findall(r"(/dev/shm/fastrtps_[0-9a-f]{16})\s", maps)}


def remove_left_by(files: set[Path]) -> None:
    """What `fastdds shm clean` does, for these data segments only: one whose lock no live
    process holds (its owner was SIGKILLed) goes, with its lock file; a SIGKILLed node leaves
    its own (0.5 MB of memory each, for good). Ports are not touched: live peers may still
    write to a dead one's, and Fast DDS reclaims a port when a new participant opens it."""
    for file in files:
        lock = file.with_name(f"{file.name}_el")
        if lock.exists() and not fast_dds_lock_held(lock):
            file.unlink(missing_ok=True)
            lock.unlink(missing_ok=True)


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
