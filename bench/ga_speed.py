"""How fast the genetic algorithm evolves here: the same generations played in this process, then
as Ray tasks on a local Ray of 1 and of N CPUs, in one run; each must end on the same population.
Not a test.

Usage: python bench/ga_speed.py [--generations 10] [--population 64] [--jobs 2] [--start CKPT]
(`--start` plays on from a run's checkpoint.npz, where the walkers walk: longer episodes)
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from walker_ros.evaluation.fanout import Fanout
from walker_ros.learning.common.hardware import cpu_name
from walker_ros.learning.evolution.evolution import EvolutionConfig
from walker_ros.learning.evolution.training import train_evolution


def timed(config: EvolutionConfig, start: Path | None, fan: Fanout) -> tuple[float, int, dict]:
    """Seconds and env steps of config.generations more generations, and the state at the end."""
    with tempfile.TemporaryDirectory() as out:
        begun, begun_steps = 0, 0
        if start is not None:
            shutil.copyfile(start, Path(out) / "checkpoint.npz")
            with np.load(start) as state:
                begun, begun_steps = int(state["generation"]), int(state["env_steps"])
        config = EvolutionConfig(**{**vars(config), "generations": begun + config.generations})
        clock = time.perf_counter()
        evolution = train_evolution(config, out, fan, log=lambda _: None)
        seconds = time.perf_counter() - clock
        return seconds, evolution.env_steps - begun_steps, evolution.state()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--generations", type=int, default=10)
    parser.add_argument("--population", type=int, default=64)
    parser.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument("--start", type=Path, default=None, help="a run's checkpoint.npz")
    args = parser.parse_args()
    config = EvolutionConfig(
        population=args.population,
        generations=args.generations,
        elite=min(8, args.population - 1),
        eval_interval=0,
    )
    where = f"from {args.start}" if args.start else "from scratch"
    print(
        f"CPU: {cpu_name()}, {os.cpu_count()} cores; population {args.population}, "
        f"{args.generations} generation{'s' * (args.generations != 1)} {where}"
    )
    serial_s, steps, serial_state = timed(config, args.start, Fanout(1))
    print(f"{'in this process':<22}{60 * args.generations / serial_s:8.2f} generations/min "
          f"{steps / serial_s:8.0f} env steps/s  1.00x")  # fmt: skip
    same = True
    for cpus in sorted({1, args.jobs}):
        clock = time.perf_counter()
        with Fanout(cpus, always_ray=True) as fan:
            started = time.perf_counter() - clock
            seconds, _, state = timed(config, args.start, fan)
            stopping = time.perf_counter()
        stopped = time.perf_counter() - stopping
        same &= all(np.array_equal(state[k], v) for k, v in serial_state.items())
        label = f"local Ray, {cpus} CPU{'s' * (cpus > 1)}"
        print(f"{label:<22}{60 * args.generations / seconds:8.2f} generations/min "
              f"{steps / seconds:8.0f} env steps/s  {serial_s / seconds:.2f}x "
              f"(start {started:.1f} s, stop {stopped:.1f} s)")  # fmt: skip
    print(f"same population as in this process: {'yes' if same else 'NO'}")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
