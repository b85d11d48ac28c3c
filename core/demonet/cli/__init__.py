"""The ``demonet`` command line: the parser and the error policy; the commands are in
:mod:`demonet.cli.commands` (one module a group).

Errors a user can fix (a missing file, an unknown implementation, an unreachable
goal) are one line on stderr and a non-zero exit; tracebacks are for bugs.
"""

from __future__ import annotations

import argparse
import logging
import sys

from demonet import __version__

from .commands import GROUPS
from .commands.common import EXIT_UNREACHABLE, EXIT_USAGE

log = logging.getLogger("demonet")

COMMANDS = {name: fn for group in GROUPS for name, fn in group.COMMANDS.items()}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="demonet", description="Learn a Petri net of a task from videos of it being "
                                "done, plan with it, and have a robot imitate it.")
    p.add_argument("--version", action="version", version=f"demonet {__version__}")
    p.add_argument("-v", "--verbose", action="count", default=0)
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    for group in GROUPS:
        group.register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=[logging.WARNING, logging.INFO, logging.DEBUG][min(args.verbose, 2)],
                        format="%(levelname)s %(name)s: %(message)s")
    if not args.command:
        parser.print_help()
        return EXIT_USAGE
    from demonet.domain.modelio import ModelError
    from demonet.domain.petri import PlanningError
    from demonet.runtime.plugins import PluginError, UnknownImplementation

    try:
        return COMMANDS[args.command](args)
    except (ValueError, ModelError, UnknownImplementation, PluginError, PlanningError, OSError,
            RuntimeError) as exc:  # OSError: a path that exists as a file, a folder that cannot be written, ...
        print(f"demonet: error: {exc}", file=sys.stderr)
        return EXIT_UNREACHABLE if isinstance(exc, PlanningError) else 1
    except KeyboardInterrupt:
        return 130

