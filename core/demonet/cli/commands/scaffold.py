"""``demonet new-plugin`` (the library: :mod:`demonet.tools.scaffold`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from demonet.contract.interfaces import STAGES
from demonet.tools.scaffold import new_plugin


def _new_plugin(args: argparse.Namespace) -> int:
    root = new_plugin(args.stage, args.name, Path(args.dir))
    print(f"wrote {root}\nnext: pip install -e {root} && demonet plugins")
    return 0


def register(sub: Any) -> None:
    s = sub.add_parser("new-plugin", help="write a new plugin distribution for a stage, from the template")
    s.add_argument("stage", choices=list(STAGES))
    s.add_argument("name")
    s.add_argument("--dir", default=".")


COMMANDS = {"new-plugin": _new_plugin}
