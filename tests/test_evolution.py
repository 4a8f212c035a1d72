"""Neuroevolution (walker_ros.learning.evolution): both methods learn, a generation is a pure
function of the state before it, runs resume to the uninterrupted result, and the deployed
file loads as `load_act("ga", ...)` and nothing else does."""

from __future__ import annotations

import csv
import dataclasses
import statistics

import numpy as np
import pytest
from tiny_runs import tiny_params

from walker_ros.deployment.models import model_path
from walker_ros.deployment.policies import load_act
from walker_ros.errors import ModelError
from walker_ros.evaluation.evaluate import evaluate
from walker_ros.evaluation.fanout import Fanout
from walker_ros.learning.common.collection import EnvSpec
from walker_ros.learning.evolution.evolution import (
    Evolution,
    EvolutionConfig,
    EvolvedPolicy,
    TanhNet,
    centred_ranks,
    play,
)
from walker_ros.learning.evolution.training import train_evolution
from walker_ros.nodes.spin import StartupError
from walker_ros.nodes.trainer import TrainerNode

TINY = dict(population=6, hidden=(8,), stall_steps=20, eval_interval=2, eval_episodes=1)


def tiny(method: str, **extra) -> EvolutionConfig:
    return EvolutionConfig(method=method, **{**TINY, "elite": 2, **extra})


def toward(target: np.ndarray):
    """A fitness without an env: minus the squared distance to `target` (no env steps)."""
    return lambda candidates, seeds: (-((candidates - target) ** 2).sum(axis=1), 0)


@pytest.mark.parametrize("method", ["ga", "es"])
def test_each_method_climbs_a_fitness(method):
    config = dataclasses.replace(tiny(method, population=32, sigma=0.05), learning_rate=0.05)
    evolution = Evolution(config)
    target = np.full(evolution.net.size, 0.3, dtype=np.float32)
    fitness = toward(target)
    first = fitness(evolution.shipped[None], [])[0][0]
    for _ in range(60):
        evolution.step(fitness)
    last = fitness(evolution.shipped[None], [])[0][0]
    assert last > 0.5 * first  # fitness is negative: its distance more than halved


def test_the_ga_keeps_its_elite_and_mutates_the_rest():
    config = tiny("ga")
    evolution = Evolution(config)
    candidates = evolution.candidates().copy()
    fitness = np.arange(len(candidates), dtype=float)  # the last candidates are the fittest
    evolution.step(lambda c, s: (fitness, 0))
    elite = candidates[[5, 4]]
    assert np.array_equal(evolution.population[:2], elite)
    assert np.array_equal(evolution.shipped, candidates[5])
    children = evolution.population[2:]
    distances = np.abs(children[:, None] - elite[None]).max(axis=2).min(axis=1)
    assert (distances > 0).all() and (distances < 10 * config.sigma).all()


def test_a_reevaluation_chooses_the_elite_by_the_mean_over_all_episodes():
    config = tiny("ga", episodes=1, reevaluate=3, reevaluate_episodes=3)
    evolution = Evolution(config)
    candidates = evolution.candidates().copy()
    calls = []

    def fitness(c, seeds):
        calls.append((len(c), seeds))
        if len(calls) == 1:  # the generation: candidate 5 looks best, then 4, then 3
            return np.arange(len(c), dtype=float), 10
        return np.array([-10.0, 4.0, 4.5]), 30  # again (5, 4, 3): 5 was lucky

    generation = evolution.step(fitness)
    assert calls[1][0] == 3 and len(calls[1][1]) == 3
    assert not set(calls[1][1]) & set(calls[0][1])  # terrain of their own
    # Means over 4 episodes: 5 -> (5 - 30) / 4, 4 -> (4 + 12) / 4 = 4, 3 -> (3 + 13.5) / 4
    assert np.array_equal(evolution.population[:2], candidates[[3, 4]])
    assert generation.shipped_fitness == pytest.approx(16.5 / 4)
    assert evolution.env_steps == 40


def test_a_reevaluation_of_fewer_than_the_elite_is_refused():
    with pytest.raises(ValueError, match="reevaluate must be 0 or from elite"):
        tiny("ga", reevaluate=1)


def test_es_moves_its_centre_towards_the_fitter_side_of_each_pair():
    evolution = Evolution(tiny("es", population=2))
    centre = evolution.centre.copy()
    plus, minus = evolution.candidates()
    evolution.step(lambda c, s: (np.array([1.0, 0.0]), 0))  # + fitter than -
    assert np.dot(evolution.centre - centre, plus - minus) > 0


def test_centred_ranks_span_minus_a_half_to_a_half():
    assert centred_ranks(np.array([5.0, -1.0, 2.0])).tolist() == [0.5, -0.5, 0.0]


def test_a_robot_that_stands_still_ends_its_episode_after_the_stall_steps():
    evolution = Evolution(EvolutionConfig())  # its first network stands, shuffling in place
    stands = evolution.shipped[None]
    _, steps = play(EnvSpec(), evolution.net, stands, [3], stall_steps=0)
    assert steps == 1600  # the time limit
    # Its last 0.5 m of progress came at the same step: each run ends its stall steps later.
    ends = [play(EnvSpec(), evolution.net, stands, [3], stall_steps=n)[1] for n in (40, 100)]
    assert ends[0] - 40 == ends[1] - 100 < 100


def test_a_fall_reward_replaces_the_fall_only():
    net = TanhNet(24, 4, ())
    falls = np.zeros((1, net.size), dtype=np.float32)
    falls[0, -4:] = [1.0, 1.0, -1.0, -1.0]  # constant torques (biases): the walker tips over
    kept, steps = play(EnvSpec(), net, falls, [3])
    changed, again = play(EnvSpec(), net, falls, [3], fall_reward=-10.0)
    assert steps == again < 1600
    assert changed[0] - kept[0] == pytest.approx(90.0)


@pytest.mark.slow
@pytest.mark.parametrize(
    "method, extra, asks",  # asks: a generation's (before it, after each candidate played)
    [("ga", {}, 7), ("es", {}, 7), ("ga", {"reevaluate": 3, "reevaluate_episodes": 1}, 10)],
    ids=["ga", "es", "ga-reevaluated"],
)
def test_a_stopped_run_resumes_to_the_uninterrupted_population(tmp_path, method, extra, asks):
    config = tiny(method, generations=3, **extra)
    whole = train_evolution(config, tmp_path / "whole", log=lambda _: None)
    asked = []

    def mid_generation_1() -> bool:
        asked.append(1)
        return len(asked) > asks + 3  # after candidate 2 of generation 1

    part = train_evolution(
        config, tmp_path / "part", log=lambda _: None, should_stop=mid_generation_1
    )
    assert part.generation == 1
    with (tmp_path / "part" / "generations.csv").open() as f:
        assert [int(r["generation"]) for r in csv.DictReader(f)] == [0]
    resumed = train_evolution(config, tmp_path / "part", log=lambda _: None)
    for key, value in whole.state().items():
        assert np.array_equal(resumed.state()[key], value), key
    with (tmp_path / "part" / "generations.csv").open() as f:
        logged = list(csv.DictReader(f))
    assert [int(r["generation"]) for r in logged] == [0, 1, 2]
    walls = [float(r["wall_s"]) for r in logged]
    assert walls == sorted(walls)  # the run's training time counts on across its processes
    record = EvolvedPolicy.record(tmp_path / "part" / "final.npz")
    assert record == {"generation": 2, "env_steps": whole.env_steps}


def test_a_checkpoint_of_another_method_is_one_error(tmp_path):
    train_evolution(tiny("ga", generations=1), tmp_path, log=lambda _: None)
    with pytest.raises(ModelError, match="checkpoint's method is ga, this run's es"):
        train_evolution(tiny("es", generations=2), tmp_path, log=lambda _: None)


@pytest.mark.slow
def test_the_saved_policy_acts_as_the_network_and_loads_as_the_ga_policy(tmp_path):
    evolution = Evolution(tiny("es"))
    policy = EvolvedPolicy(evolution.net, evolution.shipped)
    policy.save(tmp_path / "ga.npz", generation=0)
    act = load_act("ga", tmp_path / "ga.npz")
    obs = np.random.default_rng(0).standard_normal(24).astype(np.float32)
    assert np.array_equal(act(obs), policy(obs))
    assert evaluate(act, 2, seed=5).returns == evaluate(policy, 2, seed=5).returns


@pytest.mark.parametrize("other", [("td3", "nominal"), ("qlearning", "nominal")])
def test_another_learners_model_is_one_error_line(other):
    path = model_path(*other)
    with pytest.raises(ModelError, match="not a walker_ros evolved \\(ga\\) policy") as err:
        load_act("ga", path)
    assert str(path) in str(err.value) and "\n" not in str(err.value)


@pytest.mark.slow
def test_the_serial_population_equals_the_one_played_on_a_local_ray(tmp_path, monkeypatch):
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    config = tiny("es", generations=2, eval_interval=0)
    serial = train_evolution(config, tmp_path / "serial", log=lambda _: None)
    logged = []
    with Fanout(2) as fan:
        on_ray = train_evolution(config, tmp_path / "ray", fan, log=logged.append)
    assert logged == ["generation 0: candidates per node 127.0.0.1:6"]
    assert np.array_equal(serial.centre, on_ray.centre)
    with (tmp_path / "ray" / "generations.csv").open() as f:
        assert [r["nodes"] for r in csv.DictReader(f)] == ["127.0.0.1:6"] * 2


def ga_params(out, **extra):
    return tiny_params("ga", out, **extra)


@pytest.mark.slow
def test_the_trainer_evolves_logs_and_writes_a_loadable_model(ros, tmp_path):
    published = []
    trainer = ros.add(TrainerNode, parameter_overrides=ga_params(tmp_path / "ga"))
    trainer.publish_progress = published.append
    model = trainer.train(lambda: False)
    assert model == tmp_path / "ga" / "model.npz"
    assert load_act("ga", model)(np.zeros(24, dtype=np.float32)).shape == (4,)
    assert [row["generation"] for row in published] == [0, 1]
    for name in ("generations.csv", "evals.csv", "checkpoint.npz", "best.npz", "final.npz"):
        assert (tmp_path / "ga" / name).exists(), name


def test_settings_no_run_can_take_are_start_up_errors(ros, tmp_path):
    with pytest.raises(StartupError, match="elite must be at least 1 and below the population"):
        ros.add(TrainerNode, parameter_overrides=ga_params(tmp_path, **{"ga.elite": 4}))
    odd = ga_params(tmp_path, **{"ga.method": "es", "ga.population": 5})
    with pytest.raises(StartupError, match="es: the population must be even"):
        ros.add(TrainerNode, parameter_overrides=odd)


def test_the_trainers_ga_takes_only_the_local_source(ros, tmp_path):
    overrides = ga_params(tmp_path, source="ros")
    with pytest.raises(StartupError, match="source local"):
        ros.add(TrainerNode, parameter_overrides=overrides).train(lambda: False)


def test_a_run_can_start_from_an_evolved_policy(tmp_path):
    start = Evolution(tiny("ga", seed=7))
    EvolvedPolicy(start.net, start.shipped).save(tmp_path / "start.npz")
    for method in ("ga", "es"):
        evolution = Evolution(tiny(method, init_policy=str(tmp_path / "start.npz")))
        assert np.array_equal(evolution.shipped, start.shipped)
        first = evolution.population[0] if method == "ga" else evolution.centre
        assert np.array_equal(first, start.shipped)
    with pytest.raises(ModelError, match="a 24-8-4 network, this run's is 24-16-4"):
        Evolution(tiny("es", hidden=(16,), init_policy=str(tmp_path / "start.npz")))


@pytest.mark.slow
def test_the_shipped_model_walks():
    """ga.npz: the ES centre chosen on 100 selection episodes, 5% of them falls (docs/models.md).
    20 of them here: which ones fall depends on the CPU's last bits, how many does not (more
    than 6 falls has odds under 1 in 1,000 at a fall rate of 7%)."""
    result = evaluate(load_act("ga"), 20, seed=2_000_000)
    assert result.outcomes.count("fell") <= 6 and statistics.median(result.returns) > 280
    assert EvolvedPolicy.record(model_path("ga"))["generation"] == 403
