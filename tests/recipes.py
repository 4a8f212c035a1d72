"""The code recipes of the guides, as the suite runs them: a python block marked
`<!-- recipe: NAME -->` in docs/models-from-other-libraries.md."""

from __future__ import annotations

import re
from pathlib import Path

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "models-from-other-libraries.md"


def recipe(name: str) -> str:
    """The guide's python block that follows the line `<!-- recipe: NAME -->`."""
    match = re.search(rf"<!-- recipe: {name} -->\s*```python\n(.*?)```", GUIDE.read_text(), re.S)
    assert match, f"{GUIDE.name} has no python block marked 'recipe: {name}'"
    return match.group(1)


def run_recipe(name: str) -> dict:
    """The recipe's globals, once it ran (its export function among them)."""
    scope: dict = {}
    exec(compile(recipe(name), f"{GUIDE.name}:{name}", "exec"), scope)
    return scope
