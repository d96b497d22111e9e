"""What both command lines (``dem``, ``calib``) share: help that shows defaults, the version,
and a writable output folder checked before any work."""
from __future__ import annotations

import argparse
import os
import tempfile


class HelpWithDefaults(argparse.HelpFormatter):
    """Shows ``(default: X)`` after a flag's help where X says something and the text does not."""

    def _get_help_string(self, action):
        text = action.help or ""
        default = action.default
        if "default" in text or default in (None, False, argparse.SUPPRESS) or default == []:
            return text
        return f"{text} (default: %(default)s)"


def package_version() -> str:
    """The installed version of regolith-anchor."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("regolith-anchor")
    except PackageNotFoundError:
        return "unknown (not installed)"


def describe_subcommands(sub) -> None:
    """Make every parser added to the sub-parsers action ``sub`` take its help as description
    and show defaults in its help."""
    add = sub.add_parser

    def add_parser(name, **kw):
        kw.setdefault("description", kw.get("help"))
        kw.setdefault("formatter_class", HelpWithDefaults)
        return add(name, **kw)
    sub.add_parser = add_parser


def writable_folder(path: str, option: str = "--out") -> str:
    """Create ``path`` (a folder) if missing and check that a file can be written in it;
    ValueError naming ``option`` otherwise."""
    if os.path.exists(path) and not os.path.isdir(path):
        raise ValueError(f"{option} {path!r} is a file, not a folder")
    try:
        os.makedirs(path, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=path, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise ValueError(f"{option} {path!r} is not writable ({exc.strerror})") from None
    return path


#: the scale every command will default to (the one that finishes in minutes: dem fill and dem anchor
#: already do); dem hopper and calib fit still default to paper, with a note when --scale is left out
SCALE_DEFAULT_TO_COME = "quick"


def scale_given_or(value: str | None, default: str, command: str, note: bool = True) -> str:
    """``--scale`` as given, or ``default`` for a command whose default is not yet
    :data:`SCALE_DEFAULT_TO_COME`, with a one-line note on stderr saying so (``note``)."""
    import sys

    if value is not None:
        return value
    if note and default != SCALE_DEFAULT_TO_COME:
        sys.stderr.write(
            f"{command}: --scale not given: {default} (this command's default; a later version defaults to "
            f"{SCALE_DEFAULT_TO_COME}, as dem fill and dem anchor do: pass --scale {default} to keep this)\n")
    return default
