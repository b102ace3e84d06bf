"""The ``hsmm-drake`` command line: ``hsmm-drake <subcommand> [options]``.

Each subcommand is a module of this package (``s_shape.py`` is ``s-shape``) that defines
``COMMAND = Command(name, help, add_arguments, run)``; they are found by listing the package,
so a new subcommand (``live``, ``study``, ``report``, ...) is one new module here, or, from
another distribution, an entry point in the group ``hsmm_drake.cli`` naming such a Command.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from importlib.metadata import entry_points

from ._common import Command, OneLineParser

__all__ = ["Command", "build_parser", "commands", "main"]


def commands() -> dict[str, Command]:
    """The subcommands, by name: this package's modules, then installed entry points."""
    found = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        command = getattr(importlib.import_module(f"{__name__}.{info.name}"), "COMMAND", None)
        if isinstance(command, Command):
            found[command.name] = command
    for point in entry_points(group="hsmm_drake.cli"):
        command = point.load()
        if isinstance(command, Command):
            found.setdefault(command.name, command)
    return found


def build_parser() -> argparse.ArgumentParser:
    # allow_abbrev=False: an option is spelled out in full, so that "fit --out DIR" is refused
    # instead of being read as "--output DIR" (fit writes a file, not a folder).
    parser = OneLineParser(
        prog="hsmm-drake", allow_abbrev=False,
        description="Robot skills as blends of stable linear systems weighted by HSMM-family filters "
                    "(Calinon et al., IROS 2011), on Drake.")
    from hsmm_drake import __version__

    parser.add_argument("--version", action="version", version=f"hsmm_drake {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="subcommand", required=True)
    for name, command in sorted(commands().items()):
        p = sub.add_parser(name, help=command.help, allow_abbrev=False,
                           description=(command.description or command.help).replace("``", ""),
                           formatter_class=argparse.RawDescriptionHelpFormatter)
        command.add_arguments(p)
        p.set_defaults(_command=command)
    return parser


def main(argv=None) -> int:
    """Runs a subcommand; returns its exit status (0 on success)."""
    args = build_parser().parse_args(argv)
    try:
        if args._command.check is not None:
            args._command.check(args)          # every option, before any work starts
        return int(args._command.run(args) or 0)
    except (ValueError, FileNotFoundError) as err:       # bad input: say what, without a traceback
        if getattr(args, "verbose", False):
            raise
        print(f"hsmm-drake {args.command}: error: {err}", file=sys.stderr)
        return 2
