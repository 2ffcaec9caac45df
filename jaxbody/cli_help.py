"""How the command line explains itself: every option's default in its help, the 19 names listed, the version."""

from __future__ import annotations

import argparse

__all__ = ["HelpFormatter", "CommandParser", "measurement_list", "version_line"]


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Every option's default in its help (where it has one its help does not already state); descriptions and
    epilogs keep their line breaks."""

    def _get_help_string(self, action):
        text = action.help or ""
        if action.default in (None, False, argparse.SUPPRESS) or "default" in text or action.option_strings == []:
            return text
        return f"{text} (default: {action.default})"


class CommandParser(argparse.ArgumentParser):
    """A command's parser: its help shows every option's default."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)


def measurement_list() -> str:
    from jaxbody.measurements.names import MEASUREMENT_NAMES, unit_of

    rows = [f"  {k:30s} {unit_of(k)}" for k in MEASUREMENT_NAMES]
    return ("the 19 measurements (NAME=VALUE; give any of them, the rest are imputed;\n"
            "a length in mm, cm, m or in, the weight in kg or lb):\n" + "\n".join(rows))


def version_line() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"jaxbody {version('jaxbody')}"
    except PackageNotFoundError:  # a source tree run without installing
        return "jaxbody (not installed)"
