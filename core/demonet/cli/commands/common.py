"""What every command shares: exit codes, option and marking parsing, the zenoh flags, signals."""

from __future__ import annotations

import argparse
import json
import os
from typing import Any

from demonet.runtime.signals import catch_signals, wait_for_signal  # noqa: F401 (where the commands find them)

EXIT_USAGE = 2
EXIT_UNREACHABLE = 3


def parse_options(items: list[str] | None) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"--option {item!r} must be KEY=VALUE")
        k, v = item.split("=", 1)
        try:
            out[k] = json.loads(v)
        except json.JSONDecodeError:
            out[k] = v
    return out


def parse_marking(text: str) -> dict[str, int]:
    """``p1=1,p2=1`` (or ``p1,p2``) -> {"p1": 1, "p2": 1}."""
    marking: dict[str, int] = {}
    for part in filter(None, (s.strip() for s in text.split(","))):
        name, _, count = part.partition("=")
        try:
            n = int(count) if count else 1
        except ValueError:
            raise ValueError(f"marking {text!r}: {part!r} is not PLACE=COUNT") from None
        from demonet.domain.modelio import check_id

        check_id(name.strip(), "place")  # a place's id: of the documented characters, shown escaped if not
        if n < 0:
            raise ValueError(f"marking {text!r}: negative count for {name}")
        marking[name.strip()] = marking.get(name.strip(), 0) + n
    return marking


class _Insecure(argparse.Action):
    """``--insecure``: plain TCP beyond this host accepted (:attr:`demonet.runtime.bus.BusConfig.insecure`); also for the
    sessions a command opens itself (learn, plan, imitate --connect), through the environment."""

    def __init__(self, option_strings: list[str], dest: str, **kw: Any):
        super().__init__(option_strings, dest, nargs=0, default=False, **kw)

    def __call__(self, parser: Any, namespace: Any, values: Any, option_string: Any = None) -> None:
        import os

        os.environ["DEMONET_INSECURE"] = "1"
        setattr(namespace, self.dest, True)


INSECURE_HELP = ("accept plain TCP (no TLS: no encryption, no identity, no ACL) to or from beyond this host; "
                 "shown in `demonet status`")


def add_bus_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--insecure", action=_Insecure, help=INSECURE_HELP)
    p.add_argument("--cell", default="default", help="the cell (robot workspace) name: keys demonet/<cell>/...")
    p.add_argument("--config", help="a zenoh JSON5 config file (see deploy/)")
    p.add_argument("--connect", action="append", default=[], help="zenoh endpoint to connect to, e.g. tcp/10.0.0.1:7447")
    p.add_argument("--listen", action="append", default=[], help="zenoh endpoint to listen on")
    p.add_argument("--mode", choices=["peer", "client", "router"],
                   help="zenoh mode (default: the config file's, else peer)")


def add_watch_args(p: argparse.ArgumentParser, cell: str = "embedded") -> None:
    """``--cell``/``--connect`` of a command that runs in its own process (learn, plan, imitate): with
    ``--connect`` it joins the cell there, so that `demonet record`, `view` or `status` can watch it."""
    p.add_argument("--insecure", action=_Insecure, help=INSECURE_HELP)
    p.add_argument("--cell", default=cell, help="the cell name of its keys (demonet/<cell>/...)")
    p.add_argument("--connect", action="append", default=[],
                   help="join the zenoh router (or peer) at this endpoint, so that `demonet record`, `view` or "
                        "`status --cell C` elsewhere can watch (default: no session at all, or a local one "
                        "with no socket); give each its own --cell")


def bus_config(args: argparse.Namespace):
    from demonet.runtime.bus import DEFAULT_ROUTER, BusConfig

    connect = list(args.connect)
    if not connect and not args.config and not args.listen and args.mode != "router":
        connect = [DEFAULT_ROUTER]
    return BusConfig(mode=args.mode, connect=connect, listen=list(args.listen), config_file=args.config,
                     insecure=bool(getattr(args, "insecure", False)) or BusConfig().insecure)


