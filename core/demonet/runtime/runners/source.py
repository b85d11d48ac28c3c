"""The source stage's runner: a source's frames onto ``frames/<camera>``, with back-pressure for a file."""

from __future__ import annotations

import hashlib
import logging
import os
import threading
import time
import uuid
from typing import Annotated, Any

import msgspec
import zenoh

from demonet.contract import messages as m
from demonet.runtime.bus import Bus, Publisher
from ...contract.keyspace import parse_alive
from demonet.runtime.launch import RUN_ENV
from .base import Options, StageRunner

log = logging.getLogger("demonet.stage")


class SourceOptions(Options):
    """``camera``: the camera the frames are put under (``frames/<camera>``); ``window``: the frames a file
    source keeps ahead of the vision's answers; ``ack_timeout``: how long it waits for an answer before it
    gives up (s); ``stall``: how long credit may stall with a vision alive before the stream is sent again."""

    camera: str = "front"
    window: Annotated[int, msgspec.Meta(ge=1)] = 8
    ack_timeout: Annotated[float, msgspec.Meta(gt=0)] = 30.0
    stall: Annotated[float, msgspec.Meta(gt=0)] = 4.0


class SourceRunner(StageRunner):
    """Publishes a source's frames. A non-live source waits for the vision stage's
    observations (credit of ``window`` frames), so a file is played with back-pressure
    and no frame is lost; a live source just publishes (latest frame wins).

    Each demonstration is one stream (``Frame.stream``, a fresh id; ``seq`` counts the runner's frames).
    Credit comes only from observations of the stream playing, for frames already sent. When a vision
    stage goes away and one comes back (its liveliness token) while a non-live stream plays, the stream
    is sent again from its first frame, under the same id: the new vision starts the demonstration afresh,
    and what the motion stage already had of it is recognised as such (by demonstration and ``seq``).
    A vision that replaced another before this session heard the first one go shows no token change (the
    key stays alive), so credit that stalls ``stall`` s while a vision is alive sends the stream again too:
    a vision that was only slow acknowledges the frames it has already answered and nothing is lost. A live
    source cannot send again: when a vision comes back mid-demonstration, the rest is a demonstration of its
    own (``NAME~2``, a new stream) that the new vision starts from the blocks at rest."""

    stage = "source"

    Options = SourceOptions

    def __init__(self, bus: Bus, obj: Any, **kw: Any):
        super().__init__(bus, obj, **kw)
        self.camera = self.options.camera
        self.window = self.options.window
        self.ack_timeout = self.options.ack_timeout
        self.stall = self.options.stall
        self.acked = -1
        self.sent = 0
        self.finished = threading.Event()
        self.error = ""
        self.vision_error = ""  # what the vision said when it failed on a frame
        self.stream = ""
        self.resent = 0  # how many times a stream was sent again to a new vision
        self._streams = 0
        self._acked_cv = threading.Condition()
        self._vision_gone = False
        self._visions: set[str] = set()  # vision tokens alive, as this session heard them
        self._credit_at = time.monotonic()  # when credit last grew (or the stream playing began)
        self._refeed = threading.Event()
        self._vision_back = threading.Event()  # for a live source: go on as a new demonstration
        self._cut = 0  # how many times the live demonstration playing was cut by a vision's restart
        self._cut_of = ""  # the source's demonstration those cuts belong to

    @property
    def live(self) -> bool:
        return bool(getattr(self.obj, "live", False))

    def key(self, name: str) -> str:
        return self.bus.keys.frames(self.camera) if name == "frames" else super().key(name)

    def publisher(self, name: str, key: str) -> Publisher:
        """A live stream's frames may drop; its end-of-demonstration marks (``eos_pub``) may not."""
        pub = self.bus.publisher(key, frames=self.live)
        self.eos_pub = self.bus.publisher(key, marks=True) if self.live else pub
        return pub

    def subscribe(self, name: str, key: str) -> None:
        """The observations are credit, counted in zenoh's callback (a live source takes none)."""
        live = self.live
        if not live:
            def on_obs(sample: zenoh.Sample) -> None:
                try:
                    obs = m.decode(m.Observations, sample.payload.to_bytes())
                except m.MalformedMessage:
                    return
                if obs.camera != self.camera or obs.stream != self.stream or not self.stream:
                    return  # another source's, or no source's: no credit
                with self._acked_cv:
                    if obs.seq >= self.sent:
                        return  # credit for a frame not sent yet: not from the vision
                    if obs.error and not self.vision_error:
                        self.vision_error = obs.error
                    if obs.seq > self.acked:
                        self.acked = obs.seq
                        self._credit_at = time.monotonic()
                    self._acked_cv.notify_all()
            self.bus.on_sample(key, on_obs)

    def wire(self) -> None:
        self.pub = self.pubs["frames"]

        def on_token(sample: zenoh.Sample) -> None:  # the vision's comings and goings matter to every source
            name = self.bus.keys.alive_name(str(sample.key_expr))
            if not parse_alive(name).is_stage("vision"):
                return
            if sample.kind == zenoh.SampleKind.DELETE:
                self._visions.discard(name)
                self._vision_gone = True
                return
            self._visions.add(name)
            if self._vision_gone:  # a vision came back: it has none of the stream playing
                self._vision_gone = False
                self._refeed.set()
                self._vision_back.set()
                with self._acked_cv:
                    self._acked_cv.notify_all()
        self.bus.on_liveliness(self.bus.keys.alive(), on_token)

    def _new_stream(self) -> None:
        """A fresh id; under ``demonet launch``, a file's n-th stream has the id it had before the source
        was restarted (the launch's id, the stage's name, n), so the vision re-acknowledges the frames it
        answered and goes on where the killed source stopped."""
        self._streams += 1
        run = os.environ.get(RUN_ENV, "")
        if run and not self.live:
            self.stream = hashlib.sha1(f"{run}/{self.camera}/{self._streams}".encode()).hexdigest()[:16]
        else:
            self.stream = uuid.uuid4().hex[:16]

    def run(self) -> None:
        live = self.live
        try:
            first_seq, skip = 0, 0  # where the stream playing began: its first seq, frames before it
            self._new_stream()
            while True:
                self._refeed.clear()
                self.sent = first_seq
                with self._acked_cv:
                    self.acked = first_seq - 1
                position = 0
                refeed = False
                if not live:  # frames put before the vision's subscription is known to this session
                    self.pub.wait_matched(self.ack_timeout)  # is known here would go nowhere
                    if not self.resent:
                        self._credit_at = time.monotonic()
                for frame in self.obj.frames():
                    position += 1
                    if position <= skip:
                        continue
                    if self.stop_event.is_set():
                        break
                    if live:
                        self._live_cut(frame)
                    frame.camera, frame.stream = self.camera, self.stream
                    frame.seq = self.sent  # numbered by this runner: the credit counts what it sent
                    if not live and not self._wait_credit(frame.seq - self.window):
                        if self._refeed.is_set():
                            refeed = True
                            break
                        self.error = self.vision_error or (f"no vision stage acknowledged frame "
                                                           f"{frame.seq - self.window} within {self.ack_timeout:.0f} s")
                        log.debug("source: %s", self.error)  # the caller reports it
                        break
                    if self.vision_error:
                        self.error = self.vision_error
                        log.debug("source: %s", self.error)  # the caller reports it
                        break
                    (self.eos_pub if frame.eos else self.pub).put(frame)
                    self.sent += 1
                    if frame.eos:
                        if not live:
                            if not self._wait_credit(frame.seq) and self._refeed.is_set():
                                refeed = True
                                break
                            self.error = self.error or self.vision_error
                        first_seq, skip = self.sent, position  # the next demonstration is a new stream
                        self._new_stream()
                if not refeed:
                    break
                self.resent += 1
                log.warning("source: a new vision stage: stream %s sent again from its first frame", self.stream)
        except Exception as exc:
            self.error = f"{type(exc).__name__}: {exc}"
            log.debug("source: %s", self.error)  # the caller reports it
        finally:
            self.finished.set()

    def _live_cut(self, frame: Any) -> None:
        """A live camera cannot send again what a vision that died had seen: when one comes back, the rest
        of the demonstration playing is a new stream and a new demonstration (``NAME~2``), which the new
        vision starts from the blocks at rest — never the old one's tail under its name, which would
        begin it again mid-way (a second start, motions numbered from 0 again)."""
        if frame.demo != self._cut_of:
            self._cut_of, self._cut = frame.demo, 0
            self._vision_back.clear()
        if self._vision_back.is_set():
            self._vision_back.clear()
            self._cut += 1
            self._new_stream()
            log.warning("source: a new vision stage mid-demonstration: the rest of %s is %s~%d", frame.demo,
                        frame.demo, self._cut + 1)
        if self._cut:
            frame.demo = f"{frame.demo}~{self._cut + 1}"

    def _wait_credit(self, seq: int) -> bool:
        """Wait until frame ``seq`` is answered; False when it is not within ``ack_timeout`` s of the last
        credit (sending again included), or the stream must be sent again."""
        start = time.monotonic()
        with self._acked_cv:
            while self.acked < seq:
                now = time.monotonic()
                left = self._credit_at + self.ack_timeout - now
                if left <= 0 or self.stop_event.is_set() or self._refeed.is_set():
                    return False
                if now - max(start, self._credit_at) > self.stall and self._visions and self.sent > self.acked + 1:
                    # frames out, none answered, a vision alive: perhaps not the one they went to
                    log.info("source: no credit for %.0f s with a vision alive: stream %s sent again",
                             now - start, self.stream)
                    self._refeed.set()
                    return False
                self._acked_cv.wait(min(left, 0.1))
        return True
