"""Bags: a lockstep run recorded in one process reads back complete with two independent
readers, exports to exactly the transitions Gymnasium computes, and the tools report it."""

from __future__ import annotations

import dataclasses
import shutil
import struct
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from PIL import Image
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from replays import replay
from rosbags.highlevel import AnyReader

from walker_ros import bags, cdr, cli, contract
from walker_ros.cli import bag as bag_cli
from walker_ros.deployment.policies import load_act
from walker_ros.evaluation.evaluate import evaluate
from walker_ros.nodes.policy import PolicyNode, policy_act
from walker_ros.nodes.recorder import RecorderNode, type_name
from walker_ros.nodes.sim import SimNode
from walker_ros.robot import render
from walker_ros.robot.walker_env import make_env
from walker_ros.testing import next_domain_id
from walker_ros.testing.harness import RosHarness

SEED = 3  # the sim seed of the recorded runs (the random policy has its own seed 0)
EPISODES = 3


class Counting(Node):
    """Counts what is published on every topic the recorder records by default."""

    def __init__(self, **kwargs):
        super().__init__("counting", **kwargs)
        self.counts = Counter()
        for name, cls in contract.TOPIC_TYPES.items():
            topic = self.resolve_topic_name(name)
            self.create_subscription(
                cls, name, lambda m, t=topic: self.counts.update([t]), RecorderNode.known_qos(name)
            )


class StoppableDriver(PolicyNode):
    """The random policy, until told to stop answering (then the lockstep sim stops too)."""

    stopped = False

    def on_observation(self, t, msgs):
        if not self.stopped:
            super().on_observation(t, msgs)


def record_run(
    ros: RosHarness,
    out: Path,
    episodes: int,
    seed: int = SEED,
    sim_params: dict | None = None,
    on_sim=None,
    **params,
):
    """Recorder first (so nothing is missed), then policy and sim; stop after `episodes`.
    `params` go to the recorder, `sim_params` to the sim, `on_sim(sim)` runs once it is up."""
    overrides = [Parameter("output", value=str(out))]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    recorder = ros.add(RecorderNode, parameter_overrides=overrides)
    counting = ros.add(Counting)
    driver = ros.add(StoppableDriver, "random_policy", policy_act("random"))
    sim = ros.add(
        SimNode,
        parameter_overrides=[
            Parameter("mode", value="lockstep"),
            Parameter("seed", value=seed),
            Parameter("resend_period", value=1000.0),  # no resends: counts stay exact
            *(Parameter(k, value=v) for k, v in (sim_params or {}).items()),
        ],
    )
    if on_sim is not None:
        on_sim(sim)
    assert ros.spin_until(lambda: sim.episode_index >= episodes, timeout=45)
    driver.stopped = True
    steps = -1
    while steps != sim.physics_steps:  # the commands still in flight drain
        steps = sim.physics_steps
        ros.spin_for(0.3)
    recorder.close()
    return sim, counting.counts


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """One recorded run shared by the read-only tests (the `ros` fixture's harness)."""
    out = tmp_path_factory.mktemp("bags") / "run"
    with RosHarness(domain_id=next_domain_id()) as ros:
        sim, counts = record_run(ros, out, EPISODES)
    return out, sim.physics_steps, counts


@pytest.mark.slow
def test_counts_match_what_was_published_with_both_readers(recording):
    out, physics_steps, published = recording
    assert published[f"/{contract.JOINT_STATES}"] == physics_steps
    assert published[f"/{contract.EPISODE}"] == EPISODES

    info = bags.info(out)
    assert {t.name: t.count for t in info.topics if t.count} == dict(published)
    assert info.messages == sum(published.values())

    with AnyReader([out]) as reader:
        counts = Counter()
        for connection, _, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] += 1
            if connection.topic == "/joint_states":
                assert list(msg.name) == list(contract.JOINT_NAMES)
        assert counts == published
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
        # As discovery reports them (DDS does not tell the history): what rosbag2 writes too.
        assert qos["/joint_states"][0].reliability.name == "RELIABLE"
        assert qos["/joint_states"][0].durability.name == "VOLATILE"

    with next(out.glob("*.mcap")).open("rb") as stream:
        mcap = make_reader(stream, decoder_factories=[DecoderFactory()])
        counts = Counter()
        for _, channel, _, decoded in mcap.iter_decoded_messages():
            counts[channel.topic] += 1
            if channel.topic == "/episode":
                assert contract.episode_summary(decoded).outcome in contract.OUTCOMES
        assert counts == published
        assert mcap.get_summary().statistics.message_count == sum(published.values())


def test_export_equals_gymnasium_with_the_recorded_actions(recording, tmp_path):
    out, _, _ = recording
    target, result = bags.export(out, tmp_path / "transitions")
    assert target.name == "transitions.npz" and result.skipped == 0
    data = np.load(target, allow_pickle=False)
    saved = bags.Transitions(**{name: data[name] for name in bags.Transitions.ARRAYS})
    assert len(saved) == len(result) > 200
    ends = replay(saved, SEED)
    assert ends == [bags.OUTCOME_TERMINATES[r.outcome] for r in bags.episodes(out).rows]
    # Without the applied efforts, both pairings of the commands agree on a bag heard in step
    # order, as this one (one process) is.
    unstamped = tmp_path / "unstamped"
    heard_out_of_step(out, unstamped, lambda *_: None, drop=frozenset({f"/{contract.APPLIED}"}))
    for mode in bags.MODES:
        assert_same_transitions(bags.transitions(unstamped, mode=mode), result)


@pytest.mark.slow
def test_a_realtime_recording_exports_as_the_motors_ran_silences_included(ros, tmp_path):
    """Realtime: the motors hold each command, and get zero effort once none came for
    command_timeout. The stamped applied efforts say so, and the export replays exactly."""
    out = tmp_path / "bag"
    recorder = ros.add(RecorderNode, parameter_overrides=[Parameter("output", value=str(out))])
    driver = ros.add(StoppableDriver, "random_policy", policy_act("random"))
    sim = ros.add(
        SimNode,
        parameter_overrides=[
            Parameter("real_time_factor", value=5.0),
            Parameter("command_timeout", value=0.05),
            Parameter("seed", value=SEED),
            Parameter("wait_for_subscribers", value=["recorder"]),
        ],
    )
    assert ros.spin_until(lambda: sim.physics_steps > 100, timeout=60)
    driver.stopped = True  # silent: the motors hold the last command, then zero effort
    silent_from = sim.physics_steps
    assert ros.spin_until(lambda: sim.physics_steps > silent_from + 50)
    driver.stopped = False
    assert ros.spin_until(lambda: sim.episode_index >= 2, timeout=60)
    recorder.close()
    result = bags.transitions(out)
    assert result.skipped == 0 and len(result) > 100
    assert (result.action == 0).all(axis=1).sum() > 20  # the motors off, as the sim ran them
    rows = bags.episodes(out).rows
    assert replay(result, SEED) == [bags.OUTCOME_TERMINATES[r.outcome] for r in rows]


def test_info_prints_what_ros2_bag_info_prints(recording):
    out, physics_steps, _ = recording
    text = bags.format_info(bags.info(out))
    lines = text.splitlines()
    assert lines[0] == ""
    labels = [line[:19] for line in lines[1:10]]
    assert [label.strip() for label in labels] == [
        "Files:",
        "Bag size:",
        "Storage id:",
        "ROS Distro:",
        "Duration:",
        "Start:",
        "End:",
        "Messages:",
        "Topic information:",
    ]
    assert lines[1] == f"Files:             {out.name}.mcap"
    assert lines[3] == "Storage id:        mcap"
    assert lines[4] == "ROS Distro:        jazzy"  # as rosbag2 writes it (rosbags: its name)
    assert (
        f"Topic: /joint_states | Type: sensor_msgs/msg/JointState | Count: {physics_steps} | "
        "Serialization Format: cdr"
    ) in text
    topic_lines = [line for line in lines if "Topic: " in line]
    assert all(line.index("Topic: ") == 19 for line in topic_lines)
    assert lines[5].startswith("Duration:          ") and lines[5].endswith("s")


def test_info_says_a_recording_from_the_sims_first_step_is_complete(recording, capsys):
    out, physics_steps, _ = recording
    assert bags.step_coverage(out) == (bags.StepCoverage("", physics_steps, ()),)
    assert bags.info(out).log_time == bags.RECEIVE_TIME
    assert cli.main(["bag", "info", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[-2:] == [
        "Log time:          receive_time",
        f"Walker /:          sim steps 1-{physics_steps}, complete",
    ]


def sensor_bytes(step: int) -> list[tuple[str, bytes]]:
    """The six sensor messages of `step` (relative topic, CDR bytes)."""
    msgs = contract.new_messages()
    frames = [msgs.joint_states, msgs.imu, msgs.twist, msgs.scan, *msgs.contacts]
    for msg in frames:
        msg.header.stamp = contract.stamp(step)
    topics = [topic for _, _, topic in contract.SENSOR_TOPICS]
    return [(topic, serialize_message(msg)) for topic, msg in zip(topics, frames)]


def test_info_names_the_missing_steps_of_an_incomplete_bag(tmp_path, capsys):
    """/w1 starts at step 4, lost steps 9-10, and one message of step 15; /w2 is complete. The
    bag is logged in sim time, which reindex finds again from the data alone."""
    out = tmp_path / "gaps"
    with bags.BagWriter(out, log_time=bags.SIM_TIME) as writer:
        connections = {
            f"{ns}/{topic}": writer.add_topic(f"{ns}/{topic}", type_name(cls))
            for ns in ("/w1", "/w2")
            for _, cls, topic in contract.SENSOR_TOPICS
        }
        for step in range(1, 21):
            for topic, data in sensor_bytes(step):
                t = step * bags.STEP_NS
                writer.write(connections[f"/w2/{topic}"], t, data)
                if step >= 4 and step not in (9, 10) and (step, topic) != (15, contract.SCAN):
                    writer.write(connections[f"/w1/{topic}"], t, data)
    expected = (
        bags.StepCoverage("/w1", 20, ((1, 3), (9, 10), (15, 15))),
        bags.StepCoverage("/w2", 20, ()),
    )
    assert bags.step_coverage(out) == expected
    assert [c.complete for c in expected] == [False, True]
    assert cli.main(["bag", "info", str(out)]) == 0
    assert capsys.readouterr().out.splitlines()[-3:] == [
        "Log time:          sim_time",
        "Walker /w1:        sim steps 1-20, incomplete: missing steps 1-3, 9-10, 15",
        "Walker /w2:        sim steps 1-20, complete",
    ]
    (out / "metadata.yaml").unlink()
    assert bags.reindex(out).log_time == bags.SIM_TIME
    assert bags.step_coverage(out) == expected


@pytest.mark.parametrize("stray_step", [10_000, 2])
def test_an_observation_out_of_sequence_costs_its_own_transitions_only(
    recording, tmp_path, stray_step
):
    """Step 2's six sensor messages again, before step 51's, stamped `stray_step` (another
    sim's resend in the same domain, or a sim started again from step 2): the steps after
    them still pair."""
    out, _, _ = recording
    copy = tmp_path / "stray"
    sensors = {f"/{topic}" for _, _, topic in contract.SENSOR_TOPICS}
    step_2, stray = [], struct.pack("<iI", *divmod(stray_step * bags.STEP_NS, 10**9))
    inserted = False
    with AnyReader([out]) as reader, bags.BagWriter(copy) as writer:
        connections = {c.topic: writer.add_topic(c.topic, c.msgtype) for c in reader.connections}
        for connection, t, raw in reader.messages():
            if connection.topic in sensors:
                stamp = cdr.stamp_ns(raw)
                if stamp == 2 * bags.STEP_NS and len(step_2) < len(sensors):
                    step_2.append((connection.topic, raw[:4] + stray + raw[12:]))
                if stamp == 51 * bags.STEP_NS and not inserted:
                    for topic, data in step_2:
                        writer.write(connections[topic], t - 1, data)
                    inserted = True
            writer.write(connections[connection.topic], t, raw)
    whole, strayed = bags.transitions(out), bags.transitions(copy)
    assert len(strayed) == len(whole) - 1 and strayed.skipped == whole.skipped + 1
    assert np.array_equal(strayed.stamp, whole.stamp[whole.stamp != 51 * bags.STEP_NS])


def heard_out_of_step(out: Path, copy: Path, moves, drop: frozenset[str] = frozenset()) -> bool:
    """Write `copy` of bag `out` as a recorder could have heard it: each message gets the key
    (window, position) of its place, the step its window began and its index in bag order,
    and `moves(topic, step, at)` may give it another one (`at(step)`: where that step's
    first sensor, last sensor and reward messages are); topics in `drop` are left out.
    Returns whether any message moved."""
    sensors = {f"/{topic}" for _, _, topic in contract.SENSOR_TOPICS}
    with AnyReader([out]) as reader:
        messages = [(c, raw) for c, _, raw in reader.messages() if c.topic not in drop]
        step, keys, places = -1, [], {}
        for i, (connection, raw) in enumerate(messages):
            if connection.topic in sensors:
                stamp = cdr.stamp_ns(raw) // bags.STEP_NS
                if stamp > step:
                    step = stamp
                    places[step] = {"first_sensor": i}
                places[step]["last_sensor"] = i
            elif connection.topic == f"/{contract.REWARD}":
                places[step]["reward"] = i
            keys.append((step, i))
        for i, (connection, _) in enumerate(messages):
            keys[i] = moves(connection.topic.lstrip("/"), keys[i][0], places.__getitem__) or keys[i]
        with bags.BagWriter(copy) as writer:
            connections = {
                c.topic: writer.add_topic(c.topic, c.msgtype)
                for c in reader.connections
                if c.topic not in drop
            }
            order = sorted(range(len(messages)), key=keys.__getitem__)
            for t, i in enumerate(order, start=1):
                connection, raw = messages[i]
                writer.write(connections[connection.topic], t, raw)
    return order != sorted(order)


def assert_same_transitions(a: bags.Transitions, b: bags.Transitions) -> None:
    assert a.skipped == b.skipped == 0
    for name in bags.Transitions.ARRAYS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name


def test_applied_efforts_pair_each_action_by_its_stamp(recording, tmp_path):
    """The sim stamps the efforts it stepped with, so the commands are not needed: without
    them, with step 30-35's applied efforts heard before their observation's first sensor
    message and step 50's after the next step's reward, the export is the one in step order."""
    out, _, _ = recording

    def moves(topic, step, at):
        if topic == contract.APPLIED and 30 <= step <= 35:
            return (step, at(step)["first_sensor"] - 0.5)
        if topic == contract.APPLIED and step == 50:
            return (step + 1, at(step + 1)["reward"] + 0.5)
        return None

    copy = tmp_path / "heard_out_of_step"
    assert heard_out_of_step(out, copy, moves, drop=frozenset({f"/{contract.COMMANDS}"}))
    assert_same_transitions(bags.transitions(copy), bags.transitions(out))


def test_commands_and_rewards_the_recorder_heard_out_of_step_still_pair(recording, tmp_path):
    """A bag without applied efforts (recorded before the sim sent them) pairs the commands by
    the windows they were heard in, which the recorder hears in its own order (seen in
    recordings under load): the commands answering steps 20-25 each after the next step's
    reward (the topic fell behind, then two in step 26's window), step 40's answer before its
    last contact message, step 60's reward before its first sensor message. The export is the
    one in step order, and the stamped one."""
    out, _, _ = recording

    def moves(topic, step, at):
        if topic == contract.COMMANDS and 20 <= step <= 25:
            return (step + 1, at(step + 1)["reward"] + 0.5)
        if topic == contract.COMMANDS and step == 40:
            return (step, at(step)["last_sensor"] - 0.5)
        if topic == contract.REWARD and step == 60:
            return (step - 1, at(step - 1)["reward"] + 0.25)
        return None

    copy = tmp_path / "heard_out_of_step"
    assert heard_out_of_step(out, copy, moves, drop=frozenset({f"/{contract.APPLIED}"}))
    assert_same_transitions(bags.transitions(copy), bags.transitions(out))


@pytest.mark.slow
@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_sim_time_bags_log_each_message_at_the_sim_time_it_carries(ros, tmp_path, storage):
    """Stamped messages at their stamp, /clock at its value, reward and commands at the latest
    of those; the bag order still pairs every step (ties keep the order of arrival)."""
    out = tmp_path / "sim_time"
    sim, published = record_run(ros, out, episodes=1, storage=storage, use_sim_time=True)
    info = bags.info(out)
    assert info.log_time == bags.SIM_TIME
    # Step 1, or 0 for a robot_description (latched, no stamp) that came first: never 1 ns.
    assert info.start_ns in (0, bags.STEP_NS)
    assert info.end_ns == sim.physics_steps * bags.STEP_NS
    latest, counts = 0, Counter()
    with AnyReader([out]) as reader:
        for connection, t, raw in reader.messages():
            counts[connection.topic] += 1
            msg = reader.deserialize(raw, connection.msgtype)
            if bags.starts_with_stamp(connection.msgtype):
                stamp = msg.clock if connection.topic == "/clock" else msg.header.stamp
                assert t == contract.stamp_ns(stamp), connection.topic
                latest = t
            else:
                assert t == latest, connection.topic
    assert counts == published
    (row,) = bags.episodes(out).rows
    result = bags.transitions(out)
    assert result.skipped == 0 and len(result) == row.steps == sim.physics_steps - 2
    assert result.reward.sum() == pytest.approx(row.episode_return, abs=1e-9)
    assert bags.step_coverage(out) == (bags.StepCoverage("", sim.physics_steps, ()),)


@pytest.mark.slow
def test_episodes_and_the_cli(recording, tmp_path, capsys):
    out, _, _ = recording
    report = bags.episodes(out)
    # The same policy and seed in the in-process env, by the same lockstep protocol.
    expected = evaluate(load_act("random", seed=0), len(report.rows), seed=SEED)
    assert [(r.steps, r.outcome) for r in report.rows] == list(
        zip(expected.steps, expected.outcomes)
    )
    assert [r.index for r in report.rows] == list(range(len(report.rows)))
    assert all(r.seed == SEED for r in report.rows)
    assert cli.main(["bag", "episodes", str(out)]) == 0
    text = capsys.readouterr().out
    assert f"{len(report.rows)} episodes, {sum(expected.steps)} steps" in text

    assert cli.main(["bag", "info", str(out)]) == 0
    assert "Topic information: " in capsys.readouterr().out
    assert cli.main(["bag", "plot", str(out), str(tmp_path / "run.png"), "--episode", "1"]) == 0
    assert (tmp_path / "run.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert cli.main(["bag", "export", str(out), str(tmp_path / "t.npz")]) == 0
    exported = f"{sum(expected.steps)} transitions, {len(report.rows)} episode ends"
    assert exported in capsys.readouterr().out


def test_user_errors_are_one_line(recording, tmp_path, capsys):
    out, _, _ = recording
    (tmp_path / "t.npz").write_bytes(b"")
    (tmp_path / "t.npz.gif").write_bytes(b"")
    for argv in (
        ["bag", "info", str(tmp_path / "missing")],
        ["bag", "episodes", str(tmp_path)],  # a folder, but no bag
        ["bag", "export", str(out), str(tmp_path / "t.npz")],  # output exists
        ["bag", "plot", str(out), str(tmp_path / "p.png"), "--episode", "9"],
        ["bag", "reindex", str(out)],  # has its metadata
        ["bag", "render", str(out), str(tmp_path / "r.gif"), "--episode", "9"],
        ["bag", "render", str(out), str(tmp_path / "t.npz")],  # t.npz.gif exists
        ["bag", "render", str(out), str(tmp_path / "e.gif"), "--every", "0"],
    ):
        assert cli.main(argv) == 1, argv
        err = capsys.readouterr().err
        assert err.startswith("error: ") and err.count("\n") == 1, err
    with pytest.raises(bags.BagError, match="exists already"):
        bags.BagWriter(out)
    assert bag_cli.__doc__


@pytest.mark.slow
def test_reindex_rebuilds_the_metadata_of_a_bag_left_without_one(recording, tmp_path):
    out, _, published = recording
    copy = tmp_path / out.name
    shutil.copytree(out, copy)
    (copy / "metadata.yaml").unlink()
    with pytest.raises(bags.BagError, match="reindex"):
        bags.info(copy)
    info = bags.reindex(copy)
    assert {t.name: t.count for t in info.topics if t.count} == dict(published)
    assert info.start_ns == bags.info(out).start_ns
    assert bags.transitions(copy).reward.tolist() == bags.transitions(out).reward.tolist()
    assert sorted(p.name for p in copy.iterdir()) == ["metadata.yaml", f"{out.name}.mcap"]


@pytest.mark.slow
def test_sqlite3_storage_with_compression(ros, tmp_path):
    out = tmp_path / "run_db3"
    sim, published = record_run(ros, out, episodes=1, storage="sqlite3", compression="zstd")
    info = bags.info(out)
    assert info.storage_id == "sqlite3" and info.files == (f"{out.name}.db3",)
    assert info.compression == "zstd"
    assert {t.name: t.count for t in info.topics if t.count} == dict(published)
    with AnyReader([out]) as reader:
        counts = Counter(c.topic for c, _, _ in reader.messages())
    assert counts == published
    result = bags.transitions(out)
    assert len(result) == sim.physics_steps - 2  # two reset observations: no transition
    assert result.terminated.sum() == 1


@pytest.mark.slow
def test_split_by_size_rolls_over_into_complete_bags(ros, tmp_path):
    out = tmp_path / "split"
    _, published = record_run(ros, out, episodes=1, split_size=15_000)
    parts = [out, *sorted(tmp_path.glob("split_*"), key=lambda p: int(p.name.split("_")[1]))]
    assert len(parts) >= 3
    total = Counter()
    for part in parts:
        info = bags.info(part)  # each split a complete bag, with metadata and index
        total.update({t.name: t.count for t in info.topics})
    assert +total == published


def test_writer_and_reindex_of_a_cut_off_mcap_file(tmp_path):
    """What a SIGKILL leaves: flushed chunks, the last one cut off, no summary, no metadata."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    float64 = store.types["std_msgs/msg/Float64"]
    out = tmp_path / "cut"
    writer = bags.BagWriter(out).open()
    connection = writer.add_topic("/reward", "std_msgs/msg/Float64")
    file, sizes = out / "cut.mcap", []
    for i in range(1000):
        data = bytes(store.serialize_cdr(float64(float(i)), float64.__msgtype__))
        writer.write(connection, 1000 + i, data)
        if i in (599, 999):
            writer.flush()
            sizes.append(file.stat().st_size)
    killed = tmp_path / "killed"
    killed.mkdir()
    (killed / "killed.mcap").write_bytes(file.read_bytes()[: sum(sizes) // 2])  # mid-chunk
    writer.close()
    info = bags.reindex(killed)
    assert info.count("/reward") == 600 and info.start_ns == 1000
    with AnyReader([killed]) as reader:
        values = [reader.deserialize(raw, c.msgtype).data for c, _, raw in reader.messages()]
    assert values == [float(i) for i in range(600)]


def test_reindex_of_a_sqlite3_bag_killed_mid_transaction(tmp_path):
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    float64 = store.types["std_msgs/msg/Float64"]
    out = tmp_path / "cut"
    writer = bags.BagWriter(out, storage="sqlite3").open()
    connection = writer.add_topic("/reward", "std_msgs/msg/Float64")
    for i in range(1000):
        writer.write(
            connection,
            1000 + i,
            bytes(store.serialize_cdr(float64(float(i)), "std_msgs/msg/Float64")),
        )
        if i == 599:
            writer.flush()  # committed
    writer._drain()  # the other 400 inserted, not committed: what a kill leaves behind
    killed = tmp_path / "killed"
    killed.mkdir()
    (killed / "killed.db3").write_bytes((out / "cut.db3").read_bytes())
    writer.close()
    info = bags.reindex(killed)
    assert info.storage_id == "sqlite3" and info.count("/reward") == 600


# Render


def gif_frames(path: Path) -> int:
    with Image.open(path) as gif:
        return gif.n_frames


def episode_data(out: Path, row: bags.EpisodeRow) -> tuple[np.ndarray, np.ndarray]:
    result = bags.transitions(out)
    steps = (result.stamp > row.start_ns) & (result.stamp <= row.end_ns)
    return result.action[steps], result.reward[steps]


@pytest.mark.slow
def test_render_gifs_of_recorded_episodes(recording, tmp_path, capsys):
    out, _, _ = recording
    rows = bags.episodes(out).rows
    target = tmp_path / "e0.gif"
    frames = bags.render_bag_episode(out, target)
    assert frames == render.frame_count(rows[0].steps, 2) == gif_frames(target)
    with Image.open(target) as gif:
        assert gif.size == (300, 200) and gif.info["duration"] == 40
    # Episode 0 is what render_episode draws of its actions from reset(seed=seed).
    actions, _ = episode_data(out, rows[0])
    render.render_episode(actions, rows[0].seed, out_path=tmp_path / "direct.gif")
    assert target.read_bytes() == (tmp_path / "direct.gif").read_bytes()

    # Episode 1 continues the env of episode 0: its actions alone, from a fresh
    # reset(seed=seed), give other rewards, so the replay has to play episode 0 first.
    actions, recorded = episode_data(out, rows[1])
    env = make_env()
    env.reset(seed=rows[1].seed)
    fresh, _, _ = render.play(env, actions)
    env.close()
    n = min(len(fresh), len(recorded))
    assert np.abs(np.array(fresh[:n]) - recorded[:n]).max() > 1e-3
    argv = ["bag", "render", str(out), str(tmp_path / "e1"), "--episode", "1", "--every", "3"]
    assert cli.main([*argv, "--scale", "0.25"]) == 0
    expected = render.frame_count(rows[1].steps, 3)
    assert capsys.readouterr().out == f"episode 1: {expected} frames -> {tmp_path / 'e1.gif'}\n"
    with Image.open(tmp_path / "e1.gif") as gif:
        assert gif.n_frames == expected and gif.size == (150, 100)
    assert cli.main([*argv, "--overwrite"]) == 0
    assert gif_frames(tmp_path / "e1.gif") == expected


def test_render_refuses_a_replay_that_differs_from_the_bag(recording, tmp_path, monkeypatch):
    out, _, _ = recording
    report = bags.episodes(out)
    result = bags.transitions(out)
    result.action[10] = -result.action[10]  # step 11 of episode 0 took another action
    monkeypatch.setattr(bags.rendering, "transitions", lambda *args: result)
    with pytest.raises(bags.BagError, match=r"^episode 0 of .* does not replay: step \d+ gives"):
        bags.render_bag_episode(out, tmp_path / "e1.gif", episode=1)
    monkeypatch.undo()

    other_seed = [dataclasses.replace(r, seed=r.seed + 1) for r in report.rows]
    moved = bags.EpisodeReport(report.namespace, tuple(other_seed))
    monkeypatch.setattr(bags.rendering, "episodes", lambda *args: moved)
    with pytest.raises(bags.BagError, match="since the sim was seeded"):
        bags.render_bag_episode(out, tmp_path / "e0.gif")
    assert not (tmp_path / "e0.gif").exists() and not (tmp_path / "e1.gif").exists()


@pytest.mark.slow
def test_render_finds_hardcore_and_reseeds_the_bag_does_not_show(ros, tmp_path):
    """Setting the seed to its own value reseeds (a fresh hardcore world) at the next reset."""
    out = tmp_path / "hard"
    record_run(
        ros,
        out,
        episodes=2,
        sim_params={"hardcore": True},
        on_sim=lambda sim: sim.set_parameters([Parameter("seed", value=SEED)]),
    )
    rows = bags.episodes(out).rows
    assert [r.seed for r in rows[:2]] == [SEED, SEED]
    frames = bags.render_bag_episode(out, tmp_path / "e1.gif", episode=1)
    assert frames == render.frame_count(rows[1].steps) == gif_frames(tmp_path / "e1.gif")
    actions, _ = episode_data(out, rows[1])
    render.render_episode(actions, SEED, hardcore=True, out_path=tmp_path / "direct.gif")
    assert (tmp_path / "e1.gif").read_bytes() == (tmp_path / "direct.gif").read_bytes()


def test_an_exported_bag_fills_the_td3_replay_buffer(recording, tmp_path):
    from walker_ros.learning.td3.td3 import TD3
    from walker_ros.learning.td3.training import load_dataset

    out, _, _ = recording
    target, result = bags.export(out, tmp_path / "transitions")
    agent = TD3(24, 4)
    assert load_dataset(agent, target) == len(result) == agent.buffer.size
    np.testing.assert_array_equal(agent.buffer.actions[: len(result)].numpy(), result.action)
