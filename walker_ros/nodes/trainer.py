"""The `trainer` node: learns a policy from a local env or from sim nodes over ROS."""

from __future__ import annotations

import os
import shutil
import sys
from collections.abc import Callable
from functools import partial
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from tqdm import tqdm

from walker_ros import contract
from walker_ros.deployment.models import model_path, torch_model_path
from walker_ros.errors import ModelError
from walker_ros.learning.common.collection import EnvSpec
from walker_ros.learning.common.hardware import PRECISIONS, choose_device
from walker_ros.learning.td3.recipes import RECIPES
from walker_ros.nodes import stopping
from walker_ros.nodes.conditions import declare_conditions
from walker_ros.nodes.parameters import declare
from walker_ros.nodes.spin import StartupError, run
from walker_ros.robot.action_repeat import ActionRepeat
from walker_ros.robot.command_history import HistoryObservation
from walker_ros.robot.memory import MemoryObservation
from walker_ros.robot.walker_env import FALL_REWARD, EnvUnavailable, Stopped

ALGORITHMS = ("td3", "lstm", "qlearning", "mc", "ga", "dqn")
TD3_LEARNERS = ("td3", "lstm")  # lstm: TD3 with memory (TD3Config.memory)
SOURCES = ("local", "ros")
# s a stopped trainer may take before the stop dumps its stacks: it finishes the updates of the
# steps collected (seconds on a busy machine), then writes its checkpoint (a replay buffer of 1M
# transitions is 0.2 GB).
STOP_S = 60.0


class TrainerNode(Node):
    """Runs one training job; every finished episode is logged to CSV and published on
    `trainer/progress`. Training checkpoints atomically (TD3 every `checkpoint_interval`
    steps, the tabular learners every 50 episodes) and resumes from `output`."""

    def __init__(self, **kwargs):
        super().__init__("trainer", **kwargs)
        declare_ = partial(declare, self)  # all read-only: a training run is one job
        self.algorithm = declare_("algorithm", "td3", "the learner", choices=ALGORITHMS)
        self.source = declare_(
            "source", "local", "local: an env in this process; ros: sim nodes", choices=SOURCES
        )
        self.namespaces = declare_("namespaces", [""], "source ros: the sims' namespaces")
        self.total_steps = declare_(
            "total_steps",
            500_000,
            "td3, dqn: env steps (td3 with action_repeat k: decisions of k env steps)",
            minimum=0,
        )
        self.episodes = declare_("episodes", 1000, "qlearning, mc: episodes", minimum=1)
        self.seed = declare_("seed", 0, "seeds the learner and the env", minimum=0)
        output_doc = "run folder: logs, checkpoints, model (default runs/ALGORITHM)"
        self.output = declare_("output", "", output_doc) or f"runs/{self.algorithm}"
        tensorboard = declare_(
            "tensorboard", False, "TensorBoard scalars of every log in OUTPUT/tensorboard"
        )
        tensorboard_log = declare_(
            "tensorboard_log",
            "",
            "a folder of runs' TensorBoard scalars (SB3's name): this run's go in "
            "TENSORBOARD_LOG/<output's name>; set, it turns tensorboard on",
        )
        self.tensorboard_log = _scalars_folder(self.output, tensorboard, tensorboard_log)
        self.checkpoint_interval = declare_(
            "checkpoint_interval", 20_000, "td3: env steps between checkpoints", minimum=1
        )
        self.snapshot_interval = declare_(
            "snapshot_interval",
            0,
            "td3, dqn: env steps between kept policy snapshots (OUTPUT/snapshots); 0: none",
            minimum=0,
        )
        self.eval_interval = declare_(
            "eval_interval", 20_000, "td3: env steps between evaluations; 0: none", minimum=0
        )
        self.eval_episodes = declare_(
            "eval_episodes", 10, "td3: episodes per evaluation", minimum=1
        )
        self.hardcore = declare_("hardcore", False, "BipedalWalkerHardcore-v3")
        self.recipe = declare_(
            "recipe",
            "fast",
            "td3: named settings the parameters below start from",
            choices=tuple(RECIPES),
        )
        recipe = RECIPES[self.recipe]
        self.fall_reward = declare_(
            "fall_reward",
            recipe.fall_reward,
            "training-only reward for a fall (-100: the env's own)",
        )
        self.batch_size = declare_(
            "batch_size", recipe.batch_size, "td3: minibatch size", minimum=1
        )
        self.buffer_size = declare_(
            "buffer_size",
            200_000,
            "td3: replay buffer capacity in transitions (a resumed run may change it: the "
            "newest it held are kept)",
            minimum=1,
        )
        self.learning_starts = declare_(
            "learning_starts",
            10_000,
            "td3: env steps before the first update",
            minimum=0,
        )
        self.dataset = declare_(
            "dataset", "", "td3: an npz from `walker-ros bag export`, put in the buffer first"
        )
        self.offline_updates = declare_(
            "offline_updates", 0, "td3: gradient steps on the dataset first", minimum=0
        )
        self.init_policy = declare_(
            "init_policy",
            "",
            "td3: a policy file (or a shipped td3 name: robust, nominal, hardcore, late) whose "
            "actor starts the run",
        )
        self.critic_warmup = declare_(
            "critic_warmup", 0, "td3: first updates that train only the critics", minimum=0
        )
        self.n_step = declare_(
            "n_step", 1, "td3: rewards summed into each critic target (n-step returns)", minimum=1
        )
        self.anchor = declare_(
            "anchor",
            0.0,
            "td3, with init_policy: weight of the actor's distance from the starting actor "
            "(TD3+BC's term, alpha = 1 / anchor)",
            minimum=0.0,
        )
        if self.anchor and not self.init_policy:
            raise StartupError("anchor keeps the actor near init_policy: set init_policy too")
        self.command_history = declare_(
            "command_history", 0, "the last N commands appended to the observation", minimum=0
        )
        self.action_repeat = declare_(
            "action_repeat",
            1,
            "td3: 50 Hz steps each decision holds its command for (a transition and an "
            "update per decision; the model decides as often when deployed)",
            minimum=1,
        )
        self.reward_scale = declare_(
            "reward_scale",
            1.0,
            "td3: training rewards (the fall's too) multiplied by this; evaluations score "
            "the env's own",
            minimum=0.0,
        )
        self.unfallen_replay = declare_(
            "unfallen_replay",
            1.0,
            "td3: the share of episodes that did not fall whose transitions enter the replay "
            "buffer (every fall's do; TD3-FORK's hardcore runs: 0.2)",
            minimum=0.0,
            maximum=1.0,
        )
        if self.algorithm not in TD3_LEARNERS and (
            self.action_repeat != 1 or self.reward_scale != 1.0 or self.unfallen_replay != 1.0
        ):
            raise StartupError(
                "action_repeat, reward_scale and unfallen_replay are td3's and lstm's"
            )
        self.memory = declare_(
            "lstm.memory",
            6,
            "lstm: past steps (observation and command) the LSTM reads before each decision",
            minimum=1,
        )
        self.lstm_units = declare_("lstm.units", 64, "lstm: the LSTM's width", minimum=1)
        if self.algorithm == "lstm" and self.command_history:
            raise StartupError("lstm remembers its commands in its window: command_history:=0")
        self.hidden = declare_(
            "hidden", list(recipe.hidden), "td3: the two hidden layer widths of every net"
        )
        self.layer_norm = declare_(
            "layer_norm",
            recipe.layer_norm,
            "td3: layer-normalised critic hidden layers (no learned scale or shift)",
        )
        if len(self.hidden) != 2 or min(self.hidden) < 1:
            raise StartupError(f"hidden must be two positive widths, got {self.hidden}")
        self.precision = declare_(
            "precision", "auto", "td3: auto (bf16 where native), fp32 or bf16", choices=PRECISIONS
        )
        self.compile = declare_(
            "compile",
            False,
            "td3: run the updates compiled (torch.compile: about 1.7x the fast recipe's "
            "speed; the first updates compile, and a stop meanwhile waits)",
        )
        self.device = declare_(
            "device", "auto", "td3: auto (CUDA when torch sees a GPU, else cpu), cpu or cuda[:N]"
        )
        if self.device != "auto":
            try:
                choose_device(self.device)
            except ValueError as err:
                raise StartupError(str(err)) from None
        self.parallel = declare_(
            "parallel", True, "td3, local source: collect in a worker process beside the learner"
        )
        self.sync_interval = declare_(
            "sync_interval", 50, "td3 parallel: env steps per actor sync", minimum=1
        )
        self.target_return = declare_(
            "target_return", 0.0, "td3: stop once a target_episodes check reaches it (0: off)"
        )
        self.target_episodes = declare_(
            "target_episodes",
            100,
            "td3: episodes of the check that confirms target_return",
            minimum=1,
        )
        self.actor_lr = declare_(
            "actor_lr",
            1e-3,
            "td3: the actor's learning rate",
            minimum=0.0,
            maximum=1.0,
        )
        self.curriculum_steps = declare_(
            "curriculum_steps",
            0,
            "env steps over which perturb.* widen from nominal (terrain_difficulty: rises to 1)",
            minimum=0,
        )
        self.curriculum_start = declare_(
            "curriculum_start",
            0,
            "td3: env steps at the curriculum's start (nominal) before perturb.* widen",
            minimum=0,
        )
        self._declare_ga(declare_)
        self._declare_dqn(declare_)
        # Local source: the env runs under these; ros source: the sims' own perturb.* apply.
        self.conditions = declare_conditions(self)
        self.evolution = self._evolution_config() if self.algorithm == "ga" else None
        self.progress = self.create_publisher(
            DiagnosticArray, contract.TRAINER_PROGRESS, contract.STEP_QOS
        )
        self.get_logger().info(
            f"trainer ready: {self.algorithm} from {self.source} into {self.output}"
        )
        if self.tensorboard_log:
            self.get_logger().info(f"TensorBoard: tensorboard --logdir {self.tensorboard_log}")

    def _declare_ga(self, declare_) -> None:
        """The ga.* parameters (EvolutionConfig's defaults), jobs and address."""
        from walker_ros.learning.evolution.evolution import METHODS, EvolutionConfig

        recipe = EvolutionConfig()
        self.ga = {
            "method": declare_(
                "ga.method",
                recipe.method,
                "ga (elitism and mutation, the paper's) or es (OpenAI-ES)",
                choices=METHODS,
            ),
            "population": declare_(
                "ga.population", recipe.population, "candidates per generation", minimum=2
            ),
            "generations": declare_(
                "ga.generations", recipe.generations, "generations in all", minimum=0
            ),
            "episodes": declare_(
                "ga.episodes",
                recipe.episodes,
                "episodes each candidate plays per generation (its fitness: their mean)",
                minimum=1,
            ),
            "sigma": declare_(
                "ga.mutation_scale",
                recipe.sigma,
                "standard deviation of the weight mutations (es: perturbations)",
                minimum=0.0,
            ),
            "elite": declare_(
                "ga.elite", recipe.elite, "method ga: the fittest, kept as parents", minimum=1
            ),
            "reevaluate": declare_(
                "ga.reevaluate",
                recipe.reevaluate,
                "method ga: the fittest that play ga.reevaluate_episodes more before the elite "
                "is chosen (0: none)",
                minimum=0,
            ),
            "reevaluate_episodes": declare_(
                "ga.reevaluate_episodes",
                recipe.reevaluate_episodes,
                "method ga: episodes of each re-evaluation",
                minimum=1,
            ),
            "learning_rate": declare_(
                "ga.learning_rate", recipe.learning_rate, "method es: Adam's step", minimum=0.0
            ),
            "stall_steps": declare_(
                "ga.stall_steps",
                recipe.stall_steps,
                "a fitness episode ends after this many steps without progress (0: never)",
                minimum=0,
            ),
            "fall_reward": declare_(
                "ga.fall_reward",
                FALL_REWARD if recipe.fall_reward is None else recipe.fall_reward,
                "fitness-only reward for a fall (-100: the env's own)",
            ),
            "hidden": declare_(
                "ga.hidden", list(recipe.hidden), "hidden layer widths of the tanh network"
            ),
            "init_policy": declare_(
                "ga.init_policy",
                "",
                "an evolved policy file (or a shipped name) the run starts from; empty: random",
            ),
            "eval_interval": declare_(
                "ga.eval_interval",
                recipe.eval_interval,
                "generations between evaluations (eval_episodes each); 0: none",
                minimum=0,
            ),
        }
        self.jobs = declare_(
            "jobs",
            min(2, os.cpu_count() or 1),
            "ga: candidates played at once on a local Ray (1: in this process, no Ray)",
            minimum=1,
        )
        self.address = declare_(
            "address", "", "ga: a Ray cluster's head HOST:PORT (default: $RAY_ADDRESS)"
        )

    def _declare_dqn(self, declare_) -> None:
        """The dqn.* parameters (DQNConfig's defaults); the steps, buffer, learning_starts,
        fall_reward, intervals and conditions are the trainer's own."""
        with stopping.exits_at_once():  # torch's import outlasts a stop's deadline; none kept
            from walker_ros.learning.dqn.dqn import DQNConfig

        recipe = DQNConfig()
        self.dqn = {
            "bins": declare_("dqn.bins", recipe.bins, "torque levels per joint", minimum=2),
            "hidden": declare_("dqn.hidden", list(recipe.hidden), "the trunk's two widths"),
            "dueling": declare_("dqn.dueling", recipe.dueling, "value + advantage heads"),
            "double": declare_("dqn.double", recipe.double, "double-Q targets"),
            "learning_rate": declare_(
                "dqn.learning_rate", recipe.learning_rate, "Adam's step", minimum=0.0
            ),
            "batch_size": declare_("dqn.batch_size", recipe.batch_size, "minibatch", minimum=1),
            "update_every": declare_(
                "dqn.update_every", recipe.update_every, "env steps per update", minimum=1
            ),
            "epsilon_steps": declare_(
                "dqn.epsilon_steps",
                recipe.epsilon_steps,
                "env steps over which epsilon falls from 1 to 0.05",
                minimum=1,
            ),
        }
        if len(self.dqn["hidden"]) != 2 or min(self.dqn["hidden"]) < 1:
            raise StartupError(f"dqn.hidden must be two positive widths, got {self.dqn['hidden']}")

    def _evolution_config(self):
        from walker_ros.learning.evolution.evolution import EvolutionConfig

        ga = dict(self.ga)
        fall_reward = ga.pop("fall_reward")
        try:
            ga["init_policy"] = (
                str(model_path("ga", ga["init_policy"])) if ga["init_policy"] else None
            )
        except ModelError as err:  # neither a file nor a shipped name
            raise StartupError(str(err)) from None
        try:
            return EvolutionConfig(
                **ga | {"hidden": tuple(ga["hidden"])},
                seed=self.seed,
                hardcore=self.hardcore,
                conditions={n: str(s) for n, s in self.conditions.spans.items()},
                fall_reward=None if fall_reward == FALL_REWARD else fall_reward,
                eval_episodes=self.eval_episodes,
            )
        except ValueError as err:
            raise StartupError(str(err)) from None

    def say(self, line: str, throttled: bool = False) -> None:
        """Log a line at info (throttled: at most one in 10 s) above the learner's progress bar:
        on a terminal the bar is cleared, the line written, the bar drawn again below it."""
        with tqdm.external_write_mode(file=sys.stderr):
            if throttled:  # rclpy keeps a throttle per calling line
                self.get_logger().info(line, throttle_duration_sec=10.0)
            else:
                self.get_logger().info(line)

    def publish_progress(self, row: dict) -> None:
        status = DiagnosticStatus(name="trainer", message=self.algorithm)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in row.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.get_clock().now().to_msg()
        self.progress.publish(msg)
        if "generation" in row:
            line = f"generation {row['generation']}: best {row['best']:.1f}, mean {row['mean']:.1f}"
        else:
            line = f"episode {row['episode']}: return {row['return']:.1f} ({row['outcome']})"
        self.say(line, throttled=True)

    def env_spec(self) -> EnvSpec:
        spans = {name: str(span) for name, span in self.conditions.spans.items()}
        memory = self.memory if self.algorithm == "lstm" else 0
        return EnvSpec(self.hardcore, spans, self.command_history, self.action_repeat, memory)

    def make_envs(self, stopped: Callable[[], bool]) -> list:
        if self.source == "local":
            return [self.env_spec()()]
        else:
            from walker_ros.ros_env import RosWalkerEnv, SimNotResponding

            try:
                envs = [
                    RosWalkerEnv(
                        namespace=ns,
                        hardcore=self.hardcore,
                        context=self.context,
                        should_stop=stopped,
                    )
                    for ns in self.namespaces
                ]
            except SimNotResponding as err:
                raise StartupError(f"{err}: start `walker-ros sim` (any mode) first") from None
            if self.action_repeat > 1:
                envs = [ActionRepeat(env, self.action_repeat) for env in envs]
            if self.algorithm == "lstm":
                envs = [MemoryObservation(env, self.memory) for env in envs]
            if self.command_history:
                envs = [HistoryObservation(env, self.command_history) for env in envs]
        return envs

    def train(self, stopped: Callable[[], bool]) -> Path:
        """Train, then copy the model to OUTPUT/model.pt (td3) or OUTPUT/model.npz."""
        out = Path(self.output)
        if self.algorithm == "ga":
            return self._train_ga(out, stopped)
        if self.algorithm == "dqn":
            model = self._train_dqn(out, stopped)
        elif self.algorithm in TD3_LEARNERS and self.source == "local":  # built where it runs
            model = self._train_td3(self.env_spec(), out, stopped)
        else:
            envs = self.make_envs(stopped)
            try:
                if self.algorithm in TD3_LEARNERS:
                    model = self._train_td3(envs, out, stopped)
                else:
                    model = self._train_tabular(envs[0], out, stopped)
            finally:
                for env in envs:
                    env.close()
        deployed = model.with_suffix(".npz")
        if model.exists() and deployed.exists() and deployed != model:
            self.get_logger().info(f"model written to {model}; policy nodes run {deployed}")
        elif model.exists():
            self.get_logger().info(f"model written to {model}")
        else:
            self.get_logger().warning("stopped before the first evaluation: no model yet")
        return model

    def _train_td3(self, envs, out: Path, stopped: Callable[[], bool]) -> Path:
        with stopping.exits_at_once():  # torch's import outlasts a stop's deadline; none kept
            from walker_ros.learning.td3.td3 import TD3Config
            from walker_ros.learning.td3.training import TrainConfig, train_td3

        try:
            init_policy = (  # a shipped model's .pt: training reads torch files
                torch_model_path(self.algorithm, self.init_policy) if self.init_policy else None
            )
        except ModelError as err:  # neither a file nor a shipped name
            raise StartupError(str(err)) from None
        cfg = TrainConfig(
            total_steps=self.total_steps,
            seed=self.seed,
            out_dir=str(out),
            checkpoint_interval=self.checkpoint_interval,
            snapshot_interval=self.snapshot_interval,
            eval_interval=self.eval_interval,
            eval_episodes=self.eval_episodes,
            fall_reward=None if self.fall_reward == FALL_REWARD else self.fall_reward,
            reward_scale=self.reward_scale,
            unfallen_replay=self.unfallen_replay,
            hardcore=self.hardcore,
            dataset=self.dataset or None,
            offline_updates=self.offline_updates,
            init_policy=str(init_policy) if init_policy else None,
            conditions={n: str(s) for n, s in self.conditions.spans.items()},
            curriculum_steps=self.curriculum_steps,
            curriculum_start=self.curriculum_start,
            precision=self.precision,
            compile=self.compile,
            device=self.device,
            collect_in_worker=self.parallel,
            sync_interval=self.sync_interval,
            target_return=self.target_return or None,
            target_episodes=self.target_episodes,
            tensorboard_log=self.tensorboard_log,
        )
        agent_cfg = TD3Config(
            batch_size=self.batch_size,
            buffer_size=self.buffer_size,
            learning_starts=self.learning_starts,
            actor_lr=self.actor_lr,
            hidden=tuple(self.hidden),
            layer_norm=self.layer_norm,
            critic_warmup=self.critic_warmup,
            n_step=self.n_step,
            anchor=self.anchor,
            lstm_units=self.lstm_units,
        )
        try:
            train_td3(envs, cfg, agent_cfg, self.say, self.publish_progress, stopped)
        except ModelError as err:  # an unusable dataset or init_policy file
            raise StartupError(str(err)) from None
        # The confirmed snapshot, else the best evaluated one, else the last.
        return _copy_policy(out, ("solved.pt", "best.pt", "final.pt"))

    def _train_ga(self, out: Path, stopped: Callable[[], bool]) -> Path:
        """Neuroevolution with its fitness fanned out (in process, a local Ray or a cluster);
        OUTPUT/model.npz is the best evaluated network, else the last."""
        from walker_ros.evaluation.fanout import Fanout, FanoutError

        with stopping.exits_at_once():  # the training loops import torch; nothing kept yet
            from walker_ros.learning.evolution.training import train_evolution

        if self.source != "local":
            raise StartupError("ga plays its candidates in its own envs or Ray tasks: source local")
        log = self.say
        try:
            with Fanout(self.jobs, self.address or None) as fan:
                log(f"fitness {fan.describe()}")
                train_evolution(
                    self.evolution,
                    out,
                    fan,
                    log,
                    self.publish_progress,
                    stopped,
                    tensorboard_log=self.tensorboard_log,
                )
        except (ModelError, FanoutError) as err:
            raise StartupError(str(err)) from None
        model = out / "model.npz"
        for chosen in (out / "best.npz", out / "final.npz"):
            if chosen.exists():
                shutil.copyfile(chosen, model)
                break
        return model

    def _train_dqn(self, out: Path, stopped: Callable[[], bool]) -> Path:
        """The branching DQN in this process; OUTPUT/model.pt is the best evaluated policy."""
        from walker_ros.learning.dqn.dqn import DQNConfig
        from walker_ros.learning.dqn.training import train_dqn

        if self.source != "local":
            raise StartupError("dqn steps its own env: source local")
        config = DQNConfig(
            **self.dqn | {"hidden": tuple(self.dqn["hidden"])},
            buffer_size=self.buffer_size,
            learning_starts=self.learning_starts,
            fall_reward=None if self.fall_reward == FALL_REWARD else self.fall_reward,
        )
        try:
            train_dqn(
                self.env_spec(),
                config,
                out,
                self.total_steps,
                seed=self.seed,
                eval_interval=self.eval_interval,
                eval_episodes=self.eval_episodes,
                checkpoint_interval=self.checkpoint_interval,
                log=self.say,
                on_episode=self.publish_progress,
                should_stop=stopped,
                snapshot_interval=self.snapshot_interval,
                tensorboard_log=self.tensorboard_log,
            )
        except ModelError as err:  # an unusable checkpoint in `output`
            raise StartupError(str(err)) from None
        return _copy_policy(out, ("best.pt", "final.pt"))

    def _train_tabular(self, env, out: Path, stopped: Callable[[], bool]) -> Path:
        from walker_ros.learning.tabular.training import train_tabular

        try:
            return train_tabular(
                self.algorithm,
                env,
                self.episodes,
                self.seed,
                out,
                self.publish_progress,
                should_stop=stopped,
                log=self.say,
                tensorboard_log=self.tensorboard_log,
            )
        except ModelError as err:  # an unusable checkpoint in `output`
            raise StartupError(str(err)) from None


def announcing(node: TrainerNode, stopped: Callable[[], bool]) -> Callable[[], bool]:
    """`stopped`, which says once on the console that the run is being saved."""
    said = False

    def check() -> bool:
        nonlocal said
        if not stopped():
            return False
        if not said:
            said = True
            node.get_logger().info(
                f"stopping: writing what the run learned to {node.output}; "
                "the same command resumes it"
            )
        return True

    return check


def train_until_done(node: TrainerNode, stopped: Callable[[], bool]) -> int:
    """The trainer's job: exit code 1 when a sim was lost mid-run (after its checkpoint),
    unless a stop was asked too (a launch's Ctrl-C signals every node: its sims may go first)."""
    stopping.set_stop_deadline(STOP_S)
    stopped = announcing(node, stopped)
    try:
        node.train(stopped)
    except Stopped:  # while the sims were being set up: nothing learned, nothing to save
        pass
    except EnvUnavailable as err:
        if stopped():
            node.get_logger().info(f"{err} as the trainer stopped: the same output resumes it")
            return 0
        node.get_logger().error(f"{err}: the run ended early; the same output resumes it")
        return 1
    return 0


def main(args: list[str] | None = None) -> int:
    return run(TrainerNode, args, work=train_until_done)


def _scalars_folder(output: str, tensorboard: bool, tensorboard_log: str) -> str | None:
    """Where the run's TensorBoard scalars go: TENSORBOARD_LOG/<output's name> (a folder of
    runs, as SB3's tensorboard_log), else OUTPUT/tensorboard when asked; None: CSV only."""
    if tensorboard_log:
        return str(Path(tensorboard_log) / Path(output).resolve().name)
    return str(Path(output) / "tensorboard") if tensorboard else None


def _copy_policy(out: Path, names: tuple[str, ...]) -> Path:
    """OUTPUT/model.pt: the first of `names` in `out` that exists, with the deployed .npz
    beside it (OUTPUT/model.npz, what a policy node runs without torch)."""
    model = out / "model.pt"
    for name in names:
        chosen = out / name
        if chosen.exists():
            shutil.copyfile(chosen, model)
            if chosen.with_suffix(".npz").exists():
                shutil.copyfile(chosen.with_suffix(".npz"), model.with_suffix(".npz"))
            break
    return model
