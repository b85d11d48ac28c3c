"""A stage stopped with SIGTERM exits 0, under load (docs/BENCHMARKS.md): each run starts `demonet run STAGE`
on loopback, waits for its liveliness token, sends SIGTERM and takes the exit code. ``--load N`` keeps N busy
processes spinning meanwhile (a loaded CI machine: a zenoh thread calling into Python while the interpreter
finalized once aborted a stage, exit -6, "FATAL: exception not rethrown").

    .venv/bin/python benchmarks/stage_exit.py [--stages learner,motion] [--runs 20] [--load 2]
"""

from __future__ import annotations

import argparse
import multiprocessing
import signal
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

from demonet.runtime.bus import Bus, BusConfig

DEMONET = str(Path(sys.executable).parent / "demonet")


def _spin() -> None:
    while True:
        pass


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def one(stage: str, model: Path) -> tuple[int, str]:
    ep = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen([DEMONET, "run", stage, "--listen", ep, "--cell", "exit", "--model", str(model)],
                            stderr=subprocess.PIPE, text=True)
    try:
        with Bus(BusConfig(connect=[ep]), cell="exit") as bus:
            bus.wait_alive([stage], timeout=15)
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(30)
    except subprocess.TimeoutExpired:
        proc.kill()
        rc = proc.wait()
    return rc, proc.stderr.read().strip().splitlines()[-1:][0] if rc else ""


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--stages", default="learner,motion")
    ap.add_argument("--runs", type=int, default=20)
    ap.add_argument("--load", type=int, default=2, help="busy processes alongside")
    args = ap.parse_args()
    load = [multiprocessing.Process(target=_spin, daemon=True) for _ in range(args.load)]
    for p in load:
        p.start()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            for stage in args.stages.split(","):
                bad = []
                for i in range(args.runs):
                    rc, last = one(stage, Path(tmp) / f"{stage}-{i}")
                    if rc != 0:
                        bad.append(f"run {i}: exit {rc} ({last})")
                print(f"{stage}: {args.runs - len(bad)}/{args.runs} exited 0 after SIGTERM (load {args.load})",
                      flush=True)
                for b in bad:
                    print("  " + b, flush=True)
    finally:
        for p in load:
            p.terminate()
    return 0


if __name__ == "__main__":
    sys.exit(main())
