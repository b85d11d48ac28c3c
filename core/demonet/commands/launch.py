"""``demonet launch`` (the library: :mod:`demonet.launch`)."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import Any

from ..launch import Launcher, commands, load_launch


def _launch(args: argparse.Namespace) -> int:
    doc = load_launch(args.file)
    exe = [str(Path(sys.executable).parent / "demonet")]
    procs = commands(doc, exe, cell=args.cell, connect=args.connect or None)
    if args.dry_run:
        for p in procs:
            print(" ".join(p.argv))
        return 0
    r = doc.get("restart") or {}
    launcher = Launcher(procs, int(r.get("max", 10)), float(r.get("window", 60)), float(r.get("backoff", 0.5)),
                        log=lambda s: print(s, file=sys.stderr, flush=True))
    signal.signal(signal.SIGTERM, lambda *a: launcher.stop.set())
    signal.signal(signal.SIGINT, lambda *a: launcher.stop.set())
    return launcher.run()


def register(sub: Any) -> None:
    s = sub.add_parser("launch", help="run a cell's stages as processes from a launch file, restarting them")
    s.add_argument("file")
    s.add_argument("--cell")
    s.add_argument("--connect", action="append")
    s.add_argument("--dry-run", action="store_true", help="print the commands and exit")


COMMANDS = {"launch": _launch}
