"""The ``dem`` command (entry point :func:`dem.cli.main.main`)."""
from dem.cli.main import main

__all__ = ["main"]
