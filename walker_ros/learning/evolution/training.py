"""The neuroevolution run: generations fanned out, logged (generations.csv, evals.csv) and
checkpointed (checkpoint.npz) so a stopped run resumes bit for bit; best.npz, final.npz."""

from __future__ import annotations

import dataclasses
import json
import time
import zipfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
from tqdm import tqdm

from walker_ros.deployment.evolved import EvolvedPolicy
from walker_ros.deployment.npz import write_npz
from walker_ros.errors import ModelError
from walker_ros.evaluation.evaluate import evaluate
from walker_ros.evaluation.fanout import Fanout, this_node
from walker_ros.learning.common.collection import EnvSpec
from walker_ros.learning.common.logs import (
    SUMMARY_FIELDS,
    CsvLog,
    Scalars,
    read_csv,
    summary_row,
    wall_s_before,
)
from walker_ros.learning.evolution.evolution import (
    Evolution,
    EvolutionConfig,
    play,
)
from walker_ros.robot.perturbations import EASING_CONDITIONS, Conditions

GENERATION_FIELDS = (
    "generation",
    "env_steps",
    "best",
    "mean",
    "median",
    "worst",
    "shipped_fitness",
    "wall_s",
    "steps_per_s",
    "nodes",
)
GENERATION_EVAL_FIELDS = ("generation", "env_steps", *SUMMARY_FIELDS, "wall_s")


class _Stopped(Exception):
    """A stop arrived mid-generation: the generation is dropped, the checkpoint before it kept."""


def _play_on_node(spec, net, candidates, seeds, fall_reward, stall_steps):
    """`play`, and the node (Ray node address or host name) that ran it."""
    return (*play(spec, net, candidates, seeds, fall_reward, stall_steps), this_node())


def train_evolution(
    config: EvolutionConfig,
    out_dir: str | Path,
    fan=None,
    log: Callable[[str], None] = print,
    on_generation: Callable[[dict], None] | None = None,
    should_stop: Callable[[], bool] = lambda: False,
    tensorboard_log: str | Path | None = None,
) -> Evolution:
    """Evolve until config.generations or should_stop(), resuming from OUT/checkpoint.npz.

    Each generation's candidates are played by `fan` (a walker_ros.evaluation.fanout.Fanout:
    in process, or one Ray task per candidate) and logged to OUT/generations.csv with each
    node's share; every eval_interval generations the network to ship is evaluated as
    `walker-ros evaluate` does (OUT/evals.csv) and the best kept (best.npz); final.npz at the
    end. A stop drops the generation in progress: the checkpoint holds the one before.
    With `tensorboard_log` both logs are TensorBoard scalars there too, at their env steps.
    """
    fan = fan or Fanout(1)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    evolution = Evolution(config)
    checkpoint = out / "checkpoint.npz"
    if checkpoint.exists():
        try:
            with np.load(checkpoint, allow_pickle=False) as data:
                state = {k: data[k] for k in data.files}
            evolution.load_state(state)
        except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, ModelError) as err:
            raise ModelError(f"{checkpoint}: not this run's checkpoint ({err})") from None
        log(f"resumed from {checkpoint} at generation {evolution.generation}")
    (out / "config.json").write_text(
        json.dumps({"evolution": dataclasses.asdict(config)}, indent=2)
    )
    scalars = Scalars(tensorboard_log) if tensorboard_log else None
    generations_log = CsvLog(out / "generations.csv", GENERATION_FIELDS, scalars, "env_steps")
    evals_log = CsvLog(out / "evals.csv", GENERATION_EVAL_FIELDS, scalars, "env_steps")
    best_mean = max((float(r["mean"]) for r in read_csv(out / "evals.csv")), default=-np.inf)
    wall_before = wall_s_before(None, out / "generations.csv")  # a row per checkpoint
    spec = EnvSpec(config.hardcore, dict(config.conditions))
    # Evaluations run the conditions as they end: a terrain_difficulty at nominal.
    spans = {n: v for n, v in config.conditions.items() if n not in EASING_CONDITIONS}
    start, start_steps = time.perf_counter(), evolution.env_steps
    bar = tqdm(total=config.generations, initial=evolution.generation, unit="gen", disable=None)

    def fitness(candidates: np.ndarray, seeds: list[int]) -> tuple[np.ndarray, int]:
        def check(index: int, result) -> None:
            if should_stop():
                raise _Stopped

        pieces = [
            (
                spec,
                evolution.net,
                candidates[i : i + 1],
                seeds,
                config.fall_reward,
                config.stall_steps,
            )
            for i in range(len(candidates))
        ]
        names = [f"generation {evolution.generation} candidate {i}" for i in range(len(pieces))]
        results = fan.map(_play_on_node, pieces, on_result=check, names=names)
        shares.clear()
        for _, _, node in results:
            shares[node] = shares.get(node, 0) + 1
        return np.concatenate([r[0] for r in results]), sum(r[1] for r in results)

    shares: dict[str, int] = {}
    nodes_seen: set[str] = set()
    try:
        while evolution.generation < config.generations and not should_stop():
            try:
                generation = evolution.step(fitness)
            except _Stopped:
                break
            write_npz(checkpoint, evolution.state())
            wall = wall_before + time.perf_counter() - start
            row = {
                "generation": generation.index,
                "env_steps": evolution.env_steps,
                "best": round(float(generation.fitness.max()), 3),
                "mean": round(float(generation.fitness.mean()), 3),
                "median": round(float(np.median(generation.fitness)), 3),
                "worst": round(float(generation.fitness.min()), 3),
                "shipped_fitness": round(generation.shipped_fitness, 3),
                "wall_s": round(wall, 1),
                "steps_per_s": round(
                    (evolution.env_steps - start_steps) / max(time.perf_counter() - start, 1e-9), 1
                ),
                "nodes": " ".join(f"{node}:{n}" for node, n in sorted(shares.items())),
            }
            generations_log.write(row)
            if set(shares) != nodes_seen:  # the first generation, and when a node joins or leaves
                nodes_seen = set(shares)
                log(f"generation {generation.index}: candidates per node {row['nodes']}")
            if on_generation is not None:
                on_generation(row)
            bar.update(1)
            if config.eval_interval and evolution.generation % config.eval_interval == 0:
                policy = EvolvedPolicy(evolution.net, generation.shipped)
                summary = evaluate(
                    policy,
                    config.eval_episodes,
                    config.eval_seed,
                    config.hardcore,
                    conditions=Conditions.parse(spans),
                ).summary()
                evals_log.write(
                    {"generation": generation.index, "env_steps": evolution.env_steps}
                    | summary_row(summary)
                    | {"wall_s": round(wall_before + time.perf_counter() - start, 1)}
                )
                log(
                    f"generation {generation.index}: eval mean {summary['mean']:.1f} "
                    f"+- {summary['std']:.1f}"
                )
                bar.set_postfix_str(f"eval {summary['mean']:.1f}")
                if summary["mean"] > best_mean:
                    best_mean = summary["mean"]
                    policy.save(
                        out / "best.npz",
                        generation=generation.index,
                        env_steps=evolution.env_steps,
                        wall_s=row["wall_s"],
                        eval_mean=summary["mean"],
                        eval_episodes=config.eval_episodes,
                    )
        if evolution.generation >= config.generations:
            EvolvedPolicy(evolution.net, evolution.shipped).save(
                out / "final.npz",
                generation=evolution.generation - 1,
                env_steps=evolution.env_steps,
            )
    finally:
        bar.close()
        generations_log.close()
        evals_log.close()
        if scalars is not None:
            scalars.close()
    return evolution
