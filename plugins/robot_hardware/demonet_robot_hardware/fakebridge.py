"""A stand-in for a real arm bridge, for tests: it checks each trajectory and acknowledges it.

    python -m demonet_robot_hardware.fakebridge --connect tcp/127.0.0.1:7447 --cell default

It declares the bridge's liveliness token, answers ``demonet/<cell>/robot/hw/trajectory``
queries with an HwAck (``done`` when every point is within NAO's joint ranges and time
runs forward), and exits on SIGTERM. It moves nothing: it is a test peer.
"""

from __future__ import annotations

import argparse
import signal
import threading

import numpy as np

from demonet import arm as nao
from demonet import messages as m
from demonet.bus import Bus, BusConfig, reply


def check(traj: m.HwTrajectory) -> str:
    if traj.joints != [j for j, _ in nao.NAO_JOINTS]:
        return f"unexpected joints {traj.joints}"
    q = np.asarray(traj.positions, float)
    if q.shape != (len(traj.times), 5) or len(traj.magnet) != len(traj.times):
        return "times, positions and magnet differ in length"
    if np.any(np.diff(traj.times) <= 0):
        return "time does not run forward"
    if np.any(q < nao.LO - 1e-6) or np.any(q > nao.HI + 1e-6):
        return "a joint leaves its range"
    return ""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--connect", action="append", default=[])
    ap.add_argument("--cell", default="default")
    ap.add_argument("--fail", action="append", default=[],
                    help="report this step not done the first time it comes (a slipped grasp), e.g. --fail t2")
    args = ap.parse_args(argv)
    fail = set(args.fail)
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *a: stop.set())
    signal.signal(signal.SIGINT, lambda *a: stop.set())
    with Bus(BusConfig(connect=args.connect), cell=args.cell) as bus:
        inbox = bus.queryable(bus.keys.hw("trajectory"))
        bus.token("hw-bridge")
        print("fake bridge ready", flush=True)
        while not stop.is_set():
            q = inbox.get(timeout=0.05)
            if q is None:
                continue
            try:
                traj = m.decode(m.HwTrajectory, q.payload.to_bytes())
            except (m.MalformedMessage, AttributeError) as exc:
                reply(q, m.HwAck(step="?", done=False, message=str(exc)))
                continue
            problem = check(traj)
            if not problem and traj.step in fail:
                fail.discard(traj.step)
                problem = "the magnet lost the block (a scripted fault)"
            reply(q, m.HwAck(step=traj.step, done=not problem, message=problem or "done"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
