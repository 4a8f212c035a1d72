"""Trained models shipped in the package; each has a record in docs/models.md."""

from pathlib import Path

MODELS_DIR = Path(__file__).resolve().parent
# Per policy, the shipped models by name, the default first: TD3's robust model is better on
# every row of the robustness suite, nominal included (docs/models.md).
SHIPPED = {
    "td3": {"robust": "td3_robust.pt", "nominal": "td3.pt", "hardcore": "td3_hardcore.pt"},
    "qlearning": {"nominal": "qlearning.npz"},
    "mc": {"nominal": "monte_carlo.npz"},
}


def default_model(policy: str) -> Path:
    """Where the shipped default model of `policy` lives (td3: the robust one)."""
    return MODELS_DIR / next(iter(SHIPPED[policy].values()))


def model_path(policy: str, model: str | Path | None = None) -> Path:
    """A model file: `model` itself, the shipped model it names (td3: 'robust', 'nominal'),
    or the shipped default when empty."""
    if not model:
        return default_model(policy)
    named = SHIPPED.get(policy, {}).get(str(model))
    return MODELS_DIR / named if named else Path(model)
