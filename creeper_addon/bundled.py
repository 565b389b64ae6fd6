"""Where the bundled creatures are: the models/ folder beside the engine's package."""

from __future__ import annotations

import os

MODELS_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "models")
"""The folder of the bundled model files (`NAME.txt`)."""


def bundled_model_path(name: str) -> str:
    """The file of the bundled creature `name` ("biped", say), whether or not it exists."""
    return os.path.join(MODELS_DIR, f"{name}.txt")


def bundled_model_paths() -> list[str]:
    """The bundled model files, sorted by name; none if the folder is missing."""
    try:
        names = os.listdir(MODELS_DIR)
    except OSError:
        return []
    return [os.path.join(MODELS_DIR, n) for n in sorted(names) if n.endswith(".txt")]
