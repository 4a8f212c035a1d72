"""`walker-ros evaluate`: returns, fall and finish rates of a policy over N episodes.

Both paths seed the same way as the sim node (`reset(seed=seed)` once, then plain resets) and
feed the policy the observation rebuilt from the sensor messages, so `--through-ros` (the real
sim and policy nodes in lockstep) gives the same returns as the in-process env.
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
from walker_ros.evaluation.results import Evaluation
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
) -> Evaluation:
    """Run `act` in the in-process env for `episodes` episodes, under `conditions`."""
    sim = PerturbedWalker(conditions, hardcore)
    result = Evaluation()
    reset = getattr(act, "reset", None)
    for index in range(episodes):
        step = sim.reset(seed=seed if index == 0 else None)
        if reset is not None:
            reset()  # as a policy node does at each episode's first observation
        total = 0.0
        while not step.done:
            action = np.clip(act(sensed(step)), -1.0, 1.0).astype(np.float32)
            step = sim.step(action)
            total += step.reward
        act(sensed(step))  # a policy node answers the last observation too (its RNG moves on)
        n = sim.episode_steps
        result.add(total, step.outcome, n)
        if on_episode is not None:
            on_episode(index, total, step.outcome, n)
    sim.close()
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
    if args.episodes < 1:
        print("error: --episodes must be at least 1", file=sys.stderr)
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

    run = evaluate_through_ros if args.through_ros else evaluate
    with bar:
        result = run(act, args.episodes, args.seed, args.hardcore, on_episode, conditions)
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
    return 0
