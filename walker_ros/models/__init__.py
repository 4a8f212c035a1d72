"""Trained models shipped in the package; each has a record in docs/models.md."""

from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parent
# Per policy, the shipped models by name; "nominal" is the default.
SHIPPED = {
    "td3": {"nominal": "td3.pt", "robust": "td3_robust.pt"},
    "qlearning": {"nominal": "qlearning.npz"},
    "mc": {"nominal": "monte_carlo.npz"},
}


def default_model(policy: str) -> Path:
    """Where the shipped model of `policy` lives."""
    return MODELS_DIR / SHIPPED[policy]["nominal"]


def model_path(policy: str, model: str | Path | None = None) -> Path:
    """A model file: `model` itself, the shipped model it names (td3: 'nominal', 'robust'),
    or the shipped default when empty."""
    if not model:
        return default_model(policy)
    named = SHIPPED.get(policy, {}).get(str(model))
    return MODELS_DIR / named if named else Path(model)
