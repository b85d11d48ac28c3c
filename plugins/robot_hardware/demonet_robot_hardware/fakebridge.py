"""A stand-in for a real arm bridge, for tests: it checks each trajectory and acknowledges it.

    python -m demonet_robot_hardware.fakebridge --connect tcp/127.0.0.1:7447 --cell default

It declares the bridge's liveliness token, answers ``demonet/<cell>/robot/hw/trajectory``
queries with an HwAck (``done`` when every point is within NAO's joint ranges and time
runs forward), and exits on SIGTERM. It moves nothing: it is a test peer.

Like a real bridge it is idempotent: a trajectory whose ``id`` it has carried out is acknowledged
again as it was, not carried out twice (a robot stage restarted mid-step sends its step again
under the same id). ``--log FILE`` appends one JSON line per trajectory carried out (``id``,
``step``), fsynced, for a test to count; ``--pace S`` takes S seconds of wall time per second of
trajectory, as an arm would (0: at once). ``--picture FILE --shows STEP=IMAGE``: a camera over the
table, for a robot that looks (its ``looks=FILE``): once STEP is carried out, and before it is
acknowledged, IMAGE is what FILE shows (copied in atomically).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import threading
from collections import OrderedDict

import numpy as np

from demonet_kit import arm as nao
from demonet import messages as m
from demonet.bus import Bus, BusConfig, reply
from demonet.runtime.signals import catch_signals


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
    ap.add_argument("--log", help="append a JSON line per trajectory carried out")
    ap.add_argument("--pace", type=float, default=0.0, help="wall seconds per trajectory second (0: at once)")
    ap.add_argument("--picture", help="the picture file a camera over the table writes (with --shows)")
    ap.add_argument("--shows", action="append", default=[], metavar="STEP=IMAGE",
                    help="once STEP is carried out, --picture shows IMAGE (repeatable)")
    args = ap.parse_args(argv)
    shows = dict(item.split("=", 1) for item in args.shows)
    if shows and not args.picture:
        ap.error("--shows needs --picture")
    fail = set(args.fail)
    done: OrderedDict[str, m.HwAck] = OrderedDict()  # ids carried out, and their answers (the last 1000)
    log = open(args.log, "a", encoding="utf-8") if args.log else None
    stop = threading.Event()
    catch_signals(stop)  # not stop.set() in the handler: it takes the lock the loop's stop.wait() holds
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
            if traj.id and traj.id in done:
                again = done[traj.id]
                reply(q, again if again.step == traj.step else m.HwAck(
                    step=traj.step, done=False, message=f"id {traj.id} was {again.step}, not {traj.step}"))
                continue
            problem = check(traj)
            if not problem and traj.step in fail:
                fail.discard(traj.step)
                problem = "the magnet lost the block (a scripted fault)"
            if not problem and args.pace > 0 and stop.wait(args.pace * traj.times[-1]):
                break  # stopped mid-trajectory: no answer
            ack = m.HwAck(step=traj.step, done=not problem, message=problem or "done")
            if traj.id:
                done[traj.id] = ack
                while len(done) > 1000:
                    done.popitem(last=False)
            if log is not None and not problem:
                log.write(json.dumps({"id": traj.id, "step": traj.step}) + "\n")
                log.flush()
                os.fsync(log.fileno())
            if not problem and traj.step in shows:  # the camera sees the step done before it is acknowledged
                tmp = f"{args.picture}.tmp{os.path.splitext(args.picture)[1]}"
                shutil.copyfile(shows[traj.step], tmp)
                os.replace(tmp, args.picture)
            reply(q, ack)
    if log is not None:
        log.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
