"""The `trainer` node: learns a policy from a local env or from sim nodes over ROS."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

from walker_ros import contract
from walker_ros.agents.errors import ModelError
from walker_ros.command_history import HistoryObservation
from walker_ros.nodes.conditions import declare_conditions
from walker_ros.nodes.spin import StartupError, run
from walker_ros.perturbations import PerturbedEnv
from walker_ros.walker_env import FALL_REWARD, make_env

ALGORITHMS = ("td3", "qlearning", "mc")
SOURCES = ("local", "ros")


class TrainerNode(Node):
    """Runs one training job; every finished episode is logged to CSV and published on
    `trainer/progress`. Training checkpoints atomically (TD3 every `checkpoint_interval`
    steps, the tabular learners every 50 episodes) and resumes from `output`."""

    def __init__(self, **kwargs):
        super().__init__("trainer", **kwargs)
        declare = self.declare_parameter
        self.algorithm = declare("algorithm", "td3").value
        self.source = declare("source", "local").value
        self.namespaces = list(declare("namespaces", [""]).value)
        self.total_steps = declare("total_steps", 500_000).value
        self.episodes = declare("episodes", 1000).value
        self.seed = declare("seed", 0).value
        self.output = declare("output", "").value or f"runs/{self.algorithm}"
        self.checkpoint_interval = declare("checkpoint_interval", 20_000).value
        self.eval_interval = declare("eval_interval", 20_000).value
        self.eval_episodes = declare("eval_episodes", 10).value
        self.hardcore = declare("hardcore", False).value
        self.fall_reward = declare("fall_reward", -10.0).value
        self.batch_size = declare("batch_size", 100).value
        self.learning_starts = declare("learning_starts", 10_000).value
        self.dataset = declare("dataset", "").value
        self.offline_updates = declare("offline_updates", 0).value
        self.command_history = declare("command_history", 0).value
        self.warm_start = declare("warm_start", "").value
        self.actor_warmup = declare("actor_warmup", 0).value
        self.actor_lr = declare("actor_lr", 1e-3).value
        self.curriculum_steps = declare("curriculum_steps", 0).value
        # Local source: the env runs under these; ros source: the sims' own perturb.* apply.
        self.conditions = declare_conditions(self)
        if self.algorithm not in ALGORITHMS:
            raise StartupError(f"parameter algorithm must be one of {ALGORITHMS}")
        if self.source not in SOURCES:
            raise StartupError(f"parameter source must be one of {SOURCES}")
        for name in ("episodes", "checkpoint_interval", "batch_size"):
            if not self.get_parameter(name).value > 0:
                raise StartupError(f"parameter {name} must be > 0")
        nonnegative = (
            "total_steps",
            "offline_updates",
            "command_history",
            "actor_warmup",
            "curriculum_steps",
        )
        for name in nonnegative:
            if self.get_parameter(name).value < 0:
                raise StartupError(f"parameter {name} must be >= 0")
        self.progress = self.create_publisher(
            DiagnosticArray, contract.TRAINER_PROGRESS, contract.STEP_QOS
        )
        self.get_logger().info(
            f"trainer ready: {self.algorithm} from {self.source} into {self.output}"
        )

    def publish_progress(self, row: dict) -> None:
        status = DiagnosticStatus(name="trainer", message=self.algorithm)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in row.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.progress.publish(msg)
        self.get_logger().info(
            f"episode {row['episode']}: return {row['return']:.1f} ({row.get('outcome', '')})",
            throttle_duration_sec=10.0,
        )

    def make_envs(self) -> list:
        if self.source == "local":
            if self.conditions.nominal:
                envs = [make_env(self.hardcore)]
            else:
                envs = [PerturbedEnv(self.conditions, self.hardcore)]
        else:
            from walker_ros.ros_env import RosWalkerEnv, SimNotResponding

            try:
                envs = [
                    RosWalkerEnv(namespace=ns, hardcore=self.hardcore, context=self.context)
                    for ns in self.namespaces
                ]
            except SimNotResponding as err:
                raise StartupError(f"{err}: start `walker-ros sim` (any mode) first") from None
        if self.command_history:
            envs = [HistoryObservation(env, self.command_history) for env in envs]
        return envs

    def train(self, stopped: Callable[[], bool]) -> Path:
        """Train, then copy the model to OUTPUT/model.pt (td3) or OUTPUT/model.npz."""
        out = Path(self.output)
        envs = self.make_envs()
        try:
            if self.algorithm == "td3":
                model = self._train_td3(envs, out, stopped)
            else:
                model = self._train_tabular(envs[0], out, stopped)
        finally:
            for env in envs:
                env.close()
        if model.exists():
            self.get_logger().info(f"model written to {model}")
        else:
            self.get_logger().warning("stopped before the first evaluation: no model yet")
        return model

    def _train_td3(self, envs: list, out: Path, stopped: Callable[[], bool]) -> Path:
        from walker_ros.agents.td3 import TD3Config
        from walker_ros.training import TrainConfig, train_td3

        cfg = TrainConfig(
            total_steps=self.total_steps,
            seed=self.seed,
            out_dir=str(out),
            checkpoint_interval=self.checkpoint_interval,
            eval_interval=self.eval_interval,
            eval_episodes=self.eval_episodes,
            fall_reward=None if self.fall_reward == FALL_REWARD else self.fall_reward,
            hardcore=self.hardcore,
            dataset=self.dataset or None,
            offline_updates=self.offline_updates,
            conditions={n: str(s) for n, s in self.conditions.spans.items()},
            warm_start=self.warm_start or None,
            curriculum_steps=self.curriculum_steps,
        )
        agent_cfg = TD3Config(
            batch_size=self.batch_size,
            learning_starts=self.learning_starts,
            random_start=not self.warm_start,
            actor_warmup=self.actor_warmup,
            actor_lr=self.actor_lr,
        )
        try:
            train_td3(envs, cfg, agent_cfg, self.get_logger().info, self.publish_progress, stopped)
        except ModelError as err:  # an unusable dataset file
            raise StartupError(str(err)) from None
        best = out / "best.pt" if (out / "best.pt").exists() else out / "final.pt"
        model = out / "model.pt"
        if best.exists():
            shutil.copyfile(best, model)
        return model

    def _train_tabular(self, env, out: Path, stopped: Callable[[], bool]) -> Path:
        from walker_ros.training import train_tabular

        try:
            return train_tabular(
                self.algorithm,
                env,
                self.episodes,
                self.seed,
                out,
                self.publish_progress,
                should_stop=stopped,
                log=self.get_logger().info,
            )
        except ModelError as err:  # an unusable checkpoint in `output`
            raise StartupError(str(err)) from None


def main(args: list[str] | None = None) -> int:
    return run(TrainerNode, args, work=lambda node, stopped: node.train(stopped))
