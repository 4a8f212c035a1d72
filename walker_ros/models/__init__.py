"""Trained models shipped in the package; each has a record in docs/models.md."""

from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parent
FILES = {"td3": "td3.pt", "qlearning": "qlearning.npz", "mc": "monte_carlo.npz"}


def default_model(policy: str) -> Path:
    """Where the shipped model of `policy` lives."""
    return MODELS_DIR / FILES[policy]
