"""Trained models shipped in the package; each has a record in docs/models.md."""

from pathlib import Path

from walker_ros.errors import ModelError

MODELS_DIR = Path(__file__).resolve().parent
# Per policy, the shipped models by name, the default first: TD3's robust model is better on
# every row of the robustness suite, nominal included (docs/models.md).
SHIPPED = {
    "td3": {
        "robust": "td3_robust.pt",
        "nominal": "td3.pt",
        "hardcore": "td3_hardcore.pt",
        "late": "td3_late.pt",
    },
    "lstm": {"nominal": "lstm.pt"},
    "qlearning": {"nominal": "qlearning.npz"},
    "mc": {"nominal": "monte_carlo.npz"},
    "ga": {"nominal": "ga.npz"},
    "dqn": {"nominal": "dqn.pt"},
}


def default_model(policy: str) -> Path:
    """Where the shipped default model of `policy` lives (td3: the robust one)."""
    if policy not in SHIPPED:
        raise ModelError(
            f"no shipped model for the {policy} policy: the shipped models are for "
            f"{', '.join(SHIPPED)}"
        )
    return MODELS_DIR / next(iter(SHIPPED[policy].values()))


def model_path(policy: str, model: str | Path | None = None) -> Path:
    """A model file: `model` itself, the shipped model it names (td3: 'robust', 'nominal'),
    or the shipped default when empty. ModelError for a name that is neither a file nor
    shipped, naming the shipped ones."""
    if not model:
        return default_model(policy)
    named = SHIPPED.get(policy, {}).get(str(model))
    if named:
        return MODELS_DIR / named
    path = Path(model)
    if not path.exists():
        shipped = ", ".join(SHIPPED.get(policy, {})) or "none"
        raise ModelError(f"{model}: model file not found (shipped {policy} models: {shipped})")
    return path
