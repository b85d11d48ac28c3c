"""``demonet launch`` (the library: :mod:`demonet.runtime.launch`)."""

from __future__ import annotations

import argparse
import sys
import threading
from pathlib import Path
from typing import Any

from demonet.runtime.launch import Launcher, commands, load_launch
from .common import catch_signals


def _launch(args: argparse.Namespace) -> int:
    doc = load_launch(args.file)
    exe = [str(Path(sys.executable).parent / "demonet")]
    procs = commands(doc, exe, cell=args.cell, connect=args.connect or None)
    if args.dry_run:
        for p in procs:
            print(" ".join(p.argv))
        return 0
    r = doc.get("restart") or {}
    host = str(doc.get("host") or Path(args.file).stem)
    state = (Path(doc["model"]) / "launch-state.json") if doc.get("model") else \
        Path(args.file).with_name(f".{Path(args.file).stem}.launch-state.json")
    launcher = Launcher(procs, int(r.get("max", 10)), float(r.get("window", 60)), float(r.get("backoff", 0.5)),
                        log=lambda s: print(s, file=sys.stderr, flush=True), state_file=state)
    catch_signals(launcher.stop)
    served = threading.Thread(target=_serve_status, args=(doc, args, launcher, host), daemon=True)
    served.start()
    try:
        return launcher.run()
    finally:
        launcher.stop.set()
        served.join(5)


def _serve_status(doc: dict[str, Any], args: argparse.Namespace, launcher: Any, host: str) -> None:
    """Answer ``launch/<host>`` with the launcher's stages (for `demonet status`), on the stages' bus."""
    from demonet.runtime.bus import Bus, BusConfig, reply
    from demonet.contract.keyspace import alive_name

    bus_doc = doc.get("bus") or {}
    base = Path(doc.get("_dir", "."))
    config = BusConfig(mode=bus_doc.get("mode"), connect=list(args.connect or bus_doc.get("connect") or []),
                       config_file=str((base / bus_doc["config"]).resolve()) if bus_doc.get("config") else None,
                       insecure=bool(bus_doc.get("insecure")) or BusConfig().insecure)
    try:
        with Bus(config, cell=args.cell or doc.get("cell", "default")) as bus:
            inbox = bus.queryable(bus.keys.launch(host))
            bus.token(alive_name("launch", host=host))  # once its status can be asked for
            while not launcher.stop.is_set():
                q = inbox.get(timeout=0.1)
                if q is not None:
                    try:
                        reply(q, launcher.status(host))
                    except Exception as exc:  # the querier may be gone
                        print(f"launch: status reply failed: {exc}", file=sys.stderr)

    except Exception as exc:  # no bus: the launch runs all the same; status just cannot ask it
        print(f"launch: no status queryable ({exc})", file=sys.stderr, flush=True)


def register(sub: Any) -> None:
    s = sub.add_parser("launch", help="run a cell's stages as processes from a launch file, restarting them")
    s.add_argument("file")
    s.add_argument("--cell")
    s.add_argument("--connect", action="append")
    s.add_argument("--dry-run", action="store_true", help="print the commands and exit")


COMMANDS = {"launch": _launch}
