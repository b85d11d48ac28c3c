"""The ``demonet`` command line: the parser and the error policy; the commands are in
:mod:`demonet.cli.commands` (one module a group).

Errors a user can fix (a missing file, an unknown implementation, an unreachable
goal) are one line on stderr and a non-zero exit; tracebacks are for bugs.
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
from typing import Any

from demonet import __version__

from .commands import GROUPS
from .commands.common import EXIT_UNREACHABLE, EXIT_USAGE

log = logging.getLogger("demonet")

COMMANDS = {name: fn for group in GROUPS for name, fn in group.COMMANDS.items()}  # the core's own


def build_parser(commands: dict[str, Any] | None = None) -> argparse.ArgumentParser:
    """The parser of the core's commands and, when ``commands`` (a dict) is given, the plugins' too (their
    runs put in it by name)."""
    p = argparse.ArgumentParser(prog="demonet", description="Learn a Petri net of a task from videos of it being "
                                "done, plan with it, and have a robot imitate it.")
    p.add_argument("--version", action="version", version=f"demonet {__version__}")
    p.add_argument("-v", "--verbose", action="count", default=0)
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    for group in GROUPS:
        group.register(sub)
    if commands is not None:
        commands.update(plugin_commands(sub))
    return p


def plugin_commands(sub: Any) -> dict[str, Any]:
    """The plugins' commands (hook ``demonet_commands``: the simulation kit's ``demonstrate`` and ``demo``),
    added to the parser; name -> run."""
    from demonet.runtime.plugins import manager

    pm = manager()
    out = {}
    for c in pm.commands(taken=COMMANDS):
        try:
            c.arguments(argparse.ArgumentParser(prog=c.name, add_help=False))  # tried first, on a parser of its own
        except Exception as exc:  # a plugin's broken options never take the command line down
            pm._problem(f"command {c.name!r}: its options failed: {type(exc).__name__}: {exc}; left out")
            continue
        c.arguments(sub.add_parser(c.name, help=c.help))
        out[c.name] = c.run
    return out


# a stage's or router's process, its session closed and its threads joined, ends without the interpreter's
# finalization: a zenoh thread still calling into Python as the interpreter finalizes is stopped by a forced
# unwind across Rust frames, and the process aborts ("FATAL: exception not rethrown", exit -6; seen for
# stages SIGTERMed under load, tests/test_authoring.py; and for a launch giving up on a stage, its sessions
# closed and its stages stopped, tests/test_processes.py, a clean clone's suite beside two benchmarks)
PROCESS_EXIT = ("run", "router", "launch")


def _exit_now(rc: int) -> None:
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(rc)


def main(argv: list[str] | None = None) -> int:
    commands = dict(COMMANDS)
    words = [a for a in (sys.argv[1:] if argv is None else argv) if not a.startswith("-")]
    # a core command runs without the plugins' commands (their table is loaded only to list or run them)
    parser = build_parser(None if words and words[0] in COMMANDS else commands)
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
        rc = commands[args.command](args)
        if argv is None and args.command in PROCESS_EXIT:
            _exit_now(rc)
        return rc
    except (ValueError, ModelError, UnknownImplementation, PluginError, PlanningError, OSError,
            RuntimeError) as exc:  # OSError: a path that exists as a file, a folder that cannot be written, ...
        print(f"demonet: error: {exc}", file=sys.stderr)
        return EXIT_UNREACHABLE if isinstance(exc, PlanningError) else 1
    except KeyboardInterrupt:
        return 130

