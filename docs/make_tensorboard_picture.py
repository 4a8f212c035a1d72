"""Draw docs/tensorboard.png, training.md's picture of a run's TensorBoard scalars: each curve
read back from the event files with TensorBoard's own reader, drawn as its Scalars dashboard
does (the raw points faint, an exponential moving average over them; a curve of a few
points, the evaluations, as it is).

    .venv/bin/python docs/make_tensorboard_picture.py RUN/tensorboard [--title TEXT] [--out PNG]
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

TAGS = (
    "episodes/return",
    "episodes/length",
    "episodes/critic_loss",
    "episodes/actor_loss",
    "episodes/steps_per_s",
    "evals/mean",
    "evals/fall_rate",
    "evals/max",
)
SMOOTHING = 0.9  # TensorBoard's slider


def smoothed(values: list[float]) -> list[float]:
    """TensorBoard's exponential moving average, debiased as its dashboard does."""
    out, last = [], 0.0
    for i, v in enumerate(values, start=1):
        last = SMOOTHING * last + (1 - SMOOTHING) * v
        out.append(last / (1 - SMOOTHING**i))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path, help="a run's tensorboard folder")
    parser.add_argument("--title", default="")
    parser.add_argument("--out", type=Path, default=Path(__file__).with_name("tensorboard.png"))
    args = parser.parse_args()
    events = EventAccumulator(str(args.folder), size_guidance={"scalars": 0})
    events.Reload()
    tags = [t for t in TAGS if t in events.Tags()["scalars"]]
    fig, axes = plt.subplots(2, 4, figsize=(16, 7), squeeze=False)
    for ax, tag in zip(axes.flat, tags):
        points = events.Scalars(tag)
        steps, values = [p.step for p in points], [p.value for p in points]
        if len(points) < 30:  # evaluations: each point as it is
            ax.plot(steps, values, color="tab:orange", linewidth=1.6, marker="o")
        else:
            ax.plot(steps, values, color="tab:orange", alpha=0.25, linewidth=0.8)
            ax.plot(steps, smoothed(values), color="tab:orange", linewidth=1.6)
        ax.set_title(tag, fontsize=10, loc="left")
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=8)
        ax.ticklabel_format(axis="x", style="sci", scilimits=(0, 0))
    for ax in list(axes.flat)[len(tags) :]:
        ax.axis("off")
    fig.suptitle(args.title or str(args.folder), fontsize=11)
    fig.tight_layout()
    fig.savefig(args.out, dpi=80)
    print(args.out)


if __name__ == "__main__":
    main()
