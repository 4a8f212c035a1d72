"""Trainer settings for runs of seconds, per learner: the tests' smallest real runs."""

from rclpy.parameter import Parameter

TINY = {
    "td3": {
        "total_steps": 300,
        "learning_starts": 20,  # the episodes that end after the first updates log losses
        "eval_interval": 150,
        "eval_episodes": 1,
        "batch_size": 16,
    },
    "lstm": {
        "total_steps": 300,
        "learning_starts": 20,
        "eval_interval": 150,
        "eval_episodes": 1,
        "batch_size": 16,
        "lstm.memory": 4,
        "lstm.units": 8,
    },
    "dqn": {
        "total_steps": 300,
        "learning_starts": 100,
        "buffer_size": 1_000,
        "eval_interval": 150,
        "eval_episodes": 1,
        "dqn.hidden": [16, 16],
        "dqn.batch_size": 16,
    },
    "ga": {
        "jobs": 1,
        "ga.population": 4,
        "ga.elite": 2,
        "ga.generations": 2,
        "ga.hidden": [8],
        "ga.stall_steps": 20,
        "ga.eval_interval": 1,
        "eval_episodes": 1,
    },
    "qlearning": {"episodes": 3},
    "mc": {"episodes": 3},
}


def tiny_params(algorithm: str, out, **extra) -> list[Parameter]:
    """A trainer's parameter overrides for a tiny run of `algorithm` into `out`."""
    values = {"algorithm": algorithm, "output": str(out), **TINY[algorithm], **extra}
    return [Parameter(k, value=v) for k, v in values.items()]
