"""How many cells one router and this machine carry: N cells, each with frames at 30 fps and its
vision, motion and learner stages as processes (docs/BENCHMARKS.md).

    .venv/bin/python benchmarks/load.py [--seconds 60] [--max-cells 8]

For N = 1, 2, ...: one `demonet router`, and per cell a sender that plays the 2-block recording's
frames in a loop at 30 fps (live: DROP congestion control, as a camera) plus the three stages.
A monitor counts each cell's observations per second. A cell keeps up when the vision answered at
least 95 % of the frames sent over the whole run; the largest N where every cell keeps up is reported,
with each stage's resident memory at the start and the end of the run.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data" / "2block-exact.mcap"
EXE = str(Path(sys.executable).parent / "demonet")


def sender(endpoint: str, cell: str, seconds: float) -> None:
    from demonet.bus import Bus, BusConfig
    from demonet.record import read_messages

    frames = [d for _t, _lt, d in read_messages(DATA, "frames/")][:-1]  # without the end-of-stream
    with Bus(BusConfig(mode="client", connect=[endpoint]), cell=cell) as bus:
        pub = bus.publisher(bus.keys.frames("front"), frames=True)
        t0 = time.monotonic()
        i = 0
        while time.monotonic() - t0 < seconds:
            due = t0 + i / 30
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            pub.put_bytes(frames[i % len(frames)])
            i += 1
        print(i, flush=True)


def listening(ep: str, timeout: float = 60.0) -> None:
    """Until the router at ``ep`` (tcp/HOST:PORT) accepts a connection."""
    import socket

    host, port = ep.removeprefix("tcp/").rsplit(":", 1)
    deadline = time.monotonic() + timeout
    while True:
        try:
            socket.create_connection((host, int(port)), timeout=1.0).close()
            return
        except OSError:
            if time.monotonic() > deadline:
                raise SystemExit(f"the router at {ep} did not listen in {timeout:.0f} s") from None
            time.sleep(0.05)


def alive_in(bus, cell: str) -> set[str]:
    prefix = f"demonet/{cell}/alive/"
    return {str(r.ok.key_expr)[len(prefix):] for r in bus.session.liveliness().get(prefix + "**", timeout=1.0)
            if r.ok is not None}


def rss_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float("nan")


def run(n: int, seconds: float) -> tuple[bool, list[str]]:
    from demonet.bus import Bus, BusConfig
    from demonet.testing import free_port

    ep = f"tcp/127.0.0.1:{free_port()}"
    procs = [subprocess.Popen([EXE, "router", "--listen", ep], stderr=subprocess.DEVNULL)]
    stages: dict[tuple[int, str], subprocess.Popen] = {}
    lines = []
    try:
        listening(ep)  # (started beside dozens of stage processes, a router may take seconds to listen)
        for c in range(n):
            for st, impl in (("vision", "som"), ("motion", "dmp-ap"), ("learner", "paper")):
                stages[(c, st)] = subprocess.Popen([EXE, "run", st, "--impl", impl, "--cell", f"load{c}", "--connect",
                                                    ep, "--mode", "client"], stderr=subprocess.DEVNULL)
        counts = [0] * n
        with Bus(BusConfig(mode="client", connect=[ep]), cell="load0") as bus:
            for c in range(n):
                def count(sample, c=c):
                    counts[c] += 1
                bus.on_sample(f"demonet/load{c}/observations", count)
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and not all(alive_in(bus, f"load{c}") >= {"vision", "motion", "learner"}
                                                          for c in range(n)):
                time.sleep(0.2)
            before = {k: rss_mb(p.pid) for k, p in stages.items()}
            senders = [subprocess.Popen([sys.executable, __file__, "--send", ep, f"load{c}", str(seconds)],
                                        stdout=subprocess.PIPE, text=True) for c in range(n)]
            sent = [int(s.communicate(timeout=seconds + 60)[0].strip() or 0) for s in senders]
            time.sleep(1.0)
            after = {k: rss_mb(p.pid) for k, p in stages.items()}
        ok = all(counts[c] >= 0.95 * sent[c] for c in range(n))
        for c in range(n):
            mem = ", ".join(f"{st} {before[(c, st)]:.0f}->{after[(c, st)]:.0f} MB" for st in ("vision", "motion", "learner"))
            lines.append(f"  cell {c}: {counts[c]}/{sent[c]} frames answered ({counts[c] / max(1, sent[c]):.0%}); {mem}")
        return ok, lines
    finally:
        for p in list(stages.values()) + procs:
            p.terminate()
        for p in list(stages.values()) + procs:
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--max-cells", type=int, default=8)
    ap.add_argument("--min-cells", type=int, default=1, help="start at this many cells (the smaller were measured)")
    ap.add_argument("--cells", help="comma-separated cell counts to try instead of min..max, e.g. 12,16,20")
    ap.add_argument("--send", nargs=3)
    args = ap.parse_args()
    if args.send:
        sender(args.send[0], args.send[1], float(args.send[2]))
        return 0
    best = args.min_cells - 1
    counts = [int(c) for c in args.cells.split(",")] if args.cells else range(args.min_cells, args.max_cells + 1)
    for n in counts:
        ok, lines = run(n, args.seconds)
        print(f"{n} cell(s), {args.seconds:.0f} s at 30 fps each: {'every cell keeps up' if ok else 'falls behind'}")
        for line in lines:
            print(line)
        sys.stdout.flush()
        if not ok:
            break
        best = n
    print(f"largest N with no stage falling behind: {best}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
