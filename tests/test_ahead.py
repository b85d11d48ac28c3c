"""A frame's segmentation begun ahead in the worker process (demonet.perception.vision.ahead): the same blobs
and scene to the bit as segmented in turn, a worker that dies leaves every frame segmented here, and the
vision runner hands a vision that prefetches the frame waiting next in its ring."""

from __future__ import annotations

import importlib
import logging

import numpy as np
import pytest

from demonet import messages as m
from demonet.contract.interfaces import Prefetches
from demonet.perception.sources import read_video
from demonet.perception.vision.ahead import ahead

seg = importlib.import_module("demonet.perception.vision.segment")  # (the package's `segment` is the function)


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    from demonet_kit.conditions import conditions_for, with_look
    from demonet_kit.drawn import film
    from demonet_kit.scenario import load_scenario

    out = tmp_path_factory.mktemp("ahead")
    c = with_look(conditions_for("shake", seed=4), "wood", "arm")
    paths = film(load_scenario("2block-exact"), out, c, 640, 480)
    return read_video(paths["video"])[0]


def run(frames, ahead_of: bool, kill_at: int | None = None) -> list:
    s = seg.Segmenter()
    out = []
    for i, f in enumerate(frames):
        if ahead_of and i + 1 < len(frames):
            s.prefetch(frames[i + 1])
        if kill_at == i:
            ahead().proc.kill()
        blobs = s(f, debug=True)
        sc = s.scene
        out.append((repr(blobs), repr(sc.rejected), sc.boxes, sc.mover.tobytes(), sc.age.tobytes()
                    if sc.age is not None else None, s.shift))
    return out


@pytest.fixture
def pinned():
    ahead().pin("ahead")  # (every frame through the worker: not only the frames it is timed for)
    yield
    ahead().pin(None)


def test_a_film_segmented_ahead_in_the_worker_gives_the_same_blobs_and_scene(frames, pinned):
    assert ahead().wait_ready(60.0), "the worker process did not start"
    before = ahead().answered
    assert run(frames, ahead_of=True) == run(frames, ahead_of=False)
    assert ahead().answered - before >= len(frames) - 2  # every frame but the first two came from the worker


def test_the_worker_is_tried_only_with_a_core_idle_and_kept_only_while_frames_are_faster_with_it(monkeypatch):
    """The phases of Ahead.timed: the machine's idle cores measured first (the worker needs one), then both ways
    timed, the faster kept (the worker only when clearly faster), then both again; a new worker's first fronts
    are not timed; a pinned way is kept."""
    from demonet.perception.vision import ahead as mod

    idle = [0.2]
    monkeypatch.setattr(mod, "_idle_cores", lambda since: idle[0])

    def frames(w, n, seconds, way):
        for _ in range(n):
            assert w.wanted() == (way == "ahead")
            w.timed(seconds, way)

    w = mod.Ahead()
    frames(w, mod.CHECK, 0.005, "here")  # every core busy: no worker, for KEEP frames, then checked again
    frames(w, mod.KEEP, 0.005, "here")
    assert w.phase == "check"
    idle[0] = 1.0
    frames(w, mod.CHECK, 0.005, "here")  # a core idle: the worker is tried
    assert w.phase == "probe-ahead"
    frames(w, mod.PROBE, 0.001, "ahead")  # a new worker's first fronts: not timed
    assert w.phase == "probe-ahead" and w.left == mod.PROBE
    w.answered = mod.WARM
    for with_it, without in ((0.003, 0.005), (0.0049, 0.005), (0.008, 0.006)):
        frames(w, mod.PROBE, with_it, "ahead")
        frames(w, mod.PROBE, without, "here")
        kept = "ahead" if with_it <= mod.MARGIN * without else "here"
        assert w.phase == kept
        frames(w, mod.KEEP, 0.001, kept)
        if kept == "here":  # (the idle core checked again before the worker is tried)
            frames(w, mod.CHECK, 0.005, "here")
        assert w.phase == "probe-ahead"
    w.pin("here")
    frames(w, 3 * mod.KEEP, 0.001, "here")
    assert not w.wanted()
    w._all_threads()  # (OpenCV's threads in this process as they were: a check sets one)


def test_a_worker_that_dies_leaves_every_frame_segmented_here(frames, caplog, pinned):
    assert ahead().wait_ready(60.0)
    with caplog.at_level(logging.WARNING):
        got = run(frames, ahead_of=True, kill_at=len(frames) // 2)
    assert got == run(frames, ahead_of=False)
    assert ahead().failed and "worker process failed" in caplog.text
    ahead().stop()  # (a fresh worker for whatever test comes next)


def test_the_worker_stopped_mid_film_or_held_or_fed_mixed_sizes_never_gives_another_frames_blobs(frames, pinned,
                                                                                                monkeypatch):
    """A worker stopped mid-film and started again (it must be told the first frame again), one that stops
    reading (given up within ANSWER s, never waited on for ever), and frames of two sizes in turn (every front
    given up frees its slot: the worker serves the steady frames after them): the same blobs every time."""
    import os
    import signal

    import cv2

    from demonet.perception.vision import ahead as mod

    want = run(frames, ahead_of=False)
    assert ahead().wait_ready(60.0)
    s = seg.Segmenter()
    got = []
    for i, f in enumerate(frames):
        if i == len(frames) // 3:
            ahead().stop()
            assert ahead().wait_ready(60.0)
        if i + 1 < len(frames):
            s.prefetch(frames[i + 1])
        blobs = s(f, debug=True)
        got.append((repr(blobs), repr(s.scene.rejected), s.scene.boxes, s.scene.mover.tobytes(),
                    s.scene.age.tobytes() if s.scene.age is not None else None, s.shift))
    assert got == want
    monkeypatch.setattr(mod, "ANSWER", 1.0)
    held = seg.Segmenter()
    held(frames[0])
    os.kill(ahead().proc.pid, signal.SIGSTOP)  # (its pipe fills with the first frame's message)
    held.prefetch(frames[1])
    assert ahead().failed  # given up, not waited on
    assert repr(held(frames[1], debug=True)) == want[1][0]  # (segmented here, as in turn)
    ahead().stop()
    assert ahead().wait_ready(60.0)
    small = [cv2.resize(f, (600, 450)) for f in frames[:8]]
    mixed = [f for pair in zip(frames[:8], small) for f in pair] + frames[8:]
    before = ahead().answered
    assert run(mixed, ahead_of=True) == run(mixed, ahead_of=False)
    assert ahead().answered - before >= len(frames) - 8 - 4  # the steady frames after the mixed ones


def test_frames_the_worker_cannot_take_are_segmented_here_and_leave_opencvs_threads(monkeypatch):
    """Frames too large for a slot: the worker is not started for them, the frames go on here after PROBE of
    them, and this process's OpenCV keeps its threads."""
    import cv2

    from demonet.perception.vision import ahead as mod

    ahead().stop()
    monkeypatch.setattr(mod, "SLOT_BYTES", 1 << 16)
    monkeypatch.setattr(mod, "_idle_cores", lambda since: 2.0)
    threads = cv2.getNumThreads()
    w = mod.Ahead()
    monkeypatch.setattr(mod, "_ahead", w)
    monkeypatch.setattr(mod, "_owner", __import__("os").getpid())
    big = [np.full((480, 640, 3), v, np.uint8) for v in range(40, 40 + mod.CHECK + mod.PROBE + 4)]
    s = seg.Segmenter()
    for i, f in enumerate(big):
        if i + 1 < len(big):
            s.prefetch(big[i + 1])
        s(f)
    assert w.proc is None and w.phase == "here" and cv2.getNumThreads() == threads


FORK = """
import importlib, os, sys
import cv2, numpy as np
seg = importlib.import_module("demonet.perception.vision.segment")
from demonet.perception.vision.ahead import ahead
def frame(colour, x):
    f = np.full((480, 640, 3), (150, 160, 170), np.uint8)
    cv2.rectangle(f, (x, 300), (x + 60, 360), colour, -1)
    return f
fa, fb = frame((40, 40, 200), 100), frame((200, 60, 40), 400)
ahead().pin("ahead")
assert ahead().wait_ready(60)
a = seg.Segmenter()
a.prefetch(fa)  # the parent's ticket
pid = os.fork()
if pid == 0:
    ahead().pin("ahead")
    assert ahead().wait_ready(60)
    b = seg.Segmenter()
    b.prefetch(fb)  # the child's first ticket, for another frame
    ok = repr(a(fa)) == repr(seg.Segmenter()(fa)) and repr(b(fb)) == repr(seg.Segmenter()(fb))
    os._exit(0 if ok else 3)
_, status = os.waitpid(pid, 0)
print("child", os.waitstatus_to_exitcode(status), "parent", repr(a(fa)) == repr(seg.Segmenter()(fa)))
"""


def test_a_forked_child_never_takes_its_parents_fronts_for_its_own():
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-c", FORK], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.split() == ["child", "0", "parent", "True"], out.stdout + out.stderr


class Spy:
    """A vision that prefetches: what it was handed, in order."""

    provides = (Prefetches,)

    def __init__(self, fail: bool = False) -> None:
        self.calls: list[tuple[str, int, int]] = []
        self.fail = fail

    def prefetch(self, frame: m.Frame) -> None:
        self.calls.append(("prefetch", frame.seq, id(frame)))
        if self.fail:
            raise RuntimeError("no")

    def process(self, frame: m.Frame) -> m.Observations:
        self.calls.append(("process", frame.seq, id(frame)))
        return m.Observations(camera=frame.camera, seq=frame.seq, stamp=frame.stamp, objects=[], demo=frame.demo)


def frame(seq: int, eos: bool = False, stamp: float | None = None) -> tuple[str, bytes, str]:
    msg = m.Frame(camera="front", seq=seq, stamp=seq / 30 if stamp is None else stamp, width=1, height=1,
                  encoding="bgr8", data=b"\0\0\0", demo="d", stream="s1", eos=eos)
    return ("demonet/c/frames/front", m.encode(msg), "src")


@pytest.mark.parametrize("case", ["played", "fails", "live"])
def test_the_vision_runner_hands_the_frame_waiting_next_to_a_vision_that_prefetches(demonet_bus, case, caplog):
    """A stream played faster than it was filmed (its stamps ahead of the clock): each frame waiting next is
    handed over before its turn, the very object processed next; a prefetch that raises is logged once and
    never called again; a live camera's frames (stamped as they come) are not prefetched."""
    from demonet.runtime.runners.vision import VisionRunner

    spy = Spy(fail=case == "fails")
    runner = VisionRunner(demonet_bus, spy, token=False)
    runner.setup()
    stamp = 0.0 if case == "live" else None  # (a clock that never runs ahead of the one reading it)
    try:
        for item in (frame(0, stamp=stamp), frame(1, stamp=stamp), frame(2, stamp=stamp), frame(3, stamp=stamp),
                     frame(4, eos=True)):
            runner.inbox.put(item)
        with caplog.at_level(logging.WARNING):
            while len(runner.inbox):
                runner.process(runner.inbox.get(timeout=0))
    finally:
        runner.stop()
    processed = [(seq, ident) for kind, seq, ident in spy.calls if kind == "process"]
    fetched = [(seq, ident) for kind, seq, ident in spy.calls if kind == "prefetch"]
    assert [seq for seq, _ in processed] == [0, 1, 2, 3, 4]
    if case == "fails":
        assert [seq for seq, _ in fetched] == [2] and "prefetch failed" in caplog.text
    elif case == "live":
        assert fetched == []
    else:  # from the second frame on (the first has no pace yet); the end of the stream is no frame to begin
        assert [seq for seq, _ in fetched] == [2, 3]
        assert all(ident == dict(processed)[seq] for seq, ident in fetched)
        kinds = [kind for kind, *_ in spy.calls]
        assert kinds == ["process", "prefetch", "process", "prefetch", "process", "process", "process"]
