"""``demonet record``, ``demonet view`` and ``demonet replay`` (the libraries: :mod:`demonet.runtime.record`,
:mod:`demonet.tools.view`)."""

from __future__ import annotations

import argparse
import sys
import threading
import time
from typing import Any

from demonet.runtime.bus import Bus
from demonet.runtime.record import McapSource, Recorder, replay
from .common import add_bus_args, bus_config, wait_for_signal


def _record(args: argparse.Namespace) -> int:
    stop = threading.Event()
    with Bus(bus_config(args), cell=args.cell) as bus:
        if args.profile == "ros2":
            from demonet.tools.ros2 import Ros2Recorder

            rec = Ros2Recorder(bus, args.out, args.keys)
        else:
            rec = Recorder(bus, args.out, args.keys)
        print(f"demonet: recording demonet/{args.cell}/{args.keys} to {args.out}", file=sys.stderr, flush=True)
        deadline = time.monotonic() + args.duration if args.duration else None
        wait_for_signal(stop, (lambda: time.monotonic() > deadline) if deadline else None)
        rec.settle()  # what is already on its way is written too
        rec.close()
    print(f"{rec.count} messages -> {args.out}")
    return 0


def _view(args: argparse.Namespace) -> int:
    from demonet.tools.view import LiveView

    stop = threading.Event()
    with Bus(bus_config(args), cell=args.cell) as bus:
        try:
            view = LiveView(bus, host=args.host, port=args.port)
        except Exception as exc:  # foxglove-sdk raises its own error type for a port in use
            raise ConnectionError(f"cannot serve on {args.host}:{args.port}: {exc}") from None
        print(f"demonet: serving cell {args.cell} to Foxglove at {view.url} (Foxglove: Open connection, "
              f"Foxglove WebSocket)", file=sys.stderr, flush=True)
        deadline = time.monotonic() + args.duration if args.duration else None
        wait_for_signal(stop, (lambda: time.monotonic() > deadline) if deadline else None)
        view.close()
    print(f"{view.count} messages served")
    return 0


def _replay(args: argparse.Namespace) -> int:
    with Bus(bus_config(args), cell=args.cell) as bus:
        bus.wait_connected(3.0)
        if args.frames_only:
            from demonet.runtime.runners import SourceRunner

            runner = SourceRunner(bus, McapSource({"path": args.file}), token=False, camera=args.camera)
            runner.start()
            runner.finished.wait()
            if runner.error:
                raise RuntimeError(runner.error)
            n = runner.sent
        else:
            n = replay(bus, args.file, rate=args.rate, fast=args.as_fast_as_possible, keys=args.keys)
        time.sleep(0.2)  # let the last samples leave before the session closes
    print(f"replayed {n} messages from {args.file}")
    return 0


def register(sub: Any) -> None:
    s = sub.add_parser("record", help="record a cell's messages to an MCAP file")
    s.add_argument("--out", required=True)
    s.add_argument("--keys", default="**", help="key expression below demonet/<cell>/ (default: everything)")
    s.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (default: on a signal)")
    s.add_argument("--profile", choices=("demonet", "ros2"), default="demonet",
                   help="demonet: JSON and Foxglove's protobuf, replayable (default); ros2: CDR messages with "
                        "their .msg definitions, /demonet/<cell>/... topics, for ROS 2 tools")
    add_bus_args(s)
    s = sub.add_parser("view", help="serve a running cell live to Foxglove (its WebSocket protocol)")
    s.add_argument("--host", default="127.0.0.1", help="address to serve on (0.0.0.0: every interface)")
    s.add_argument("--port", type=int, default=8765, help="port (0: any free one; the URL is printed)")
    s.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (default: on a signal)")
    add_bus_args(s)
    s = sub.add_parser("replay", help="publish a recording's messages again, in order")
    s.add_argument("file")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--rate", type=float, default=1.0)
    g.add_argument("--as-fast-as-possible", action="store_true")
    s.add_argument("--keys", help="only topics below this prefix, e.g. frames/")
    s.add_argument("--frames-only", action="store_true",
                   help="play only the frames, with back-pressure from the vision stage (no frame lost)")
    s.add_argument("--camera", default="front")
    add_bus_args(s)


COMMANDS = {"record": _record, "view": _view, "replay": _replay}
