"""SIGKILL each stage of a running cell at random points of a demonstration, N times per stage, and count
the runs whose net is identical to the one learned without a kill (issue #14; docs/BENCHMARKS.md).

    .venv/bin/python benchmarks/kills.py [--runs 20] [--stages vision,motion,learner,planner,router,source,robot]
                                         [--input 3block-exact | drawn[:CONDITIONS] | VIDEO.mp4]

Each run: `demonet launch` of a router and the vision, motion, learner and planner stages on loopback; the
3-block recording replayed with back-pressure; the stage SIGKILLed after a random number of observations
(seeded per run, 5 to 250 of the recording's 304) and restarted by the launcher. The helpers are the
test's (tests/test_restart.py). ``--input drawn:all`` films the 3-block demonstration with the OpenCV
renderer (not the simulator) under every webcam condition and plays that video from a source stage of the
launch instead (whatever stage is killed); a video path plays that video.

Stage ``robot``: a cell of the hardware stub's robot stage and the fake arm bridge carries the learned
model's whole plan out (`demonet.remote.execute`); the robot stage is SIGKILLed after a random number of
steps and a random part of the next, and restarted by the launcher. A run counts when the reply is a
success and the bridge carried every step of the plan out exactly once, in order."""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))

from test_restart import DEMONET, run_robot_kill, run_with_kill  # noqa: E402


def main() -> int:
    import signal

    signal.signal(signal.SIGTERM, lambda *a: sys.exit(1))  # so that a killed run still stops its cell (finally)
    p = argparse.ArgumentParser()
    p.add_argument("--runs", type=int, default=20)
    p.add_argument("--stages", default="vision,motion,learner,planner,router,source,robot")
    p.add_argument("--input", default="3block-exact", help="a recording in tests/data, drawn[:CONDITIONS], or a video")
    args = p.parse_args()
    keep = tempfile.TemporaryDirectory()
    source = args.input
    if source.startswith("drawn"):
        import subprocess

        cond = source.partition(":")[2]
        subprocess.run([*DEMONET, "demonstrate", "3block-exact", "--renderer", "drawn", "--size", "320x240",
                        "--seed", "1", "--out", str(Path(keep.name) / "film")] + (["--conditions", cond] if cond else []),
                       check=True, capture_output=True)
        source = str(Path(keep.name) / "film" / "3block-exact.mp4")
        print(f"input: the 3-block demonstration drawn by the OpenCV renderer, conditions {cond or 'none'}")
    reference, _, code = run_with_kill(DEMONET, Path(keep.name) / "ref", None, 0, source)
    assert code == 0, "the run without a kill failed"
    model = Path(keep.name) / "ref" / "model"
    print(f"reference: {len(reference[0])} places, {len(reference[1])} transitions")
    for stage in args.stages.split(","):
        same, points, t0 = 0, [], time.perf_counter()
        for run in range(args.runs):
            with tempfile.TemporaryDirectory() as tmp:
                try:
                    if stage == "robot":
                        out = run_robot_kill(DEMONET, Path(tmp), model, 1000 * run + 17)
                        ok, at = out["reply"].ok and out["carried"] == out["plan"], out["at"]
                        if not ok:
                            at = f"{at}: the arm did {out['carried']}; {out['reply'].error}"
                    else:
                        net, at, code = run_with_kill(DEMONET, Path(tmp) / "cell", stage, 1000 * run + 17, source)
                        ok = code == 0 and net == reference
                except AssertionError as exc:
                    ok, at = False, f"{1000 * run + 17}: {exc}"[:160]
            same += ok
            points.append(at)
            if not ok:
                print(f"  {stage} run {run}: killed at {at}: NOT the same net", flush=True)
        what = "plans carried out once each" if stage == "robot" else "identical nets"
        print(f"{stage}: {same}/{args.runs} {what} (killed at {sorted(points, key=str)}; "
              f"{time.perf_counter() - t0:.0f} s)", flush=True)
    keep.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
