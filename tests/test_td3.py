"""The TD3 update at the floor: the twin critics as one module, the compiled update, the
device and compile choices, and checkpoints that resume across the change."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn
from torch.nn import functional as F

from walker_ros.errors import ModelError
from walker_ros.learning.common import hardware
from walker_ros.learning.common.hardware import choose_compile, choose_device
from walker_ros.learning.td3.td3 import TD3, ReplayBuffer, TD3Config, TwinCritic
from walker_ros.learning.td3.training import TrainConfig, train_td3

DATA = Path(__file__).parent / "data"


def filled(seed: int = 3, n: int = 2_000, **config) -> TD3:
    """A small learner whose buffer holds `n` random transitions."""
    cfg = TD3Config(hidden=(32, 32), batch_size=64, learning_starts=0, **config)
    agent = TD3(24, 4, cfg, seed=seed)
    rng = np.random.default_rng(0)
    agent.buffer.add_many(
        rng.normal(size=(n, 24)),
        rng.uniform(-1, 1, (n, 4)),
        rng.normal(size=n),
        rng.normal(size=(n, 24)),
        rng.random(n) < 0.05,
    )
    return agent


def params(agent: TD3) -> list[torch.Tensor]:
    nets = (agent.actor, agent.critic, agent.actor_target, agent.critic_target)
    return [p.detach().clone() for net in nets for p in net.parameters()]


@pytest.mark.parametrize("layer_norm", [False, True], ids=["plain", "layer_norm"])
def test_the_twin_critic_computes_what_two_separate_critics_do(layer_norm):
    twin = TwinCritic(24, 4, (32, 16), layer_norm)
    obs, act = torch.randn(50, 24), torch.rand(50, 4) * 2 - 1
    both = twin(obs, act)

    def hidden(x, state, layer):
        h = F.linear(x, state[f"{layer}.weight"], state[f"{layer}.bias"])
        if layer_norm:
            h = nn.LayerNorm(h.shape[-1], elementwise_affine=False)(h)
        return F.relu(h)

    for i, state in enumerate(twin.pair_state()):
        h = hidden(hidden(torch.cat([obs, act], dim=1), state, "fc1"), state, "fc2")
        torch.testing.assert_close(both[i], F.linear(h, state["out.weight"], state["out.bias"]))
    torch.testing.assert_close(twin.q1(obs, act), both[0])
    assert len(list(twin.parameters())) == 6  # a layer norm without learned scale or shift


def test_a_checkpoint_resumes_only_with_the_layer_norm_it_learned_with():
    plain = filled()
    plain.update()
    state = plain.training_state()
    with pytest.raises(ModelError, match="resume with layer_norm:=false"):
        TD3(24, 4, dataclasses.replace(plain.config, layer_norm=True)).load_training_state(state)
    config = json.loads(state["config"])
    del config["layer_norm"]  # as files from before the setting: plain critics
    TD3(24, 4, plain.config).load_training_state(state | {"config": json.dumps(config)})


def test_a_checkpoint_from_before_the_twin_critic_resumes_where_it_stopped():
    """Written by the separate-critics TD3 after 21 updates, with the losses of its next 6:
    loaded now, the learner goes on to the same losses."""
    state = torch.load(DATA / "td3_checkpoint_before_twin_critic.pt", weights_only=True)
    config = json.loads(state["config"])
    config["hidden"] = tuple(config["hidden"])
    agent = TD3(24, 4, TD3Config(**config), seed=99)  # the seed is in the checkpoint's RNG
    agent.load_training_state(state)
    for expected, losses in zip(state["next_losses"], (agent.update() for _ in range(6))):
        assert losses["critic_loss"].item() == pytest.approx(expected[0].item(), rel=1e-5)
        if "actor_loss" in losses:
            assert losses["actor_loss"].item() == pytest.approx(expected[1].item(), rel=1e-5)
    written = agent.training_state()  # and it writes the same layout back
    assert written.keys() >= {"critic1", "critic2", "critic1_target", "critic2_target"}
    assert written["critic1"].keys() == state["critic1"].keys()
    optimizer = written["critic_optimizer"]
    assert sorted(optimizer["state"]) == sorted(state["critic_optimizer"]["state"])
    assert optimizer["param_groups"][0]["params"] == list(range(12))


def test_a_resumed_learner_goes_on_exactly_as_one_that_never_stopped():
    going_on, resumed = filled(), filled(seed=7)
    for _ in range(5):
        going_on.update()
    resumed.load_training_state(going_on.training_state())
    for _ in range(5):
        assert going_on.update()["critic_loss"] == resumed.update()["critic_loss"]
    assert all(torch.equal(a, b) for a, b in zip(params(going_on), params(resumed)))


def test_transitions_added_together_are_those_added_one_at_a_time_around_the_ring():
    rng = np.random.default_rng(2)
    rows = [rng.normal(size=(23, k)) for k in (3, 2, 1, 3, 1)]
    one, many = (ReplayBuffer(3, 2, 10, torch.Generator()) for _ in range(2))
    for i in range(23):
        one.add(rows[0][i], rows[1][i], rows[2][i, 0], rows[3][i], rows[4][i, 0] > 0)
    many.add_many(rows[0][:4], rows[1][:4], rows[2][:4], rows[3][:4], rows[4][:4] > 0)
    many.add_many(rows[0][4:], rows[1][4:], rows[2][4:], rows[3][4:], rows[4][4:] > 0)
    assert (one.size, one.pos) == (many.size, many.pos) == (10, 3)
    assert torch.equal(one.table, many.table)
    assert torch.equal(many.rewards[2, 0], torch.tensor(rows[2][22, 0], dtype=torch.float32))


def stream_buffer(capacity: int) -> ReplayBuffer:
    """Rows 0-4: episode A (terminates at row 2) then episode B; row 5 starts episode C
    (its obs is not row 4's next obs: a truncation, or another env's stream). obs of step t
    is [t], reward t + 1."""
    buffer = ReplayBuffer(1, 1, capacity, torch.Generator())
    starts = {0: 0.0, 3: 10.0, 5: 20.0}  # row: the episode's first observation
    obs = 0.0
    for t in range(7):
        obs = starts.get(t, obs)
        buffer.add([obs], [0.0], t + 1.0, [obs + 1.0], t == 2)
        obs += 1.0
    return buffer


def test_n_step_targets_sum_the_rewards_of_one_stream_up_to_its_end():
    gamma = 0.5
    obs, _, rewards, next_obs, continues = stream_buffer(10).n_step_batch(torch.arange(7), 3, gamma)
    assert obs[:, 0].tolist() == [0, 1, 2, 10, 11, 20, 21]
    # row 0: 1 + .5*2 + .25*3, ending in row 2's terminal step; row 3: 4 + .5*5, as row 5 is
    # another stream; row 5: 6 + .5*7, the newest row
    assert rewards[:, 0].tolist() == [2.75, 3.5, 3.0, 6.5, 5.0, 9.5, 7.0]
    assert next_obs[:, 0].tolist() == [3, 3, 3, 12, 12, 22, 22]
    assert continues[:, 0].tolist() == [0.0, 0.0, 0.0, 0.25, 0.5, 0.25, 0.5]


def test_n_step_targets_follow_the_ring_and_stop_at_its_newest_row():
    ring = stream_buffer(5)  # rows 5 and 6 overwrote rows 0 and 1: the oldest is row 2
    _, _, rewards, next_obs, continues = ring.n_step_batch(torch.tensor([2, 3, 4, 0, 1]), 3, 0.5)
    assert rewards[:, 0].tolist() == [3.0, 6.5, 5.0, 9.5, 7.0]  # rows 2, 3, 4, 5, 6
    assert next_obs[:, 0].tolist() == [3, 12, 12, 22, 22]
    assert continues[:, 0].tolist() == [0.0, 0.25, 0.5, 0.25, 0.5]


@pytest.mark.parametrize("capacity", [5, 10, 3])
def test_a_saved_ring_resumes_into_any_capacity_oldest_first(capacity):
    ring = stream_buffer(5)  # rows 0-1 hold steps 5-6, rows 2-4 steps 2-4
    resumed = ReplayBuffer(1, 1, capacity, torch.Generator())
    resumed.load_state_dict(ring.state_dict())
    if capacity == 5:  # the same ring, row for row
        assert (resumed.size, resumed.pos) == (5, 2) and torch.equal(resumed.table, ring.table)
        return
    kept = [2, 10, 11, 20, 21][-capacity:]  # the steps' observations, oldest first
    assert resumed.obs[: len(kept), 0].tolist() == kept
    assert (resumed.size, resumed.pos) == (len(kept), len(kept) % capacity)
    resumed.add([22.0], [0.0], 8.0, [23.0], False)  # step 7 goes on from the newest, step 6
    _, _, rewards, next_obs, _ = resumed.n_step_batch(torch.tensor([len(kept) - 2]), 3, 0.5)
    assert (rewards.item(), next_obs.item()) == (6 + 0.5 * 7 + 0.25 * 8, 23.0)


def test_one_step_targets_are_the_n_step_targets_of_n_1():
    buffer = stream_buffer(10)
    one = buffer.n_step_batch(torch.arange(7), 1, 0.98)
    rows = buffer.table[torch.arange(7)].split(buffer.widths, dim=1)
    for a, b in zip(one, (*rows[:4], 0.98 * (1.0 - rows[4]))):
        assert torch.equal(a, b)


@pytest.mark.slow
@pytest.mark.parametrize(
    "config",
    [{}, {"critic_warmup": 3}, {"layer_norm": True}],
    ids=["plain", "critic_warmup", "layer_norm"],
)
def test_the_compiled_update_does_what_the_eager_one_does(config):
    eager, compiled = filled(**config), filled(**config)
    compiled.compile()
    first = eager.update(), compiled.update()
    assert first[0]["critic_loss"].item() == pytest.approx(first[1]["critic_loss"].item(), 1e-6)
    for a, b in zip(params(eager), params(compiled)):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    for _ in range(20):
        losses = eager.update(), compiled.update()
        for name, value in losses[0].items():
            assert losses[1][name].item() == pytest.approx(value.item(), rel=1e-3, abs=1e-4)
    # Adam moves a weight whose gradient is ~0 by about lr whichever its sign: rounding
    # apart, the weights stay within a few steps of each other
    lr = eager.config.critic_lr
    assert max((a - b).abs().max().item() for a, b in zip(params(eager), params(compiled))) < lr
    assert compiled.training_state()["critic_optimizer"]["state"][0]["step"] == 21


def test_compiling_is_asked_for_and_needs_a_cpp_compiler(monkeypatch):
    monkeypatch.setattr(hardware, "cpp_compiler", lambda: "/usr/bin/g++")
    assert choose_compile(True)[0] and not choose_compile(False)[0]
    monkeypatch.setattr(hardware, "cpp_compiler", lambda: None)
    compiled, reason = choose_compile(True)
    assert not compiled and "no C++ compiler" in reason


def test_the_compiler_is_found_by_name_or_from_cxx(monkeypatch, tmp_path):
    monkeypatch.setenv("CXX", str(tmp_path / "no-such-compiler"))
    assert hardware.cpp_compiler() is None
    monkeypatch.delenv("CXX")
    monkeypatch.setenv("PATH", str(tmp_path))
    assert hardware.cpp_compiler() is None
    (tmp_path / "clang++").write_text("#!/bin/sh\n")
    (tmp_path / "clang++").chmod(0o755)
    assert hardware.cpp_compiler() == str(tmp_path / "clang++")


def test_the_device_is_the_gpu_when_there_is_one_and_a_bad_name_is_refused():
    expected = "cuda" if torch.cuda.is_available() else "cpu"
    assert choose_device("auto").type == expected
    assert choose_device("cpu") == torch.device("cpu")
    with pytest.raises(ValueError, match="device must be"):
        choose_device("tpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="no CUDA GPU"):
            choose_device("cuda")


def train(tmp_path: Path, **config) -> tuple[list[str], dict]:
    lines: list[str] = []
    cfg = TrainConfig(
        total_steps=300, out_dir=str(tmp_path), eval_interval=0, collect_in_worker=False, **config
    )
    from walker_ros.learning.common.collection import EnvSpec

    train_td3(EnvSpec(), cfg, TD3Config(hidden=(16, 16), learning_starts=200), log=lines.append)
    return lines, json.loads((tmp_path / "config.json").read_text())


def test_the_run_record_says_where_and_how_it_learned(tmp_path):
    lines, record = train(tmp_path, device="cpu")
    assert record["compiled"] is False and record["device"] == "cpu" and record["device_name"]
    assert "updates eager (compile:=true compiles them)" in lines


def test_a_compile_that_fails_leaves_the_run_learning_eager(tmp_path, monkeypatch):
    def broken(self, *batch):
        raise RuntimeError("InductorError: no C++ compiler works\nmore detail")

    monkeypatch.setattr(TD3, "compile", lambda self: setattr(self, "_critic_step", broken))
    monkeypatch.setattr(hardware, "cpp_compiler", lambda: "/usr/bin/g++")
    lines, _record = train(tmp_path, compile=True)
    assert json.loads((tmp_path / "config.json").read_text())["compiled"] is False
    failed = [line for line in lines if "compiling failed" in line]
    assert failed == [
        "compiling failed (RuntimeError: InductorError: no C++ compiler works): updates eager"
    ]
    assert (tmp_path / "final.pt").is_file()


@pytest.mark.skipif(not torch.cuda.is_available(), reason="torch sees no CUDA GPU here")
def test_a_learner_on_the_gpu_writes_files_the_cpu_reads(tmp_path):
    _lines, record = train(tmp_path, device="cuda")
    assert record["device"].startswith("cuda")
    assert TD3.load_policy(tmp_path / "final.pt").actor.fc1.weight.device.type == "cpu"
