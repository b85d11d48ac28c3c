"""50 demonstrations through one running cell: memory of every stage and the size of every file, as they go.

    .venv/bin/python benchmarks/soak.py [--demos 50] [--every 10] [--shm]

A `demonet launch` cell (router, vision, motion, learner, planner; loopback), the 2-block recording replayed
into it again and again (each playing is a new demonstration: 2block-exact, 2block-exact#2, ...). Every
``--every`` demonstrations: each stage's resident memory (VmRSS, and RssShmem, the shared memory it maps)
from /proc, and the model folder's files. ``--shm``: the stages' zenoh sessions with shared memory
(transport/shared_memory/enabled true; demonet turns it off), to compare."""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from test_restart import DEMONET, Cell, learned  # noqa: E402

STAGES = ("vision", "motion", "learner", "planner")


def memory(pid: int) -> tuple[float, float]:
    fields = {}
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        k, _, v = line.partition(":")
        fields[k] = v.strip()
    mb = lambda k: int(fields.get(k, "0 kB").split()[0]) / 1024  # noqa: E731
    return mb("VmRSS"), mb("RssShmem")


def main() -> int:
    import signal

    signal.signal(signal.SIGTERM, lambda *a: sys.exit(1))  # so that a killed run still stops its cell (finally)
    p = argparse.ArgumentParser()
    p.add_argument("--demos", type=int, default=50)
    p.add_argument("--every", type=int, default=10)
    p.add_argument("--shm", action="store_true")
    args = p.parse_args()
    config = {"transport": {"shared_memory": {"enabled": True}}} if args.shm else None
    with tempfile.TemporaryDirectory() as tmp:
        cell = Cell(DEMONET, Path(tmp), "soak", zenoh_config=config)
        try:
            pids = {s: cell.pid(s) for s in STAGES}
            print(f"zenoh shared memory {'on' if args.shm else 'off (demonet default)'}; MB: RSS (of it shared memory)")
            print("demos  " + "  ".join(f"{s:>16}" for s in STAGES) + "   motions.log  model.json  motion.json")
            t0 = time.perf_counter()
            for k in range(args.demos + 1):
                if k % args.every == 0:
                    mem = {s: memory(pid) for s, pid in pids.items()}
                    files = {f: (cell.model / f).stat().st_size / 1024 if (cell.model / f).exists() else 0
                             for f in ("motions.log", "model.json", "motion.json")}
                    print(f"{k:>5}  " + "  ".join(f"{mem[s][0]:>8.0f} ({mem[s][1]:>4.0f})" for s in STAGES) +
                          f"   {files['motions.log']:>8.0f} kB {files['model.json']:>7.0f} kB "
                          f"{files['motion.json']:>8.0f} kB", flush=True)
                if k == args.demos:
                    break
                rp = cell.replay("2block-exact")
                rp.communicate(timeout=180)
                if rp.returncode != 0:
                    raise SystemExit(f"replay {k + 1} failed")
                learned(cell, {("2block-exact" if k == 0 else f"2block-exact#{k + 1}"): 2})
            print(f"{args.demos} demonstrations in {time.perf_counter() - t0:.0f} s; "
                  f"every stage the same process throughout: {all(cell.pid(s) == pid for s, pid in pids.items())}")
        finally:
            cell.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
