"""`walker-ros evaluate`: returns, fall and finish rates of a policy over N episodes.

Both paths seed the same way as the sim node (`reset(seed=seed)` once, then plain resets) and
feed the policy the observation rebuilt from the sensor messages, so `--through-ros` (the real
sim and policy nodes in lockstep) gives the same returns as the in-process env.

With `--jobs N` or `--address`, the episodes run as Ray tasks in pieces of PIECE_EPISODES: a
piece replays the resets before its first episode (they alone draw the terrain), so the
returns equal the serial run's. That holds where nothing else carries over from one episode
to the next (`split_reason`): a policy with a command history or an RNG, or a condition that
draws at steps, runs its episodes in one piece.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from collections.abc import Callable

import numpy as np
from tqdm import tqdm

from walker_ros import contract
from walker_ros.contract import Act
from walker_ros.deployment.policies import POLICIES, load_act
from walker_ros.evaluation import fanout
from walker_ros.evaluation.results import Evaluation
from walker_ros.robot.action_repeat import RepeatAct
from walker_ros.robot.command_history import HistoryAct
from walker_ros.robot.perturbations import Conditions, PerturbationError, PerturbedWalker


def sensed(step) -> np.ndarray:
    """The observation rebuilt from the sim's messages (what a policy node reads from their
    bytes: tests/test_cdr.py and tests/test_contract.py check the readings are equal)."""
    return contract.state_observation(step.state)


def evaluate(
    act: Act,
    episodes: int,
    seed: int,
    hardcore: bool = False,
    on_episode: Callable[[int, float, str, int], None] | None = None,
    conditions: Conditions | None = None,
    first: int = 0,
) -> Evaluation:
    """Run `act` in the in-process env for `episodes` episodes, under `conditions`, from
    episode `first` of the run from `seed` (the resets before it replayed, nothing stepped)."""
    sim = PerturbedWalker(conditions, hardcore)
    for index in range(first):
        sim.reset(seed=seed if index == 0 else None)
    result = Evaluation()
    reset = getattr(act, "reset", None)
    clock = getattr(act, "at", None)  # an act that keeps time (RepeatAct)

    def answer(step) -> np.ndarray:
        if clock is not None:
            clock(sim.episode_steps)  # the physics step this observation is of
        return act(sensed(step))

    for index in range(first, first + episodes):
        step = sim.reset(seed=seed if index == 0 else None)
        if reset is not None:
            reset()  # as a policy node does at each episode's first observation
        total = 0.0
        while not step.done:
            action = np.clip(answer(step), -1.0, 1.0).astype(np.float32)
            step = sim.step(action)
            total += step.reward
        answer(step)  # a policy node answers the last observation too (its RNG moves on)
        n = sim.episode_steps
        result.add(total, step.outcome, n, sim.fell_at(step))
        if on_episode is not None:
            on_episode(index, total, step.outcome, n)
    sim.close()
    return result


PIECE_EPISODES = 10  # episodes of one Ray task


def split_reason(policy: str, act: Act, conditions: Conditions) -> str | None:
    """Why the episodes cannot run as separate pieces, or None when they can."""
    if policy == "random":
        return "the random policy's RNG runs on from one episode to the next"
    if isinstance(act.act if isinstance(act, RepeatAct) else act, HistoryAct):
        return "the policy's command history runs on from one episode to the next"
    if conditions.draws_at_steps:
        return "a condition draws at steps, so each episode's draws follow the steps before it"
    return None


def evaluate_piece(
    policy: str,
    model: str | None,
    seed: int,
    hardcore: bool,
    conditions: Conditions,
    first: int,
    episodes: int,
) -> Evaluation:
    """Episodes `first` .. `first + episodes - 1` of the run from `seed` (a Ray task)."""
    act = load_act(policy, model, seed)
    return evaluate(act, episodes, seed, hardcore, conditions=conditions, first=first)


def evaluate_in_pieces(
    fan: fanout.Fanout,
    policy: str,
    model: str | None,
    episodes: int,
    seed: int,
    hardcore: bool,
    conditions: Conditions,
    on_piece: Callable[[Evaluation], None] | None = None,
) -> Evaluation:
    """The serial run's episodes, PIECE_EPISODES at a time on `fan` (see split_reason)."""
    starts = range(0, episodes, PIECE_EPISODES)
    pieces = [
        (policy, model, seed, hardcore, conditions, a, min(PIECE_EPISODES, episodes - a))
        for a in starts
    ]
    names = [f"episodes {a}-{a + p[-1] - 1}" for a, p in zip(starts, pieces)]
    done = None if on_piece is None else (lambda _, piece: on_piece(piece))
    result = Evaluation()
    for piece in fan.map(evaluate_piece, pieces, done, names):
        for values in zip(piece.returns, piece.outcomes, piece.steps, piece.fell_at):
            result.add(*values)
    return result


def evaluate_through_ros(
    act: Act,
    episodes: int,
    seed: int,
    hardcore: bool = False,
    on_episode: Callable[[int, float, str, int], None] | None = None,
    conditions: Conditions | None = None,
) -> Evaluation:
    """Run the sim node and the policy node in lockstep (one process, own context)."""
    from walker_ros.nodes.conditions import PREFIX
    from walker_ros.nodes.policy import policy_node
    from walker_ros.testing.harness import RosHarness

    namespace = f"/walker_ros_eval_{os.getpid()}"  # other walkers in this domain stay apart
    params = {  # [low, high] as floats: exact, whatever the value
        PREFIX + name: [span.low, span.high]
        for name, span in (conditions or Conditions()).spans.items()
    }
    with RosHarness() as ros:
        policy = ros.add(policy_node, act, name="evaluated_policy", namespace=namespace)
        sim = ros.add_sim(namespace, seed=seed, hardcore=hardcore, **params)
        return ros.run_episodes(policy, episodes, sim, on_episode)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", choices=POLICIES, required=True, help="learner to evaluate")
    parser.add_argument("--model", help="model file (default: the one shipped in the package)")
    parser.add_argument("--episodes", type=int, default=100, help="episodes (default: 100)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first reset (default 0)")
    parser.add_argument("--hardcore", action="store_true", help="BipedalWalkerHardcore-v3")
    parser.add_argument(
        "--through-ros", action="store_true", help="run the real sim and policy nodes"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    add_perturb_argument(parser)
    fanout.add_arguments(parser, f"pieces of {PIECE_EPISODES} episodes", jobs=1)


def add_perturb_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--perturb",
        action="append",
        default=[],
        metavar="NAME=VALUE",
        help="a real-robot condition, as the sim's perturb.NAME parameter: a value or "
        "low..high (repeatable; e.g. command_delay=1, motor_strength=0.8..1.2)",
    )


def main(args: argparse.Namespace) -> int:
    """Evaluate a policy: mean, std, min, max return, fall and finish rates."""
    if args.episodes < 1 or args.jobs < 1:
        print("error: --episodes and --jobs must be at least 1", file=sys.stderr)
        return 2
    try:
        conditions = Conditions.from_pairs(args.perturb)
    except PerturbationError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    act = load_act(args.policy, args.model, args.seed)  # ModelError: one line in walker_ros.cli
    bar = tqdm(total=args.episodes, desc=f"{args.policy}", unit="ep", file=sys.stderr)

    def on_episode(index: int, episode_return: float, outcome: str, steps: int) -> None:
        bar.set_postfix_str(f"last {episode_return:.1f} ({outcome})")
        bar.update()

    fan = fanout.Fanout(args.jobs, args.address)
    reason = split_reason(args.policy, act, conditions)
    if fan.uses_ray and (args.through_ros or reason):
        why = "--through-ros runs the nodes here" if args.through_ros else reason
        print(f"note: the episodes run in one piece, in this process: {why}", file=sys.stderr)
    elif fan.uses_ray:
        with bar, fan:
            result = evaluate_in_pieces(
                fan,
                args.policy,
                args.model,
                args.episodes,
                args.seed,
                args.hardcore,
                conditions,
                lambda piece: bar.update(len(piece.returns)),
            )
        return report(args, result)
    run = evaluate_through_ros if args.through_ros else evaluate
    with bar:
        result = run(act, args.episodes, args.seed, args.hardcore, on_episode, conditions)
    return report(args, result)


def report(args: argparse.Namespace, result: Evaluation) -> int:
    summary = result.summary()
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"{args.policy}: mean {summary['mean']:.2f} +- {summary['std']:.2f}, "
            f"min {summary['min']:.2f}, max {summary['max']:.2f}, "
            f"fall rate {summary['fall_rate']:.0%}, finish rate {summary['finish_rate']:.0%}"
            f" over {summary['episodes']} episodes"
        )
        if summary["falls_at"]:
            falls = ", ".join(f"{k} {n}" for k, n in sorted(summary["falls_at"].items()))
            print(f"falls by the obstacle reached: {falls}")
    return 0
