"""Named ways to train TD3, the trainer's `recipe` parameter: plain values (no torch), the
settings that differ from TD3Config's defaults (the RL Zoo's values for BipedalWalker-v3).
docs/models.md says why each was chosen and what it measured."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Recipe:
    description: str
    hidden: tuple[int, int]
    """Hidden layer widths of the actor and both critics."""
    batch_size: int
    fall_reward: float
    """Training-only reward for a fall instead of the env's -100 (-100: the env's own)."""
    layer_norm: bool
    """Layer-normalised critic hidden layers (TD3Config.layer_norm)."""

    def td3_settings(self) -> dict:
        """The recipe's TD3Config fields, as keyword arguments."""
        return {"hidden": self.hidden, "batch_size": self.batch_size, "layer_norm": self.layer_norm}


RECIPES = {
    "fast": Recipe(
        "the default: 128-128 nets (about 3x cheaper updates than classic) and "
        "layer-normalised critics (fewer steps to solved)",
        hidden=(128, 128),
        batch_size=100,
        fall_reward=-10.0,
        layer_norm=True,
    ),
    "classic": Recipe(
        "td3.pt's recipe: 400-300 nets and batch 100 (the TD3 authors' values)",
        hidden=(400, 300),
        batch_size=100,
        fall_reward=-10.0,
        layer_norm=False,
    ),
}
