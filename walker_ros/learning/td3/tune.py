"""`walker-ros tune`: Ray Tune over the TD3 recipe, each trial a trainer run in its own folder.

The search file (YAML) names the run's fixed settings and a `space` of trainer parameters,
each a value or a distribution (`loguniform: [low, high]`, `uniform: [low, high]`,
`randint: [low, high]`, `choice: [a, b, ...]`). ASHA stops the trials whose evaluation mean
lags at each rung. Out come OUT/results.csv (a line per trial) and OUT/best.yaml, the best
trial's parameters as a params file the trainer takes. Local by default (`--jobs` trials at
once, one CPU each), or on a cluster with `--address` / `RAY_ADDRESS`.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import os
import sys
import time
from pathlib import Path

import yaml

from walker_ros.learning.common.collection import EnvSpec
from walker_ros.learning.td3.recipes import RECIPES
from walker_ros.learning.td3.td3 import TD3Config
from walker_ros.learning.td3.training import TrainConfig, train_td3

# Trainer parameters a search may vary, and what each sets: TD3Config's field or the run's.
AGENT_PARAMETERS = (
    "actor_lr",
    "batch_size",
    "learning_starts",
    "critic_warmup",
    "hidden",
    "layer_norm",
    "n_step",
)
RUN_PARAMETERS = ("fall_reward", "command_history", "seed")
SETTINGS = {  # the search file's fixed settings and their defaults
    "recipe": "fast",
    "hardcore": False,
    "total_steps": 100_000,
    "eval_interval": 10_000,
    "eval_episodes": 5,
    "samples": 8,
    "search_seed": 0,
    "grace_period": 20_000,
    "reduction_factor": 2,
}
DISTRIBUTIONS = ("loguniform", "uniform", "randint", "choice")
METRIC = "eval_mean"


class SearchError(ValueError):
    """The search file cannot be used; the message says which entry and why."""


@dataclasses.dataclass(frozen=True)
class Search:
    settings: dict
    space: dict


def read_search(path: str | Path) -> Search:
    """The search file's settings (SETTINGS' defaults for those it leaves out) and space."""
    try:
        document = yaml.safe_load(Path(path).read_text()) or {}
    except (OSError, yaml.YAMLError) as err:
        raise SearchError(f"{path}: {err}") from None
    if not isinstance(document, dict):
        raise SearchError(f"{path}: expected a mapping of settings and a space")
    space = document.pop("space", None)
    unknown = sorted(set(document) - set(SETTINGS))
    if unknown:
        raise SearchError(f"{path}: unknown setting {unknown[0]!r}; choose from {list(SETTINGS)}")
    settings = SETTINGS | document
    if settings["recipe"] not in RECIPES:
        raise SearchError(f"{path}: recipe {settings['recipe']!r}; choose from {list(RECIPES)}")
    if not isinstance(space, dict) or not space:
        raise SearchError(f"{path}: `space` must map trainer parameters to values")
    for name, value in space.items():
        if name not in AGENT_PARAMETERS + RUN_PARAMETERS:
            known = list(AGENT_PARAMETERS + RUN_PARAMETERS)
            raise SearchError(f"{path}: space: {name!r} is not tunable; choose from {known}")
        if isinstance(value, dict):
            ((kind, args),) = value.items() if len(value) == 1 else ((None, None),)
            if kind not in DISTRIBUTIONS or not isinstance(args, list) or not args:
                raise SearchError(
                    f"{path}: space: {name}: expected one of {list(DISTRIBUTIONS)} with a list"
                )
    return Search(settings, space)


def param_space(space: dict) -> dict:
    """Ray Tune's search space from the file's."""
    from ray import tune

    def one(value):
        if not isinstance(value, dict):
            return value
        ((kind, args),) = value.items()
        if kind == "choice":
            return tune.choice(args)
        return getattr(tune, kind)(*args)

    return {name: one(value) for name, value in space.items()}


def trial_configs(settings: dict, params: dict, out_dir: str) -> tuple:
    """(EnvSpec, TrainConfig, TD3Config) of one trial: the recipe, then `params`."""
    recipe = RECIPES[settings["recipe"]]
    agent = recipe.td3_settings() | {k: v for k, v in params.items() if k in AGENT_PARAMETERS}
    agent["hidden"] = tuple(agent["hidden"])
    cfg = TrainConfig(
        total_steps=settings["total_steps"],
        seed=params.get("seed", 0),
        out_dir=out_dir,
        checkpoint_interval=settings["total_steps"],
        eval_interval=settings["eval_interval"],
        eval_episodes=settings["eval_episodes"],
        fall_reward=params.get("fall_reward", recipe.fall_reward),
        hardcore=settings["hardcore"],
        collect_in_worker=False,  # one CPU a trial: Tune places and stops it whole
    )
    env = EnvSpec(settings["hardcore"], {}, params.get("command_history", 0))
    return env, cfg, TD3Config(**agent)


def run_trial(params: dict, settings: dict, root: str) -> None:
    """One trial (a Ray Tune function): a trainer run reporting each evaluation."""
    from ray import tune

    folder = Path(root) / "trials" / tune.get_context().get_trial_id()
    env, cfg, agent_cfg = trial_configs(settings, params, str(folder))

    def report(row: dict) -> None:
        tune.report({METRIC: row["mean"], "step": row["step"], "wall_s": row["wall_s"]})

    train_td3(env(), cfg, agent_cfg, log=lambda line: None, on_eval=report)


def status_of(step: int | None, total_steps: int, error: BaseException | None = None) -> str:
    """A trial's end: an error, stopped by ASHA before the last step, or completed."""
    if error is not None:
        return f"error: {type(error).__name__}"
    return "stopped by ASHA" if (step or 0) < total_steps else "completed"


def params_text(config: dict) -> str:
    return ", ".join(f"{k}={v}" for k, v in config.items())


PROGRESS_EVERY_S = 60.0  # a line of progress while trials run


def progress_callback(total_steps: int, samples: int):
    """A Ray Tune callback that prints (to stderr) each trial as it ends and a line a minute."""
    from ray import tune

    def say(text: str) -> None:
        print(f"tune: {text}", file=sys.stderr, flush=True)

    class Progress(tune.Callback):
        def __init__(self):
            self.started = self.said = time.monotonic()
            self.ended = 0

        def _ended(self, trial, failed: bool = False) -> None:
            self.ended += 1
            result = trial.last_result or {}
            step, mean = result.get("step"), result.get(METRIC)
            status = "failed" if failed else status_of(step, total_steps)
            score = "-" if mean is None else f"{mean:.1f}"
            say(
                f"trial {trial.trial_id} ended ({self.ended} of {samples}): eval {score} at "
                f"step {step}, {status}: {params_text(trial.config)}"
            )

        def on_trial_complete(self, iteration, trials, trial, **info):
            self._ended(trial)

        def on_trial_error(self, iteration, trials, trial, **info):
            self._ended(trial, failed=True)

        def on_step_end(self, iteration, trials, **info):
            now = time.monotonic()
            if now - self.said < PROGRESS_EVERY_S:
                return
            self.said = now
            running = sum(t.status == "RUNNING" for t in trials)
            scored = [
                t.last_result for t in trials if (t.last_result or {}).get(METRIC) is not None
            ]
            best = max(scored, key=lambda r: (r["step"], r[METRIC]), default=None)
            lead = "" if best is None else f"; ahead: {best[METRIC]:.1f} at step {best['step']}"
            minutes = f"{(now - self.started) / 60:.1f} min"
            say(f"{minutes}, {self.ended} of {samples} trials ended, {running} running{lead}")

    return Progress()


def run_search(
    search: Search, out: Path, jobs: int, address: str | None = None
) -> tuple[list[dict], dict]:
    """Run the trials; (a row per trial, the best trial's row). The trials' TensorBoard logs
    (Ray Tune's) are under OUT/ray/tune."""
    from walker_ros.evaluation.fanout import Fanout

    s = search.settings
    out = out.resolve()
    with Fanout(jobs, address, always_ray=True):  # Ray Tune, also for one trial at a time
        from ray import tune  # imported once the Fanout has set up a local Ray's environment
        from ray.tune.schedulers import ASHAScheduler
        from ray.tune.search.basic_variant import BasicVariantGenerator

        scheduler = ASHAScheduler(
            time_attr="step",
            max_t=s["total_steps"],
            grace_period=s["grace_period"],
            reduction_factor=s["reduction_factor"],
        )
        trainable = tune.with_parameters(run_trial, settings=s, root=str(out))
        tuner = tune.Tuner(
            tune.with_resources(trainable, {"cpu": 1}),
            param_space=param_space(search.space),
            tune_config=tune.TuneConfig(
                metric=METRIC,
                mode="max",
                scheduler=scheduler,
                num_samples=s["samples"],
                search_alg=BasicVariantGenerator(random_state=s["search_seed"]),
                reuse_actors=True,  # a trial process imports torch once, not once a trial
            ),
            run_config=tune.RunConfig(
                name="tune",
                storage_path=str(out / "ray"),
                verbose=0,
                callbacks=[progress_callback(s["total_steps"], s["samples"])],
            ),
        )
        print(f"TensorBoard: tensorboard --logdir {out / 'ray' / 'tune'}", file=sys.stderr)
        # Tune's own header would name its temporary staging folder as the TensorBoard one;
        # its older output engine at verbose=0 prints none.
        chosen = "RAY_AIR_NEW_OUTPUT" in os.environ  # the user's choice stands
        os.environ.setdefault("RAY_AIR_NEW_OUTPUT", "0")
        try:
            grid = tuner.fit()
        finally:
            if not chosen:
                del os.environ["RAY_AIR_NEW_OUTPUT"]
    rows = []
    for result in grid:
        metrics = result.metrics or {}
        status = status_of(metrics.get("step"), s["total_steps"], result.error)
        rows.append(
            {
                "trial": metrics.get("trial_id", ""),
                **{f"param.{k}": v for k, v in result.config.items()},
                "last_step": metrics.get("step"),
                METRIC: metrics.get(METRIC),
                "status": status,
            }
        )
    scored = [r for r in rows if r[METRIC] is not None]
    if not scored:
        errors = sorted({r["status"] for r in rows if r["status"].startswith("error")})
        raise SearchError(f"no trial reached an evaluation ({', '.join(errors) or 'no errors'})")
    return rows, max(scored, key=rank)


def rank(row: dict) -> tuple:
    """ASHA's order: the trials that went furthest, then their last evaluation mean."""
    return (row["last_step"], row[METRIC])


def best_params_file(search: Search, best: dict, out: Path) -> str:
    """The best trial as the trainer's params file."""
    params = {"algorithm": "td3", "recipe": search.settings["recipe"]}
    params["hardcore"] = search.settings["hardcore"]
    params |= {k.removeprefix("param."): v for k, v in best.items() if k.startswith("param.")}
    if "hidden" in params:
        params["hidden"] = list(params["hidden"])
    params["output"] = str(out / "best_run")
    header = (
        f"# walker-ros tune: the best of {search.settings['samples']} trials (evaluation mean "
        f"{best[METRIC]:.1f} at step {best['last_step']}).\n"
        f"#   walker-ros trainer --ros-args --params-file {out / 'best.yaml'}\n"
    )
    return header + yaml.safe_dump({"trainer": {"ros__parameters": params}}, sort_keys=False)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--space", required=True, help="the search file (config/tune_td3.yaml)")
    parser.add_argument("--out", default="runs/tune", help="results, best.yaml, trials/")
    parser.add_argument("--samples", type=int, help="trials (default: the file's)")
    parser.add_argument("--total-steps", type=int, help="env steps a trial (default: the file's)")
    parser.add_argument(
        "--jobs", type=int, default=min(2, os.cpu_count() or 1), help="trials at once, locally"
    )
    parser.add_argument(
        "--address", help="a Ray cluster to run on (host:port of its head; default $RAY_ADDRESS)"
    )


def main(args: argparse.Namespace) -> int:
    """Search the TD3 recipe's parameters with Ray Tune (ASHA on the evaluation mean)."""
    try:
        search = read_search(args.space)
    except SearchError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    overrides = {"samples": args.samples, "total_steps": args.total_steps}
    search.settings.update({k: v for k, v in overrides.items() if v is not None})
    settings = search.settings
    if args.jobs < 1 or settings["samples"] < 1:
        print("error: --jobs and samples must be at least 1", file=sys.stderr)
        return 2
    if not 0 < settings["eval_interval"] <= settings["grace_period"] <= settings["total_steps"]:
        print(
            "error: need 0 < eval_interval <= grace_period <= total_steps, got "
            f"{settings['eval_interval']}, {settings['grace_period']}, {settings['total_steps']}",
            file=sys.stderr,
        )
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:
        rows, best = run_search(search, out, args.jobs, args.address)
    except SearchError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    fields = list(dict.fromkeys(k for row in rows for k in row))
    with open(out / "results.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fields)
        writer.writeheader()
        writer.writerows(rows)
    (out / "best.yaml").write_text(best_params_file(search, best, out))
    for row in sorted(rows, key=lambda r: rank(r) if r[METRIC] is not None else (-1, 0.0))[::-1]:
        params = params_text({k[6:]: v for k, v in row.items() if k.startswith("param.")})
        mean = "-" if row[METRIC] is None else f"{row[METRIC]:.1f}"
        print(f"{row['trial']}: eval {mean} at step {row['last_step']}, {row['status']}: {params}")
    print(f"results: {out / 'results.csv'}; best: {out / 'best.yaml'}")
    return 0
