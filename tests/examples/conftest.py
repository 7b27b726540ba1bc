"""The example plugins are tested from their source directories when they are not installed."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

for package, folder in (
    ("ilrl_sorting", "ilrl-sorting"),
    ("ilrl_restock", "ilrl-restock"),
    ("ilrl_workshop", "ilrl-workshop"),
):
    if importlib.util.find_spec(package) is None:
        sys.path.insert(0, str(EXAMPLES / folder / "src"))
