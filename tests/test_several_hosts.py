"""Walkers on several hosts, the ROS 2 way: network namespaces joined by a bridge stand for
machines on one subnet, with `ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`. A lockstep sim on one
host and the policy on another give the in-process returns; a trainer on a third learns from
sims on the other two; a Ray cluster with its head on one host and a worker on another runs a
robustness suite's rows on both, and a genetic algorithm's fitness. Root only (namespaces);
every address stays inside the namespaces the test made, and deleting them removes their links
and the bridge."""

from __future__ import annotations

import csv
import json
import os
import secrets
import shutil
import signal
import subprocess
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
from processes import WALKER_ROS, Process, wait_for_bag

from walker_ros import bags
from walker_ros.deployment.policies import load_act
from walker_ros.evaluation.evaluate import evaluate
from walker_ros.evaluation.fanout import LOCAL_RAY_ENV
from walker_ros.evaluation.robustness import SUITE, run_suite
from walker_ros.learning.common.checkpoints import load_tensors
from walker_ros.learning.evolution.evolution import EvolutionConfig
from walker_ros.learning.evolution.training import train_evolution
from walker_ros.testing import next_domain_id

IP = shutil.which("ip")
RAY = WALKER_ROS.parent / "ray"
SUBNET = "10.213.{tag}.{host}/24"
DELAY = "command delay"  # the robustness rows the cluster test runs


def _ip(*args: str) -> None:
    subprocess.run([IP, *args], check=True, capture_output=True, text=True)


def _namespaces_work() -> str | None:
    """None where this process can make network namespaces, else why not."""
    if IP is None:
        return "no `ip` command (iproute2)"
    if os.geteuid() != 0:
        return "network namespaces need root"
    probe = f"wr_probe_{os.getpid()}"
    try:
        _ip("netns", "add", probe)
    except subprocess.CalledProcessError as err:
        return f"cannot make a network namespace here: {err.stderr.strip()}"
    _ip("netns", "del", probe)
    return None


pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif((why := _namespaces_work()) is not None, reason=str(why)),
]


@dataclass
class Host:
    """A network namespace with one link to the bridge, as a machine on the subnet."""

    namespace: str
    address: str

    def run(self, args: list[str], domain_id: int, cwd: Path) -> Process:
        """`walker-ros ARGS...` on this host, discovering peers on its subnet."""
        env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}
        command = ["netns", "exec", self.namespace, str(WALKER_ROS), *args]
        return Process(command, domain_id, cwd, program=Path(IP), env=env)

    def _counter(self, name: str) -> int:
        path = f"/sys/class/net/eth0/statistics/{name}"
        command = [IP, "netns", "exec", self.namespace, "cat", path]
        return int(subprocess.run(command, check=True, capture_output=True, text=True).stdout)

    def bytes_sent(self) -> int:
        return self._counter("tx_bytes")

    def bytes_received(self) -> int:
        return self._counter("rx_bytes")


@pytest.fixture(scope="module")
def hosts() -> Iterator[list[Host]]:
    """Three hosts on 10.213.T.0/24, bridged in a fourth namespace (the switch); each test
    speaks on a ROS domain of its own."""
    tag = os.getpid() % 250 + 1
    switch = f"wr{tag}_switch"
    names = [f"wr{tag}_host{i}" for i in range(1, 4)]
    made: list[str] = []
    try:
        for namespace in [switch, *names]:
            subprocess.run([IP, "netns", "del", namespace], capture_output=True)  # a leftover
            _ip("netns", "add", namespace)
            made.append(namespace)
            _ip("-n", namespace, "link", "set", "lo", "up")
        _ip("-n", switch, "link", "add", "br0", "type", "bridge")
        _ip("-n", switch, "link", "set", "br0", "up")
        result = []
        for i, namespace in enumerate(names, start=1):
            _ip("-n", switch, "link", "add", f"port{i}", "type", "veth", "peer", "eth0",
                "netns", namespace)  # fmt: skip
            _ip("-n", switch, "link", "set", f"port{i}", "master", "br0", "up")
            address = SUBNET.format(tag=tag, host=i)
            _ip("-n", namespace, "addr", "add", address, "dev", "eth0")
            _ip("-n", namespace, "link", "set", "eth0", "up", "multicast", "on")
            _ip("-n", namespace, "route", "add", "224.0.0.0/4", "dev", "eth0")  # discovery
            result.append(Host(namespace, address.split("/")[0]))
        yield result
    finally:
        for namespace in reversed(made):
            subprocess.run([IP, "netns", "del", namespace], capture_output=True)


def stop_all(processes: list[Process]) -> str:
    for process in processes:
        process.stop(signal.SIGINT)
    return "\n".join(process.output() for process in processes)


def test_a_sim_on_one_host_walks_with_the_policy_on_another_as_in_process(hosts, tmp_path):
    robot, brain, _ = hosts
    domain_id, seed = next_domain_id(), 5
    out = tmp_path / "bag"
    sim_args = ["-p", "mode:=lockstep", "-p", f"seed:={seed}", "-p", "auto_reset:=false"]
    wait = ["-p", "wait_for_subscribers:=[recorder]"]
    processes = [
        robot.run(["recorder", "--ros-args", "-p", f"output:={out}"], domain_id, tmp_path),
        robot.run(["sim", "--ros-args", *sim_args, *wait], domain_id, tmp_path),
        brain.run(["td3_policy", "--ros-args", *wait], domain_id, tmp_path),
    ]
    rows: list = []
    try:
        deadline = time.monotonic() + 60
        while not out.exists() and time.monotonic() < deadline:
            time.sleep(0.2)

        def episode_recorded(bag: Path) -> bool:
            rows[:] = bags.episodes(bag).rows
            return bool(rows)

        recorded = out.exists() and wait_for_bag(out, tmp_path, episode_recorded, timeout=180)
    finally:
        output = stop_all(processes[::-1])  # the policy, the sim, then the recorder
    assert recorded, output
    # Each step's sensor messages went out over the robot's link and a command came back
    # (about 1.8 kB and 0.5 kB a step were seen), not through shared memory on this machine.
    steps = rows[0].steps
    assert robot.bytes_sent() > 500 * steps and robot.bytes_received() > 100 * steps
    local = evaluate(load_act("td3"), 1, seed=seed)
    assert [rows[0].episode_return] == local.returns, output
    assert [rows[0].outcome] == local.outcomes


def test_a_trainer_on_a_third_host_learns_from_sims_on_the_other_two(hosts, tmp_path):
    first, second, learner = hosts
    domain_id = next_domain_id()
    out = tmp_path / "run"
    sim_args = ["--ros-args", "-p", "mode:=lockstep", "-r"]
    sims = [
        host.run(["sim", *sim_args, f"__ns:={ns}"], domain_id, tmp_path)
        for host, ns in ((first, "/w1"), (second, "/w2"))
    ]
    params = [
        *("source:=ros", "namespaces:=[/w1,/w2]", "total_steps:=600", "learning_starts:=300"),
        *(f"output:={out}", "eval_interval:=0", "checkpoint_interval:=1000000"),
    ]
    trainer = learner.run(
        ["trainer", "--ros-args", *[arg for p in params for arg in ("-p", p)]],
        domain_id,
        tmp_path,
    )
    try:
        code = trainer.proc.wait(timeout=240)
    finally:
        trainer.stop(signal.SIGKILL)
        output = stop_all(sims) + trainer.output()
    assert code == 0, output
    assert int(load_tensors(out / "checkpoint.pt")["step"]) >= 600, output


@dataclass
class RayCluster:
    """A Ray head on the first host and a worker on the second, one CPU each."""

    head: Host
    worker: Host
    address: str
    env: dict
    domain_id: int

    def run_on_head(self, args: list[str], cwd: Path) -> subprocess.CompletedProcess:
        """`walker-ros ARGS...` on the head's host, its output captured."""
        command = ["netns", "exec", self.head.namespace, str(WALKER_ROS), *args]
        return subprocess.run(
            [IP, *command], env={**self.env, "ROS_DOMAIN_ID": str(self.domain_id)},
            capture_output=True, text=True, timeout=300, cwd=cwd,
        )  # fmt: skip


@pytest.fixture(scope="module")
def ray_cluster(hosts, tmp_path_factory) -> Iterator[RayCluster]:
    """One cluster for the module's Ray tests: starting one takes longer than a test."""
    head, worker, _ = hosts
    domain_id = next_domain_id()
    tmp_path = tmp_path_factory.mktemp("ray_cluster")
    # Token authentication on every node, with a token of the test's own: `ray start` makes
    # none, and one in ~/.ray would be the user's.
    token = tmp_path / "ray_auth_token"
    token.write_text(secrets.token_hex(32))
    env = {**os.environ, "RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN_PATH": str(token)}
    env["RAY_USAGE_STATS_ENABLED"] = "0"
    for name in ("RAY_ADDRESS", *LOCAL_RAY_ENV):  # a cluster across hosts, not one kept local
        env.pop(name, None)
    address = f"{head.address}:6379"
    temp_dir = tempfile.mkdtemp(prefix="wr_ray_")  # short: Ray's socket paths live in it

    def ray_start(host: Host, *args: str) -> Process:
        command = ["netns", "exec", host.namespace, str(RAY), "start", "--block"]
        command += ["--node-ip-address", host.address, "--num-cpus", "1"]
        command += ["--temp-dir", temp_dir, *args]
        return Process(command, domain_id, tmp_path, program=Path(IP), env=env)

    nodes = [ray_start(head, "--head", "--port", "6379", "--include-dashboard=false")]
    try:
        assert nodes[0].wait_for("Ray runtime started", 90), nodes[0].output()
        nodes.append(ray_start(worker, "--address", address))
        assert nodes[1].wait_for("Ray runtime started", 90), nodes[1].output()
        yield RayCluster(head, worker, address, env, domain_id)
    finally:
        for node in nodes:  # `ray start --block` stops its node's processes: both at once
            node.proc.terminate()
        for node in nodes:
            try:
                node.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                node.proc.kill()
                node.proc.wait()
        shutil.rmtree(temp_dir, ignore_errors=True)


def test_a_ray_cluster_on_two_hosts_runs_a_robustness_suites_rows_on_both(ray_cluster, tmp_path):
    """Three rows on two one-CPU nodes: the second row starts while the first holds the head."""
    args = ["robustness", "--policy", "td3", "--episodes", "1", "--condition", DELAY, "--json"]
    run = ray_cluster.run_on_head([*args, "--address", ray_cluster.address], tmp_path)
    assert run.returncode == 0, run.stderr
    rows = json.loads(run.stdout)["policies"]["td3"]
    assert {r.pop("node") for r in rows} == {ray_cluster.head.address, ray_cluster.worker.address}
    here = run_suite("td3", None, 1, 0, rows=tuple(r for r in SUITE if r.condition == DELAY))
    assert rows == [{k: v for k, v in r.items() if k != "node"} for r in here]


def test_the_genetic_algorithm_on_two_hosts_evolves_the_serial_population(ray_cluster, tmp_path):
    generations, population, elite = 3, 8, 2
    args = ["trainer", "--ros-args", "-p", "algorithm:=ga", "-p", f"output:={tmp_path / 'ga'}"]
    for name, value in [("address", ray_cluster.address), ("ga.population", population),
                        ("ga.generations", generations), ("ga.elite", elite), ("ga.hidden", "[8]"),
                        ("ga.stall_steps", 20), ("ga.eval_interval", 0)]:  # fmt: skip
        args += ["-p", f"{name}:={value}"]
    run = ray_cluster.run_on_head(args, tmp_path)
    assert run.returncode == 0, run.stdout + run.stderr
    assert f"fitness on the Ray cluster at {ray_cluster.address}: 2 nodes" in run.stderr
    assert "generation 0: candidates per node " in run.stderr
    config = EvolutionConfig(
        population=population, generations=generations, elite=elite, hidden=(8,),
        stall_steps=20, eval_interval=0,
    )  # fmt: skip
    serial = train_evolution(config, tmp_path / "serial", log=lambda _: None)
    with np.load(tmp_path / "ga" / "checkpoint.npz") as on_cluster:
        assert np.array_equal(on_cluster["population"], serial.population)
    with (tmp_path / "ga" / "generations.csv").open() as f:
        shares = [dict(s.split(":") for s in r["nodes"].split()) for r in csv.DictReader(f)]
    assert {node for share in shares for node in share} == {
        ray_cluster.head.address,
        ray_cluster.worker.address,
    }
    assert all(sum(map(int, share.values())) == population for share in shares)
