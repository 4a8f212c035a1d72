"""Every benchmark in bench/, rerun on this machine, as one Markdown table with the CPU named.

Runs each bench one after the other (two at once would disturb each other's timings), keeps
each one's output in OUT/<bench>.txt and turns what it printed into rows: benchmark, figure,
the baseline measured in the same run, their ratio. The full run is each bench's defaults but
for a 5-minute soak, one time_to_solve seed, 10 episodes a model under load and recipe_speed in
fp32 only (bf16 too where the CPU has it natively): 27 minutes on a 2-core AMD EPYC (AVX2).
--only reruns some benches and takes the others' rows from the outputs kept in OUT (the table
says which). --smoke runs every bench for seconds, to check the report, not to measure. Not a
test.

Usage: python bench/report.py [--smoke] [--out runs/bench_report] [--table FILE]
           [--only lockstep td3_speed ...]
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

from walker_ros.learning.common.hardware import cpu_flags, cpu_name, native_bf16

BENCH = Path(__file__).resolve().parent
ISA_FLAGS = ("avx2", "avx512f", "avx512_bf16", "amx_bf16")
# One domain for the benches, one after the other: the caller's (the smoke test's), else 90.
DOMAIN_ID = int(os.environ.get("ROS_DOMAIN_ID", "90"))
NUMBER = r"[-+]?(?:[\d.]+|inf|nan)"

Row = tuple[str, str, str, str]  # benchmark, figure, baseline, ratio


def lines(pattern: str, text: str) -> list[re.Match]:
    """Every line of `text` that `pattern` (NUMBER as {n}) matches from its start to its end."""
    return list(re.finditer(f"^{pattern.replace('{n}', NUMBER)}$", text, re.MULTILINE))


def line(pattern: str, text: str) -> re.Match | None:
    return next(iter(lines(pattern, text)), None)


def commas(number: str) -> str:
    """'1234.5' as '1,234.5', with as many decimals as printed."""
    return f"{float(number):,.{len(number.partition('.')[2])}f}"


def fanout_cost_rows(text: str) -> list[Row]:
    suite = line(r"CPU: .*; (?P<rows>\d+) rows x (?P<episodes>\d+) episodes", text)
    serial = line(r"in this process: (?P<s>{n}) s", text)
    ray = line(r"local Ray, (?P<cpus>\d+) CPUs: start (?P<start>{n}) s, stop (?P<stop>{n}) s", text)
    tasks = line(r"as Ray tasks: (?P<s>{n}) s \((?P<ratio>{n})x in process\)", text)
    whole = line(r"with start and stop: (?P<s>{n}) s \((?P<ratio>{n})x in process\)", text)
    if not (suite and serial and ray and tasks and whole):
        return []
    return [
        (
            f"`bench/fanout_cost.py`, robustness suite ({suite['rows']} rows x "
            f"{suite['episodes']} episodes) as Ray tasks, {ray['cpus']} CPUs",
            f"{tasks['s']} s; {whole['s']} s with Ray's start ({ray['start']} s) and stop "
            f"({ray['stop']} s)",
            f"in this process, {serial['s']} s",
            f"{tasks['ratio']}x; {whole['ratio']}x with start and stop",
        )
    ]


def ga_speed_rows(text: str) -> list[Row]:
    run = line(r"CPU: .*; population (?P<population>\d+), (?P<generations>.*)", text)
    serial = line(
        r"in this process\s+(?P<rate>{n}) generations/min\s+(?P<steps>{n}) env steps/s.*", text
    )
    rays = lines(
        r"local Ray, (?P<cpus>\d+) CPUs?\s+(?P<rate>{n}) generations/min\s+(?P<steps>{n}) env "
        r"steps/s\s+(?P<ratio>{n})x \(start (?P<start>{n}) s, stop (?P<stop>{n}) s\)",
        text,
    )
    if not (run and serial):
        return []
    return [
        (
            f"`bench/ga_speed.py`, genetic algorithm (population {run['population']}, "
            f"{run['generations']}), fitness as Ray tasks on {ray['cpus']} CPU"
            f"{'s' * (ray['cpus'] != '1')}",
            f"{ray['rate']} generations/min ({commas(ray['steps'])} env steps/s)",
            f"in this process, {serial['rate']} generations/min",
            f"{ray['ratio']}x (Ray's start {ray['start']} s, stop {ray['stop']} s, not in it)",
        )
        for ray in rays
    ]


def memory_speed_rows(text: str) -> list[Row]:
    figures = lines(
        r"(?P<name>no memory|LSTM over \d+ steps), (?P<mode>eager|compiled)\s+(?P<rate>{n}) "
        r"updates/s\s+(?P<ratio>{n})x",
        text,
    )
    if not figures:
        return []
    first = figures[0]
    return [
        (
            f"`bench/memory_speed.py`, TD3 updates (fast nets), {row['name']}, {row['mode']}",
            f"{row['rate']} updates/s",
            f"{first['name']}, {first['mode']}, {first['rate']} updates/s",
            f"{row['ratio']}x",
        )
        for row in figures[1:]
    ]


def lockstep_rows(text: str) -> list[Row]:
    raw = line(r"raw gymnasium\s+(?P<rate>{n}) steps/s\s+1.00x", text)
    loops = lines(
        r"lockstep, (?P<n>\d) process(es)?\s+(?P<rate>{n}) steps/s\s+(?P<ratio>{n}x)", text
    )
    alone = line(r"messages only\s+{n} loops/s\s+\((?P<us>{n}) us a step\)", text)
    ceiling = line(
        r"1-process ceiling\s+{n} steps/s\s+(?P<ratio>{n}x) \(physics \+ messages\)", text
    )
    rows = []
    for loop in loops if raw else []:
        label = "sim + random policy, 1 process" if loop["n"] == "1" else f"{loop['n']} processes"
        rows.append(
            (
                f"`bench/lockstep.py`, {label}",
                f"{commas(loop['rate'])} steps/s",
                f"raw Gymnasium {commas(raw['rate'])} steps/s",
                loop["ratio"],
            )
        )
    if alone and ceiling:
        rows.append(
            (
                "`bench/lockstep.py`, the messages alone (no physics, no Python work)",
                f"{alone['us']} us a step",
                "",
                f"ceiling {ceiling['ratio']} in 1 process",
            )
        )
    return rows


def policy_footprint_rows(text: str) -> list[Row]:
    sim = line(r"\s*sim \(baseline\)\s+(?P<rss>{n})\s*", text)
    policies = lines(
        r"\s*(?P<name>\S+_policy)\s+(?P<rss>{n})\s+(?P<ready>{n})\s+(?P<first>{n})", text
    )
    if not (sim and policies):
        return []
    return [
        (
            f"`bench/policy_footprint.py`: {m['name']} beside a realtime sim, default model",
            f"RSS {m['rss']} MiB, ready {m['ready']} s, first command {m['first']} s",
            f"sim {sim['rss']} MiB",
            f"{float(m['rss']) / float(sim['rss']):.2f}x",
        )
        for m in policies
    ]


def realtime_under_load_rows(text: str) -> list[Row]:
    setup = line(
        r".*, (?P<busy>\d+) busy processes, real_time_factor (?P<rate>{n}), "
        r"(?P<terrain>\w+) terrain(, (?P<policy>\w+)_policy)?",
        text,
    )
    models = lines(
        r"\s*(?P<model>\S+): (?P<fell>\d+) of (?P<episodes>\d+) episodes fell, mean return "
        r"(?P<mean>{n}) \(lockstep in process: (?P<lockstep_fell>\d+) fell, mean "
        r"(?P<lockstep_mean>{n})\); (?P<held>no new command for .*? in a row); .*",
        text,
    )
    suite_rows = lines(r"\s+(?P<row>[^:]+): (?P<held>no new command for .*? in a row); .*", text)
    rows = [
        (
            f"`bench/realtime_under_load.py`, sim (realtime x{float(setup['rate']):g}) + "
            f"{setup['policy'] or 'td3'}_policy ({model['model']}), 2 processes beside "
            f"{setup['busy']} busy ones, "
            f"{setup['terrain']} terrain",
            f"{model['fell']} of {model['episodes']} episodes fell, mean return "
            f"{model['mean']}; {model['held']}",
            f"lockstep in process: {model['lockstep_fell']} fell, mean {model['lockstep_mean']}",
            "",
        )
        for model in (models if setup else [])
    ]
    rows += [
        (
            f"`bench/realtime_under_load.py`, in process, the suite's {suite['row']} row",
            suite["held"],
            "",
            "",
        )
        for suite in suite_rows
    ]
    return rows


def recipe_speed_rows(text: str) -> list[Row]:
    runs = lines(
        r"(?P<recipe>\S+)\s+(?P<precision>fp32|bf16)\s+(?P<updates>eager|compiled)\s+"
        r"(?P<collection>inline|worker)\s+(?P<rate>{n})\s+(?P<ratio>{n}x)",
        text,
    )
    compiles = lines(r"compiling \((?P<recipe>\S+), fp32\): (?P<s>{n}) s", text)

    def described(run: re.Match) -> str:
        return f"{run['recipe']} {run['precision']}, {run['updates']}, {run['collection']}"

    rows = [
        (
            f"`bench/recipe_speed.py`, {described(run)}",
            f"{commas(run['rate'])} env steps/s learning",
            "" if run is runs[0] else f"{described(runs[0])}, {commas(runs[0]['rate'])}",
            run["ratio"],
        )
        for run in runs
    ]
    rows += [
        (
            f"`bench/recipe_speed.py`, compiling the {run['recipe']} recipe's updates (fp32)",
            f"{run['s']} s",
            "",
            "",
        )
        for run in compiles
    ]
    return rows


def recorder_rows(text: str) -> list[Row]:
    setup = line(r"median of \d+ rounds of {n} s, (?P<storage>\w+)", text)
    without = line(r"lockstep, 1 process\s+(?P<rate>{n}) steps/s\s+{n} us CPU/step\s+1.00x", text)
    recorded = line(
        r"\s+\+ recorder \((?P<where>own|same) process\)\s+(?P<rate>{n}) steps/s\s+{n} us "
        r"CPU/step\s+(?P<ratio>{n}x) steps/s, (?P<cpu>{n}x) CPU/step \(cost (?P<cost>{n}%) .*",
        text,
    )
    bags = line(r"messages in the bags: (?P<messages>\d+), (?P<verdict>.*)", text)
    if not (setup and without and recorded and bags):
        return []
    where = "in its own process" if recorded["where"] == "own" else "in the loop's process"
    return [
        (
            f"`bench/recorder.py`, recorder {where} ({setup['storage'].upper()})",
            f"{commas(recorded['rate'])} steps/s, {commas(bags['messages'])} messages in the "
            f"bags, {bags['verdict']}",
            f"{commas(without['rate'])} steps/s without it",
            f"{recorded['ratio']} (cost {recorded['cost']}; CPU/step {recorded['cpu']})",
        )
    ]


def soak_rows(text: str) -> list[Row]:
    setup = line(r".*, \d+ cores, (?P<minutes>{n}) min, x(?P<rate>{n})", text)
    growths = lines(r"\s*(?P<name>\S+): RSS .* growth after warm-up (?P<growth>{n}%)", text)
    bag = line(
        r"bag: steps 1-(?P<last>\d+), (?P<complete>.*); (?P<episodes>\d+) episode summaries "
        r".*; steps after the last summary: (?P<after>{n}) .*",
        text,
    )
    if not (setup and growths and bag):
        return []
    growth = ", ".join(f"{g['name']} {g['growth']}" for g in growths)
    return [
        (
            f"`bench/soak.py --minutes {setup['minutes']}`: sim (realtime x{setup['rate']}) + "
            "td3_policy + recorder, 3 processes",
            f"RSS growth after warm-up: {growth}; bag steps 1-{commas(bag['last'])} "
            f"{bag['complete']}, {bag['episodes']} episode summaries, {bag['after']} steps "
            "after the last (<= 1601: the episode running at the stop)",
            "",
            "",
        )
    ]


def td3_speed_rows(text: str) -> list[Row]:
    setup = line(r"batch (?P<batch>\d+), (?P<threads>\d+) thread\(s\), .*", text)
    sb3 = line(r"stable-baselines3 TD3\s+(?P<rate>{n}) steps/s\s+1.00x", text)
    ours = line(r"walker_ros TD3\s+(?P<rate>{n}) steps/s\s+(?P<ratio>{n}x)", text)
    if not (setup and sb3 and ours):
        return []
    threads = "1 thread" if setup["threads"] == "1" else f"{setup['threads']} threads"
    return [
        (
            f"`bench/td3_speed.py`, batch {setup['batch']}, {threads}",
            f"{ours['rate']} env steps/s",
            f"Stable-Baselines3 TD3 {sb3['rate']}",
            ours["ratio"],
        )
    ]


def time_to_solve_rows(text: str) -> list[Row]:
    fast = line(r"fast recipe, eager: (?P<rate>{n}) env steps/s -> (?P<min>{n}) min to solve", text)
    setup = line(r"seeds \[.*\]: the (?P<recipe>\S+) recipe, (?P<updates>\w+) updates", text)
    solved = lines(
        r"\s*(?P<seed>\d+)\s+(?P<steps>\d+)\s+(?P<min>{n})\s+{n}\s+(?P<fast_min>{n})\s+"
        r"(?P<ratio>{n}x)\s+(?P<classic>{n}x)\s+(?P<mean>{n})\s+\S+",
        text,
    )
    unsolved = lines(r"\s*(?P<seed>\d+)\s+not solved in (?P<steps>\d+)", text)
    peers = lines(r"(?P<peer>.+) \(Zoo\): (?P<rate>{n}) env steps/s -> (?P<min>{n}) min", text)
    estimates = {
        m["peer"]: m["ratio"] for m in lines(r"(?P<peer>.+) estimate: (?P<ratio>{n}x) .*", text)
    }
    if not (fast and setup):
        return []
    training = f"`bench/time_to_solve.py`, {setup['recipe']} recipe, {setup['updates']} updates"
    baseline = "the fast recipe eager, plain critics:"
    measured = f"{baseline} {fast['min']} min (170k steps at {fast['rate']} steps/s)"
    rows = [
        (
            f"{training}, seed {seed['seed']}",
            f"{commas(seed['steps'])} steps, {seed['min']} min to a confirmed >= 300 "
            f"(check {seed['mean']})",
            f"{baseline} {seed['fast_min']} min (170k steps at its speed beside the seed)",
            f"{seed['ratio']} (to the classic recipe: {seed['classic']})",
        )
        for seed in solved
    ]
    rows += [
        (
            f"{training}, seed {seed['seed']}",
            f"not solved in {commas(seed['steps'])} steps",
            measured,
            "",
        )
        for seed in unsolved
    ]
    rows += [
        (
            f"`bench/time_to_solve.py`, {peer['peer']} with the RL Zoo's settings, estimated",
            f"{peer['rate']} env steps/s: {commas(peer['min'])} min for the Zoo's steps",
            measured,
            estimates.get(peer["peer"], ""),
        )
        for peer in peers
    ]
    return rows


def trainer_over_ros_rows(text: str) -> list[Row]:
    sims = lines(
        r"\s*(?P<sims>\d+)\s+(?P<collection>{n})\s+(?P<collection_ratio>{n}x)\s+"
        r"(?P<learning>{n})\s+(?P<learning_ratio>{n}x)",
        text,
    )

    def from_sims(row: re.Match) -> str:
        return f"{row['sims']} lockstep sim{'' if row['sims'] == '1' else 's'}"

    def rates(row: re.Match) -> str:
        return f"{row['collection']} env steps/s collecting, {row['learning']} learning"

    return [
        (
            f"`bench/trainer_over_ros.py`, one trainer from {from_sims(row)}",
            rates(row),
            "" if row is sims[0] else f"from {from_sims(sims[0])}: {rates(sims[0])}",
            f"{row['collection_ratio']} collecting, {row['learning_ratio']} learning",
        )
        for row in sims
    ]


@dataclass(frozen=True)
class Bench:
    """How the report runs one bench ({work}: its own folder, emptied first) and reads it."""

    full: list[str]
    smoke: list[str]
    parse: Callable[[str], list[Row]]
    results: tuple[int, ...] = (0,)  # exit codes that are results, not failures


# bf16 only where it is native: emulated, it takes long and says only that it is slow
PRECISIONS = ["fp32", "bf16"] if native_bf16() else ["fp32"]

# smoke arguments: tests/test_benches.py's SMOKE
BENCHES = {
    "fanout_cost": Bench([], ["--episodes", "1", "--jobs", "2", "--rows", "2"], fanout_cost_rows),
    "ga_speed": Bench(
        [], ["--generations", "1", "--population", "4", "--jobs", "1"], ga_speed_rows
    ),
    "lockstep": Bench([], ["--seconds", "1"], lockstep_rows),
    "memory_speed": Bench(
        [], ["--updates", "5", "--memories", "0", "6", "--no-compile"], memory_speed_rows
    ),
    "policy_footprint": Bench([], ["--policies", "td3", "--settle", "0.5"], policy_footprint_rows),
    "realtime_under_load": Bench(
        ["--episodes", "10"],
        [
            *("--busy", "0", "--episodes", "1", "--models", "nominal", "--rate", "8"),
            *("--hardcore", "--suite-steps", "2000"),
        ],
        realtime_under_load_rows,
    ),
    "recipe_speed": Bench(
        ["--precisions", *PRECISIONS],
        [
            *("--steps", "200", "--recipes", "fast", "--precisions", "fp32"),
            *("--learning-starts", "200", "--warm", "20"),
        ],
        recipe_speed_rows,
    ),
    "recorder": Bench([], ["--seconds", "1", "--rounds", "1"], recorder_rows),
    "soak": Bench(
        ["--minutes", "5", "--out", "{work}"], ["--minutes", "0.1", "--out", "{work}"], soak_rows
    ),
    "td3_speed": Bench([], ["--steps", "20", "--warmup", "10"], td3_speed_rows),
    "time_to_solve": Bench(
        ["--seeds", "0", "--out", "{work}/runs", "--plot", "{work}/curve.png"],
        [
            *("--seeds", "0", "--max-steps", "300", "--out", "{work}/runs"),
            *("--peer-steps", "70", "--peers", "SB3 TD3", "--speed-steps", "100"),
            *("--speed-starts", "200", "--speed-warm", "20", "--plot", "{work}/curve.png"),
        ],
        time_to_solve_rows,
        results=(0, 1),  # 1: the median seed missed the goal, or did not solve
    ),
    "trainer_over_ros": Bench(
        [], ["--sims", "1", "--steps", "50", "--start", "100"], trainer_over_ros_rows
    ),
}


def table_rows(name: str, text: str) -> list[Row]:
    """The bench's rows from its output, or one saying there were none."""
    return BENCHES[name].parse(text) or [(f"`bench/{name}.py`", "no figure found", "", "")]


def run(name: str, args: list[str], out: Path) -> subprocess.CompletedProcess:
    """One bench, in its own emptied folder out/<name>/."""
    work = out / name
    shutil.rmtree(work, ignore_errors=True)  # a training run there would resume
    env = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", **os.environ}
    env["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
    command = [sys.executable, str(BENCH / f"{name}.py")]
    command += [arg.format(work=work) for arg in args]
    return subprocess.run(command, capture_output=True, text=True, env=env)


def isa_flags() -> list[str]:
    present = cpu_flags()
    return [flag for flag in ISA_FLAGS if flag in present]


def commit() -> str:
    try:
        result = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=BENCH
        )
    except OSError:
        return "unknown"
    return result.stdout.strip() if result.returncode == 0 else "unknown"


def machine(smoke: bool) -> str:
    """One line: the CPU, its cores and ISA, the date and the commit measured."""
    flags = ", ".join(isa_flags()) or "no AVX2"
    date = datetime.now(UTC).strftime("%Y-%m-%d")
    smoke_note = "; smoke run: figures meaningless" if smoke else ""
    return (
        f"Measured on {cpu_name()}, {os.cpu_count()} cores ({flags}), {date} (UTC), "
        f"commit {commit()}{smoke_note}"
    )


def markdown(table: list[Row]) -> str:
    header = ["| benchmark | figure | baseline | ratio |", "|---|---|---|---|"]
    return "\n".join(header + ["| " + " | ".join(row) + " |" for row in table])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help="seconds-long runs: checks only")
    parser.add_argument("--out", type=Path, default=Path("runs/bench_report"), help="outputs")
    parser.add_argument("--table", type=Path, default=None, help="the table (OUT/table.md)")
    parser.add_argument(
        "--only",
        nargs="+",
        choices=list(BENCHES),
        help="rerun these; the others' rows come from their outputs kept in OUT",
    )
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    measured = machine(args.smoke)  # before the benches: the commit they ran
    table, failed, kept = [], [], []
    for name, bench in BENCHES.items():
        output = args.out / f"{name}.txt"  # the last successful run's
        if args.only and name not in args.only:
            if output.is_file():
                table += table_rows(name, output.read_text())
                kept.append(name)
            continue
        arguments = bench.smoke if args.smoke else bench.full
        start = time.monotonic()
        result = run(name, arguments, args.out)
        minutes = (time.monotonic() - start) / 60
        print(f"{name}: exit {result.returncode}, {minutes:.1f} min", file=sys.stderr, flush=True)
        if result.returncode in bench.results:
            output.write_text(result.stdout)
            table += table_rows(name, result.stdout)
        else:
            failed.append(name)
            table.append((f"`bench/{name}.py`", f"failed (exit {result.returncode})", "", ""))
            print(result.stderr[-2000:], file=sys.stderr)  # the end of its errors
    if kept:
        measured += f"; kept from an earlier run in {args.out}: {', '.join(kept)}"
    report = f"{measured}\n\n{markdown(table)}\n"
    print(report, end="")
    table_path = args.table or args.out / "table.md"
    table_path.parent.mkdir(parents=True, exist_ok=True)
    table_path.write_text(report)
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
