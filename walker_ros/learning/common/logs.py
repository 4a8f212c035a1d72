"""The run folders' logs: CSV appended row by row, so a resumed run carries on the same file,
and, when asked, the same rows as TensorBoard scalars."""

from __future__ import annotations

import csv
import math
import numbers
import os
import time
from pathlib import Path

EPISODE_FIELDS = ("episode", "step", "return", "length", "outcome", "wall_s", "steps_per_s")
SUMMARY_FIELDS = ("mean", "std", "min", "max", "fall_rate")  # of an evaluation's summary
EVAL_FIELDS = ("step", "episode", *SUMMARY_FIELDS, "wall_s")
# Counters and clocks: a row's x axis or its bookkeeping, not a curve of its own.
NOT_SCALARS = frozenset({"episode", "generation", "step", "env_steps", "wall_s"})


class Scalars:
    """A run's TensorBoard scalars (tensorboardX's event writer): each numeric field of a log's
    rows becomes the tag LOG/FIELD (episodes/return, evals/mean, generations/best, ...) at the
    row's step. A resumed run adds an event file to the same folder; TensorBoard joins them."""

    def __init__(self, folder: str | Path):
        from tensorboardX import SummaryWriter

        self.folder = Path(folder)
        # Event files are named by the second they open: a resume within it needs its own.
        unique = f".{os.getpid()}.{time.monotonic_ns()}"
        self.writer = SummaryWriter(str(self.folder), flush_secs=10, filename_suffix=unique)

    def write(self, log: str, row: dict, step: int) -> None:
        for field, value in row.items():
            if field in NOT_SCALARS or isinstance(value, bool):
                continue
            if isinstance(value, numbers.Real) and not math.isnan(value):  # NaN: no loss yet
                self.writer.add_scalar(f"{log}/{field}", float(value), int(step))

    def close(self) -> None:
        self.writer.close()


class CsvLog:
    """Append-only CSV that survives restarts (header written once: a file an older run began
    keeps its columns), each row also to `scalars` at its `step` field when given."""

    def __init__(
        self,
        path: Path,
        fields: tuple[str, ...],
        scalars: Scalars | None = None,
        step: str = "step",
    ):
        header = read_header(path)
        self.file = path.open("a", newline="")
        self.writer = csv.DictWriter(self.file, fieldnames=header or fields, extrasaction="ignore")
        if not header:
            self.writer.writeheader()
        self.name, self.scalars, self.step = path.stem, scalars, step

    def write(self, row: dict) -> None:
        self.writer.writerow(row)
        self.file.flush()
        if self.scalars is not None:
            self.scalars.write(self.name, row, row[self.step])

    def close(self) -> None:
        self.file.close()


def summary_row(summary: dict) -> dict:
    """An evaluation's summary as its log row's columns."""
    return {k: round(summary[k], 3) for k in SUMMARY_FIELDS}


def read_header(path: Path) -> list[str]:
    """The column names of a log, none when it does not exist or is empty."""
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return next(csv.reader(f), [])


def read_csv(path: Path) -> list[dict]:
    """The rows of a log, none when it does not exist yet."""
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def wall_s_before(checkpoint: dict | None, log: Path) -> float:
    """The training time a run's earlier processes spent up to its checkpoint (0 for a new
    run): wall time counts on across processes. From the checkpoint, which a stop writes after
    the log's last row; a checkpoint from before it kept wall_s: the log's last row."""
    if checkpoint is not None and "wall_s" in checkpoint:
        return float(checkpoint["wall_s"])
    rows = read_csv(log)
    return float(rows[-1]["wall_s"]) if rows else 0.0
