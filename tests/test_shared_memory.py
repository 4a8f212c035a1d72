"""Fast DDS's shared memory after a SIGKILL: the tests remove the memory a killed node leaves, and
every node clears a port that a process killed while creating it left empty (which made every
later node on the machine hang in rclpy.init)."""

from __future__ import annotations

import fcntl
import os
import time
from pathlib import Path

from processes import Process, fast_dds_files
from rclpy.node import Node

from walker_ros.nodes import spin


def test_a_sigkilled_node_leaves_no_shared_memory_but_its_peers_keep_theirs(ros, tmp_path):
    """A SIGKILLed process leaves its Fast DDS data segment in /dev/shm; the tests'
    `Process.kill` removes it, and only it: a live peer's (this test's) stays, and so do the
    ports (Fast DDS reclaims them)."""
    ros.add(Node, "peer")
    process = Process(["sim", "--ros-args", "--log-level", "info"], ros.domain_id, tmp_path)
    fds = Path(f"/proc/{process.proc.pid}/fd")

    def own() -> set[str]:  # the files it holds open: its own segments' locks, its ports
        return {Path(os.readlink(fd)).name.removesuffix("_el") for fd in fds.iterdir()}

    def mapped() -> tuple[set[Path], set[Path]]:  # (its own segments, the peer's it reads)
        files, names = fast_dds_files(process.proc.pid), own()
        owned = {f for f in files if f.name in names}
        return owned, files - owned

    try:
        assert process.wait_for("sim ready", 60), process.output()
        assert ros.spin_until(lambda: all(mapped()), timeout=60), mapped()  # once discovered
        (owned, others), names = mapped(), own()
    finally:
        process.kill()
    ports = [Path("/dev/shm", name) for name in names if name.startswith("fastrtps_port")]
    assert not [f for f in owned if f.exists()]
    assert all(f.exists() for f in [*others, *ports]) and ports


def test_a_port_left_empty_by_its_dead_creator_is_cleared_and_nothing_else(tmp_path):
    old = time.time() - 2 * spin.HALF_MADE_AGE_S

    def port(name: str, size: int = 0, age: float = old) -> Path:
        path = tmp_path / name
        path.write_bytes(b"x" * size)
        os.utime(path, (age, age))
        return path

    dead = port("fastrtps_port7002")  # what a SIGKILL mid-creation left (seen, 0 bytes)
    dead_with_lock = port("fastrtps_port7003")
    port("fastrtps_port7003_el")
    being_made = port("fastrtps_port7004", age=time.time())
    whole = port("fastrtps_port7005", size=52400)
    held = port("fastrtps_port7006")
    others = [port("fastrtps_port7006_el"), port("sem.fastrtps_port7002_mutex", 32)]
    others.append(port("fastrtps_0123456789abcdef"))
    with (tmp_path / "fastrtps_port7006_el").open("rb") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)  # a live owner
        assert sorted(spin.clear_half_made_ports(tmp_path)) == [dead, dead_with_lock]
    assert all(p.exists() for p in (being_made, whole, held, *others))


def test_every_node_clears_such_a_port_before_it_starts_and_says_so(tmp_path, monkeypatch, capsys):
    dead = tmp_path / "fastrtps_port7002"
    dead.write_bytes(b"")
    old = time.time() - 2 * spin.HALF_MADE_AGE_S
    os.utime(dead, (old, old))
    monkeypatch.setattr(spin, "SHM_FOLDER", tmp_path)
    spin.prepare_dds()  # what spin.run and the test harness call before rclpy.init
    assert not dead.exists()
    err = capsys.readouterr().err
    assert err.startswith(f"warning: removed {dead}: ") and err.count("\n") == 1
