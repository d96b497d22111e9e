"""Registry of the optional ``dem`` sub-commands (each lives in its own module)."""
from __future__ import annotations


def register_all(registry: list) -> None:
    if registry:
        return
