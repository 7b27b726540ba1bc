"""The example plugins are tested from their source directories when they are not installed."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

if importlib.util.find_spec("ilrl_sorting") is None:
    sys.path.insert(0, str(EXAMPLES / "ilrl-sorting" / "src"))

if importlib.util.find_spec("ilrl_workshop") is None:
    sys.path.insert(0, str(EXAMPLES / "ilrl-workshop" / "src"))
