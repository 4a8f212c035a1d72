"""Trained models shipped in the package; each has a record in docs/models.md.

The torch learners' models ship twice: the `.npz` a policy node runs with numpy alone (what
SHIPPED names; walker_ros.deployment.numpy_policies) and the `.pt` it was written from, which
training reads (a run's init_policy, fine-tuning: torch_model_path)."""

from pathlib import Path

from walker_ros.errors import ModelError

MODELS_DIR = Path(__file__).resolve().parent
# Per policy, the shipped models by name, the default first: TD3's robust model is better on
# every row of the robustness suite, nominal included (docs/models.md).
SHIPPED = {
    "td3": {
        "robust": "td3_robust.npz",
        "nominal": "td3.npz",
        "hardcore": "td3_hardcore.npz",
        "late": "td3_late.npz",
    },
    "lstm": {"nominal": "lstm.npz"},
    "qlearning": {"nominal": "qlearning.npz"},
    "mc": {"nominal": "monte_carlo.npz"},
    "ga": {"nominal": "ga.npz"},
    "dqn": {"nominal": "dqn.npz"},
}


# The policies whose shipped models fall when a robot's commands come late, measured over ROS
# and in the robustness suite (docs/models.md, "On a real robot"), and what to run instead.
ON_A_ROBOT = {
    policy: (
        "its shipped model is a nominal one, which falls when commands come late (a 40 ms "
        "delay: 60-100% of episodes); on a real robot run td3_policy (its robust default)"
    )
    for policy in ("lstm", "dqn", "ga")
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


def torch_model_path(policy: str, model: str | Path | None = None) -> Path:
    """model_path, but for a shipped torch learner's model its `.pt` (what training reads:
    init_policy, fine-tuning); a file named is itself."""
    path = model_path(policy, model)
    source = path.with_suffix(".pt")
    if path.parent == MODELS_DIR and path.suffix == ".npz" and source.is_file():
        return source
    return path
