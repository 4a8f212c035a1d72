"""The run folders' CSV logs: appended row by row, so a resumed run carries on the same file."""

from __future__ import annotations

import csv
from pathlib import Path

EPISODE_FIELDS = ("episode", "step", "return", "length", "outcome", "wall_s", "steps_per_s")
EVAL_FIELDS = ("step", "episode", "mean", "std", "min", "max", "wall_s")


class CsvLog:
    """Append-only CSV that survives restarts (header written once)."""

    def __init__(self, path: Path, fields: tuple[str, ...]):
        new = not path.exists()
        self.file = path.open("a", newline="")
        self.writer = csv.DictWriter(self.file, fieldnames=fields, extrasaction="ignore")
        if new:
            self.writer.writeheader()

    def write(self, row: dict) -> None:
        self.writer.writerow(row)
        self.file.flush()

    def close(self) -> None:
        self.file.close()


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
