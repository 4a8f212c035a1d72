"""Trained models shipped in the package; each has a record in docs/models.md."""

from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parent
FILES = {"td3": "td3.pt", "qlearning": "qlearning.npz", "mc": "monte_carlo.npz"}


def default_model(policy: str) -> Path:
    """Where the shipped model of `policy` lives."""
    return MODELS_DIR / FILES[policy]


def model_path(policy: str, model: str | Path | None = None) -> Path:
    """A model file: `model` itself, the shipped variant it names ('robust' is td3_robust.pt
    for td3), or the shipped default when empty."""
    if not model:
        return default_model(policy)
    default = default_model(policy)
    variant = MODELS_DIR / f"{default.stem}_{model}{default.suffix}"
    if "/" not in str(model) and variant.is_file():
        return variant
    return Path(model)
