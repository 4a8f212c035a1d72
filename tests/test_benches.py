"""Every benchmark in bench/ runs in a seconds-long smoke mode, so none can rot: each exits
cleanly and prints its figures (the figures themselves are measured by running the benches,
never here)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from scripts import load_script

from walker_ros.testing import next_domain_id

BENCH = Path(__file__).resolve().parents[1] / "bench"
SAMPLES = Path(__file__).resolve().parent / "data" / "bench_samples"  # their smoke outputs

# bench: (tiny arguments, a line its report always has); time_to_solve exits 1 when the
# median seed is not solved within the goal, as none can be in 300 steps. Its smoke run is
# test_the_time_to_solve_seeds_run_as_ray_tasks, with these arguments and its Ray's; it times
# the torch peer alone (SBX's two peers differ only in their constructors and cost two JAX
# compiles, minutes here: `make bench` runs them).
SMOKE = {
    "fanout_cost.py": (["--episodes", "1", "--jobs", "2", "--rows", "2"], "with start and stop"),
    "ga_speed.py": (["--generations", "1", "--population", "4", "--jobs", "1"], "same population"),
    "lockstep.py": (["--seconds", "1"], "1-process ceiling"),
    "memory_speed.py": (["--updates", "5", "--memories", "0", "6", "--no-compile"], "ratios:"),
    "recipe_speed.py": (
        [
            *("--steps", "200", "--recipes", "fast", "--precisions", "fp32", "--no-compile"),
            *("--learning-starts", "200", "--warm", "20"),
        ],
        "fast-noLN",
    ),
    "recorder.py": (["--seconds", "1", "--rounds", "1"], "messages in the bags"),
    "td3_speed.py": (["--steps", "20", "--warmup", "10"], "walker_ros TD3"),
    "soak.py": (["--minutes", "0.1", "--out", "{tmp}/soak"], "growth after warm-up"),
    "time_to_solve.py": (
        [
            *("--seeds", "0", "--max-steps", "300", "--out", "{tmp}/runs"),
            *("--peer-steps", "40", "--peers", "SB3 TD3", "--speed-steps", "50"),
            *("--speed-starts", "200", "--speed-warm", "20"),
            *("--plot", "{tmp}/curve.png", "--eager"),
        ],
        "SB3 TD3 estimate",
    ),
    "trainer_over_ros.py": (["--sims", "1", "--steps", "50", "--start", "100"], "learning steps/s"),
    "policy_footprint.py": (["--policies", "td3", "--settle", "0.5"], "sim (baseline)"),
    "realtime_under_load.py": (
        [
            *("--busy", "0", "--episodes", "1", "--models", "nominal", "--rate", "8"),
            *("--hardcore", "--suite-steps", "2000"),
        ],
        "in process, the suite's rows",
    ),
    "report.py": (
        ["--smoke", "--out", "{tmp}/report", "--only", "td3_speed"],
        "| benchmark |",
    ),
}


def test_every_bench_has_a_smoke_run():
    assert set(SMOKE) == {path.name for path in BENCH.glob("*.py")}


def test_the_report_reads_every_bench():
    """bench/report.py turns each bench's output into rows, and a cut one into what it holds."""
    report = load_script("bench/report.py")
    assert set(report.BENCHES) == {path.stem for path in BENCH.glob("*.py")} - {"report"}
    for name in report.BENCHES:
        sample = (SAMPLES / f"{name}.txt").read_text().splitlines()
        rows = report.table_rows(name, "\n".join(sample))
        assert rows and all(len(row) == 4 and row[1] != "no figure found" for row in rows), name
        for end in range(len(sample)):
            report.table_rows(name, "\n".join(sample[:end]))
        assert report.table_rows(name, "") == [(f"`bench/{name}.py`", "no figure found", "", "")]


@pytest.mark.slow
@pytest.mark.parametrize("bench", sorted(set(SMOKE) - {"time_to_solve.py"}))
def test_the_bench_runs_in_smoke_mode(bench, tmp_path):
    args, expected = SMOKE[bench]
    args = [arg.format(tmp=tmp_path) for arg in args]
    env = {**os.environ, "ROS_DOMAIN_ID": str(next_domain_id())}
    result = subprocess.run(
        [sys.executable, str(BENCH / bench), *args],
        capture_output=True,
        text=True,
        timeout=600,
        cwd=tmp_path,
        env=env,
    )
    assert result.returncode == 0, result.stdout
    assert expected in result.stdout, result.stdout + result.stderr
    assert "Traceback" not in result.stderr


@pytest.mark.slow
def test_the_time_to_solve_seeds_run_as_ray_tasks(tmp_path):
    summary = tmp_path / "summary.json"
    args, expected = SMOKE["time_to_solve.py"]
    args = [arg.format(tmp=tmp_path) for arg in args]
    args += ["--jobs", "2", "--json", str(summary)]
    env = {**os.environ, "ROS_DOMAIN_ID": str(next_domain_id())}
    env.pop("RAY_ADDRESS", None)
    result = subprocess.run(
        [sys.executable, str(BENCH / "time_to_solve.py"), *args],
        capture_output=True, text=True, timeout=600, cwd=tmp_path, env=env,
    )  # fmt: skip
    assert result.returncode == 1, result.stdout + result.stderr  # none solves in 300 steps
    assert expected in result.stdout and "Traceback" not in result.stderr, result.stderr
    seeds = json.loads(summary.read_text())["seeds"]
    assert [(s["seed"], s["node"]) for s in seeds] == [(0, "127.0.0.1")]
    assert (tmp_path / "runs" / "seed0" / "checkpoint.pt").is_file()
