"""The stage runtime: binds a stage object to its keys and runs it as a thread.

The same runner serves both forms of the pipeline: ``demonet run STAGE`` runs one
runner in its own process; ``demonet learn``/``demo`` run several in one process,
each a thread, over the same zenoh messages. A runner's loop takes one item at a
time from its inbox (fed by zenoh callbacks that never block), decodes it, and
hands it to the stage object. A malformed message is logged, counted and dropped;
an exception in the stage object is logged and counted: the runner keeps going.
"""

from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import Any

import msgspec
import zenoh

from . import messages as m
from .bus import Bus, Inbox, reply, reply_error
from .contract.keyspace import parse_alive
from .interfaces import STAGE_SPECS

log = logging.getLogger("demonet.stage")


class StageRunner(threading.Thread):
    """Base class: subclasses declare their inputs in :meth:`setup` and handle items in :meth:`handle`."""

    stage = "stage"
    poll = 0.05
    quiet_os_errors = False

    def __init__(self, bus: Bus, obj: Any, *, name: str | None = None, token: bool = True, hooks: Any = None):
        """``obj``: the stage object (as :meth:`demonet.plugins.PluginManager.create` builds it); ``hooks``: the
        plugin manager's hook relay (``manager().pm.hook``), for the notification hooks (None: none)."""
        super().__init__(name=f"demonet-{name or self.stage}", daemon=True)
        self.bus = bus
        self.obj = obj
        self.hooks = hooks
        self.alive_name = name or self.stage
        self.inbox = Inbox()
        self.stop_event = threading.Event()
        self.handled = 0
        self.dropped = 0
        self.errors = 0
        self.last_problem = ""
        self._token = token

    def start(self) -> None:
        """Declare the inputs (:meth:`setup`), then the liveliness token, then run: a subclass's fields are
        all set by then, whatever order its ``__init__`` sets them in."""
        self.setup()
        if self._token:
            self.bus.insecure_token(self.alive_name)
            self.bus.token(self.alive_name)
        super().start()

    @classmethod
    def host_options(cls, *, impl: str, model: str | None, options: dict[str, Any], stages: Any) -> dict[str, Any]:
        """The keyword arguments ``demonet run STAGE`` gives this runner, beyond the stage object."""
        return {}

    def notify(self, hook: str, **kwargs: Any) -> None:
        """Call a watcher hook's every implementation (:func:`demonet.plugins.notify`)."""
        from .plugins import notify

        notify(self.hooks, hook, self.alive_name, **kwargs)

    @property
    def on_its_own(self) -> bool:
        """A stage of the cell in its own right, which may have been restarted and missed what came before it:
        it holds a token, and is no thread of ``demonet learn`` (``learn-<stage>``, whose stages start
        together in one process and have nothing to catch up on, least of all from another vision's log)."""
        return self._token and parse_alive(self.alive_name).kind != "learn"

    def wait_stage(self, stage: str, timeout: float) -> bool:
        """Wait (on its liveliness token, which a stage declares after its queryables) for a runner of
        ``stage`` in the cell (a token ``<stage>`` or ``<stage>-<instance>``: :func:`parse_alive`): a query
        sent before this session has heard of one finds no one and returns at once."""
        seen = threading.Event()

        def on_token(sample: zenoh.Sample) -> None:
            if sample.kind == zenoh.SampleKind.PUT and \
                    parse_alive(self.bus.keys.alive_name(str(sample.key_expr))).is_stage(stage):
                seen.set()

        self.bus.on_liveliness(self.bus.keys.alive(), on_token)
        return seen.wait(timeout)

    # subclasses ------------------------------------------------------------
    def setup(self) -> None:
        """Declare subscriptions/queryables into ``self.inbox``."""

    def handle(self, key: str, payload: bytes) -> None:
        """One sample."""

    def handle_query(self, query: zenoh.Query) -> None:
        """One query."""

    def idle(self) -> None:
        """Called when the inbox was empty for one poll interval."""

    # loop ------------------------------------------------------------------
    def run(self) -> None:
        while not self.stop_event.is_set():
            item = self.inbox.get(timeout=self.poll)
            if item is None:
                self.idle()
                continue
            self.process(item)

    def process(self, item: Any) -> None:
        try:
            if isinstance(item, tuple):
                self.handle(*item)
            else:
                self.handle_query(item)
            self.handled += 1
        except m.MalformedMessage as exc:
            self.dropped += 1
            self.last_problem = str(exc)
            log.warning("%s: dropped a malformed message: %s", self.alive_name, exc)
            if not isinstance(item, tuple):
                reply_error(item, str(exc))
        except Exception as exc:
            self.errors += 1
            self.last_problem = f"{type(exc).__name__}: {exc}"
            if isinstance(exc, OSError) or isinstance(exc.__cause__, OSError):  # a full disk, a folder gone (also
                # through a plugin's guard): the operator's to fix, one line (none for a thread of a command that
                # reports it itself: ``quiet_os_errors``)
                if not self.quiet_os_errors:
                    log.error("%s: %s", self.alive_name, self.last_problem)
            else:
                log.exception("%s: error handling a message", self.alive_name)
            if not isinstance(item, tuple):
                reply_error(item, self.last_problem)
            self.failed()

    def failed(self) -> None:
        """Called after an item raised (``errors`` counted, ``last_problem`` set)."""

    def stop(self) -> None:
        self.stop_event.set()


# --------------------------------------------------------------------- source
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

    def __init__(self, bus: Bus, obj: Any, *, camera: str = "front", window: int = 8,
                 ack_timeout: float = 30.0, stall: float = 4.0, **kw: Any):
        self.camera = camera
        self.window = window
        self.ack_timeout = ack_timeout
        self.stall = stall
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
        super().__init__(bus, obj, **kw)

    @classmethod
    def host_options(cls, *, impl: str, model: str | None, options: dict[str, Any], stages: Any) -> dict[str, Any]:
        return {"camera": options.get("camera", "front")}

    def setup(self) -> None:
        live = bool(getattr(self.obj, "live", False))
        self.pub = self.bus.publisher(self.bus.keys.frames(self.camera), frames=live)
        # a live stream's frames may drop; its end-of-demonstration marks may not
        self.eos_pub = self.bus.publisher(self.bus.keys.frames(self.camera), marks=True) if live else self.pub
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
            self.bus.on_sample(self.bus.keys.observations, on_obs)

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
        import hashlib
        import os
        import uuid

        from .launch import RUN_ENV

        self._streams += 1
        run = os.environ.get(RUN_ENV, "")
        if run and not getattr(self.obj, "live", False):
            self.stream = hashlib.sha1(f"{run}/{self.camera}/{self._streams}".encode()).hexdigest()[:16]
        else:
            self.stream = uuid.uuid4().hex[:16]

    def run(self) -> None:
        live = bool(getattr(self.obj, "live", False))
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


# --------------------------------------------------------------------- vision
class VisionRunner(StageRunner):
    """Frames in, observations out. The inbox is a ring of ``RING`` frames: a file or recording is
    played with a credit of 8 frames and never fills it; a live camera that outruns the vision loses
    its oldest frames instead of growing a queue without bound (latest-frame semantics).

    Streams (``Frame.stream``) are the runner's, whatever the vision: one camera plays one stream at a
    time — frames of another while one plays are dropped (a second source, or a forged frame), unless the
    playing one has sent nothing for ``ABANDON`` s; a stream whose demonstration name was already played is
    renamed ``NAME#2``, ``#3``... before the vision sees it, so that the same video played twice is two
    demonstrations and the vision starts afresh (it resets when the name changes). A stream that ended
    and is sent again (under the same id: its source was restarted) is only acknowledged. The starts, motions and
    ends it reports are kept (the last ``KEEP``) and answered on ``observations/log``, for a motion stage
    that was down."""

    stage = "vision"
    RING = 32
    KEEP = 2000
    ABANDON = 5.0

    def setup(self) -> None:
        import collections

        # the ring never drops an end-of-demonstration mark (a frame without pixels: a small payload)
        self.inbox = Inbox(ring=self.RING, precious=lambda item: len(item[1]) < 1024)
        self.bus.subscribe(self.bus.keys.frames("*"), self.inbox, with_source=True)
        self.bus.queryable(self.bus.keys.observation_log, self.inbox)
        self.pub = self.bus.publisher(self.bus.keys.observations)
        self.kept: collections.deque = collections.deque(maxlen=self.KEEP)
        self.playing: dict[str, dict[str, Any]] = {}  # camera -> the stream it plays
        self.names: dict[str, int] = {}  # demonstration name -> how many streams of it were played
        self.ended: collections.OrderedDict[str, str] = collections.OrderedDict()  # stream id -> its name
        self._ack_name = ""
        self.foreign = 0
        self.stolen = 0  # frames of a playing stream from another session than the one that started it: refused

    def handle_query(self, query: zenoh.Query) -> None:
        reply(query, m.ObservationsLog(observations=list(self.kept)))

    def _stream(self, frame: m.Frame, source: str = "") -> str | None:
        """The demonstration name the vision sees this frame under; "" for a frame of the stream playing
        already answered (sent again: acknowledged, not processed again); None: drop it.

        A stream is its source's: bound to the zenoh session that sent its first frame (``source``, from the
        sample's source info). Frames of a playing stream from any other session are refused and counted
        (``stolen``) — unless the owner has sent nothing for ``ABANDON`` s (a source restarted under
        ``demonet launch`` sends its stream again, from a new session)."""
        sid = frame.stream or f"{frame.demo}"  # a stream without an id (an old recording): by name and seq
        now = time.monotonic()
        if frame.stream and sid in self.ended:  # a stream that ended, sent again (its source was restarted)
            self._ack_name = self.ended[sid]
            return ""
        cur = self.playing.get(frame.camera)
        if cur is not None and cur["id"] == sid and source != cur.get("owner", source):
            if not cur["ended"] and now - cur["last"] < self.ABANDON:
                self.stolen += 1
                if self.stolen == 1 or self.stolen % 100 == 0:
                    log.warning("vision: refused %d frame(s) of stream %r on camera %s from session %s: the stream "
                                "is session %s's", self.stolen, sid, frame.camera, source[:8] or "(unnamed)",
                                cur["owner"][:8] or "(unnamed)")
                return None
            cur["owner"] = source  # its owner went quiet: a restarted source takes its stream on
        if cur is not None and cur["id"] == sid and not frame.stream and cur["ended"] and frame.seq <= cur["seq"]:
            cur = None  # an id-less stream played again from its start: a new playing
        elif cur is not None and cur["id"] == sid:
            if frame.seq <= cur["seq"] and not frame.eos:
                self._ack_name = cur["name"]
                return ""  # a frame of this stream already answered (a duplicate)
            cur["seq"], cur["last"] = frame.seq, now
            cur["ended"] = cur["ended"] or frame.eos
            self._ended(frame, cur["name"])
            return cur["name"]
        if cur is not None and not cur["ended"] and now - cur["last"] < self.ABANDON:
            self.foreign += 1
            if self.foreign == 1 or self.foreign % 100 == 0:
                log.warning("vision: dropped %d frame(s) of stream %r of %r on camera %s while %r plays",
                            self.foreign, sid, frame.demo, frame.camera, cur["name"])
            return None
        n = self.names.get(frame.demo, 0) + 1
        self.names[frame.demo] = n
        name = frame.demo if n == 1 else f"{frame.demo}#{n}"
        self.playing[frame.camera] = {"id": sid, "name": name, "seq": frame.seq, "last": now, "ended": frame.eos,
                                      "owner": source}
        self._ended(frame, name)
        return name

    def _ended(self, frame: m.Frame, name: str) -> None:
        if frame.eos and frame.stream:
            self.ended[frame.stream] = name
            while len(self.ended) > self.KEEP:
                self.ended.popitem(last=False)

    def handle(self, key: str, payload: bytes, source: str = "") -> None:
        frame = m.decode(m.Frame, payload)
        name = self._stream(frame, source)
        if name is None:
            return
        if name == "":  # acknowledged again, so that a source sending it again is not held up
            self.pub.put(m.Observations(camera=frame.camera, seq=frame.seq, stamp=frame.stamp, objects=[],
                                        demo=self._ack_name, stream=frame.stream))
            return
        frame.demo = name
        try:
            obs = self.obj.process(frame)
            if not isinstance(obs, m.Observations):
                raise TypeError(f"vision returned {type(obs).__name__}, not Observations")
        except Exception as exc:
            # answer the frame all the same, with the reason: the source stops instead of waiting for a credit
            # that will never come
            self.pub.put(m.Observations(camera=frame.camera, seq=frame.seq, stamp=frame.stamp, objects=[],
                                        demo=frame.demo, error=f"frame {frame.seq}: {exc}", stream=frame.stream))
            raise
        obs.stream = frame.stream
        if obs.initial is not None or obs.segment is not None or obs.eos:
            self.kept.append(obs)
        self.pub.put(obs)


# --------------------------------------------------------------------- motion
class MotionRunner(StageRunner):
    """Observations in; demo boundaries and motion events (with their kind) out.

    Everything it sends is in its log first (:mod:`demonet.motionlog`, ``motions.log`` in the model folder),
    with the observation it came from; a restarted motion stage rebuilds from it what it had (the motion
    numbers of each demonstration, which observations it has turned into messages), asks the vision stage
    for what it reported meanwhile (``observations/log``) and goes on: an observation seen again (a stream
    sent again, or caught up twice) is not turned into a message again."""

    stage = "motion"

    LOG = "motions.log"

    def __init__(self, bus: Bus, obj: Any, *, model_dir: str | None = None, **kw: Any):
        from .motionlog import MotionLogFile

        self.model_dir = Path(model_dir) if model_dir else None
        self.file = MotionLogFile(self.model_dir / self.LOG) if self.model_dir is not None else None
        self.records: list[Any] = list(self.file.records) if self.file is not None else []
        self.counts: dict[str, int] = {}
        self.done: set[tuple[str, int]] = set()
        for r in self.records:
            msg = r.message
            if r.seq >= 0:
                self.done.add((r.demo, r.seq))
            if isinstance(msg, m.MotionEvent):
                self.counts[msg.demo] = max(self.counts.get(msg.demo, 0), msg.index + 1)
        super().__init__(bus, obj, **kw)

    @property
    def log(self) -> list[Any]:
        """Every motion message sent, in order."""
        return [r.message for r in self.records]

    @classmethod
    def host_options(cls, *, impl: str, model: str | None, options: dict[str, Any], stages: Any) -> dict[str, Any]:
        return {"model_dir": model} if model else {}

    def setup(self) -> None:
        self.bus.subscribe(self.bus.keys.observations, self.inbox)
        self.bus.queryable(self.bus.keys.motion_log, self.inbox)
        self.pub = self.bus.publisher(self.bus.keys.motions)

    def run(self) -> None:
        """First what the vision reported while this stage was not there (a stage of its own, restarted,
        may have missed some; in order, before anything that arrives now), then the loop."""
        try:
            if self.on_its_own and self.wait_stage("vision", timeout=5.0):
                for _ in range(3):
                    if self.stop_event.is_set() or self.catch_up(timeout=1.0):
                        break
            super().run()
        finally:
            if self.file is not None:
                self.file.close()

    def catch_up(self, timeout: float = 2.0) -> bool:
        logs = self.bus.query(self.bus.keys.observation_log, None, m.ObservationsLog, timeout=timeout)
        if not logs:
            return False
        for obs in max(logs, key=lambda lg: len(lg.observations)).observations:
            self._observe(obs)
        return True

    def _send(self, msg: Any, obs: m.Observations) -> None:
        """Log (first, so that what was sent can always be recovered), then publish."""
        from .motionlog import Record

        rec = Record(obs.demo, obs.seq, msg)
        if self.file is not None:
            self.file.append(rec)
        self.records.append(rec)
        self.pub.put(msg)

    def handle_query(self, query: zenoh.Query) -> None:
        reply(query, m.MotionLog(messages=self.log))

    def handle(self, key: str, payload: bytes) -> None:
        self._observe(m.decode(m.Observations, payload))

    def _observe(self, obs: m.Observations) -> None:
        if obs.initial is None and obs.segment is None and not obs.eos:
            return
        if (obs.demo, obs.seq) in self.done:
            return  # already turned into messages (seen again: a stream sent again, or a catch-up)
        self.done.add((obs.demo, obs.seq))
        if obs.initial is not None:
            self.counts[obs.demo] = 0
            self._send(m.DemoBoundary(demo=obs.demo, edge="start", states=obs.initial), obs)
        if obs.segment is not None:
            index = self.counts.get(obs.demo, 0)
            self.counts[obs.demo] = index + 1
            event = self.obj.identify(obs.segment, obs.demo, index)
            if self.model_dir is not None:
                self.obj.save(self.model_dir)
            self._send(event, obs)
        if obs.eos:
            self._send(m.DemoBoundary(demo=obs.demo, edge="end", motions=self.counts.get(obs.demo, 0)), obs)


# -------------------------------------------------------------------- learner
class LearnerRunner(StageRunner):
    """Motion messages in; the net out after every change (saved first), and on query."""

    stage = "learner"

    def __init__(self, bus: Bus, obj: Any, *, model_dir: str | None = None, on_change: Any = None, **kw: Any):
        self.model_dir = model_dir
        self.on_change = on_change
        self.ended: list[str] = []
        self.ended_cv = threading.Condition()
        super().__init__(bus, obj, **kw)

    @classmethod
    def host_options(cls, *, impl: str, model: str | None, options: dict[str, Any], stages: Any) -> dict[str, Any]:
        return {"model_dir": model} if model else {}

    def setup(self) -> None:
        if self._token:  # a stage of the cell (not a thread of `learn`): one learner per cell, whose net planners take
            self.bus.lease("learner")
        self.bus.subscribe(self.bus.keys.motions, self.inbox)
        self.bus.queryable(self.bus.keys.net, self.inbox)
        self.pub = self.bus.publisher(self.bus.keys.net)
        self.expected: dict[str, int] = {}

    def run(self) -> None:
        """A stage of its own, at start: what was sent while it was not there (once the motion stage's
        token says its log can be asked for), then the loop."""
        if self.on_its_own and self.wait_stage("motion", timeout=5.0):
            for _ in range(3):
                if self.stop_event.is_set() or self.catch_up(timeout=1.0):
                    break
        super().run()

    def catch_up(self, timeout: float = 2.0) -> bool:
        """Apply every motion message in the motion stage's log (learning is idempotent)."""
        logs = self.bus.query(self.bus.keys.motion_log, None, m.MotionLog, timeout=timeout)
        if not logs:
            return False
        changed = False
        for msg in max(logs, key=lambda lg: len(lg.messages)).messages:
            changed |= self._apply(msg)
        if changed:
            self._changed()
        return True

    def _changed(self) -> None:
        """The net changed (and the learner saved it): tell the plugins, then the cell."""
        if self.on_change is not None:
            self.on_change(self.obj)
        self.notify("demonet_net_changed", net=self.obj.net, model_dir=self.model_dir)
        self.pub.put(self.obj.net.to_message())

    def _apply(self, msg: Any) -> bool:
        if isinstance(msg, m.DemoBoundary):
            changed = self.obj.begin(msg)
            if msg.edge == "start":
                self.expected[msg.demo] = 0
            return changed
        changed = self.obj.observe(msg)
        self.expected[msg.demo] = max(self.expected.get(msg.demo, 0), msg.index + 1)
        return changed

    def handle(self, key: str, payload: bytes) -> None:
        msg = m.decode(m.MotionMsg, payload)
        have = self.expected.get(msg.demo, 0)
        if (isinstance(msg, m.MotionEvent) and msg.index > have) or (
                isinstance(msg, m.DemoBoundary) and msg.edge == "end" and msg.motions > have):
            self.catch_up()  # a gap: events were lost on the way (a cut link, a restart)
        changed = self._apply(msg)
        if changed:
            self._changed()
        if isinstance(msg, m.DemoBoundary) and msg.edge == "end":
            with self.ended_cv:
                self.ended.append(msg.demo)
                self.ended_cv.notify_all()

    def handle_query(self, query: zenoh.Query) -> None:
        reply(query, self.obj.net.to_message())

    def failed(self) -> None:
        with self.ended_cv:  # whoever waits for a demonstration's end hears of it at once (a full disk)
            self.ended_cv.notify_all()

    def wait_demo_end(self, demo: str, timeout: float) -> bool:
        """True once the learner has seen ``demo`` end; False after ``timeout``, or as soon as an item raised."""
        errors = self.errors
        with self.ended_cv:
            return self.ended_cv.wait_for(lambda: demo in self.ended or self.errors > errors, timeout) \
                and demo in self.ended


# -------------------------------------------------------------------- planner
CAP_STATES, CAP_SECONDS, CAP_PLANS, MAX_TOKENS = 2_000_000, 30.0, 64, 1000  # a planner's limits, stage or command


def capped(asked: Any, caps: Any) -> Any:
    """The budget a request gets: what it asks, within the host's ``caps`` (a :class:`~demonet.Budget` each)."""
    from .interfaces import Budget

    return Budget(max_states=max(1, min(asked.max_states, caps.max_states)),
                  max_seconds=max(0.0, min(asked.max_seconds, caps.max_seconds)),
                  max_plans=max(1, min(asked.max_plans, caps.max_plans)))


def marking_problem(name: str, marking: dict[str, int], max_tokens: int = MAX_TOKENS) -> str:
    """Why a marking is refused before planning ("" when it is not): a place with more than ``max_tokens``."""
    bad = {p: n for p, n in marking.items() if not 0 <= n <= max_tokens}
    if not bad:
        return ""
    shown = dict(list(bad.items())[:3])
    return f"refused: the {name} marking has {shown}; this host plans with 0 to {max_tokens} tokens a place"


class PlannerRunner(StageRunner):
    """Answers plan queries with the learner's latest net, asked for at each query (the learner answers
    on the net key; a net merely published there by anyone is not taken). Without an answer it plans
    with the last net it had, or the one it was started with (``--model``).

    Limits are the host's, whatever a request asks: each budget is capped (``caps``: seconds, states, plans),
    a marking with more than ``max_tokens`` tokens in a place is refused, and plans are made by ``workers``
    threads so that a long search does not hold up the next request; at most ``max_pending`` wait, and a
    request beyond that is answered at once, ``ok=false``, "busy"."""

    stage = "planner"

    def __init__(self, bus: Bus, obj: Any, *, net: Any = None, planner_name: str = "", caps: Any = None,
                 max_tokens: int = 1000, workers: int = 2, max_pending: int = 16, **kw: Any):
        from concurrent.futures import ThreadPoolExecutor

        from .interfaces import Budget

        self.net = net
        self.planner_name = planner_name
        self.caps = caps or Budget(max_states=CAP_STATES, max_seconds=CAP_SECONDS, max_plans=CAP_PLANS)
        self.max_tokens = max_tokens
        self.max_pending = max_pending
        self._pool = ThreadPoolExecutor(max_workers=max(1, workers), thread_name_prefix="demonet-plan")
        self._pending = 0
        self._net_lock = threading.Lock()
        self._count_lock = threading.Lock()
        super().__init__(bus, obj, **kw)

    @classmethod
    def host_options(cls, *, impl: str, model: str | None, options: dict[str, Any], stages: Any) -> dict[str, Any]:
        """``--option cap_seconds=S cap_states=N cap_plans=N max_tokens=N workers=N max_pending=N``."""
        from .interfaces import Budget
        from .model import Model

        caps = Budget(max_states=int(options.get("cap_states", CAP_STATES)),
                      max_seconds=float(options.get("cap_seconds", CAP_SECONDS)),
                      max_plans=int(options.get("cap_plans", CAP_PLANS)))
        out: dict[str, Any] = {"planner_name": impl, "caps": caps,
                               "max_tokens": int(options.get("max_tokens", MAX_TOKENS)),
                               "workers": int(options.get("workers", 2)),
                               "max_pending": int(options.get("max_pending", 16))}
        if model and Model.exists(model):
            out["net"] = Model.load(model).net  # until the learner publishes a newer one
        return out

    def setup(self) -> None:
        self.bus.queryable(self.bus.keys.plan, self.inbox)
        self.plans = self.bus.publisher(self.bus.keys.plans)

    def stop(self) -> None:
        super().stop()
        self._pool.shutdown(wait=False, cancel_futures=True)

    def handle_query(self, query: zenoh.Query) -> None:
        """The runner's thread: decode and check the request, then hand it to a worker (or say busy)."""
        if query.payload is None:
            raise m.MalformedMessage("a plan query needs a PlanRequest payload")
        req = m.decode(m.PlanRequest, query.payload.to_bytes())
        for name, marking in (("initial", req.initial_marking), ("final", req.final_marking)):
            problem = marking_problem(name, marking, self.max_tokens)
            if problem:
                reply(query, m.PlanReply(ok=False, planner=self.planner_name, initial_marking=req.initial_marking,
                                         final_marking=req.final_marking, error=problem))
                return
        with self._count_lock:
            busy = self._pending >= self.max_pending
            if not busy:
                self._pending += 1
        if busy:
            reply(query, m.PlanReply(ok=False, planner=self.planner_name, initial_marking=req.initial_marking,
                                     final_marking=req.final_marking,
                                     error=f"busy: {self.max_pending} plan requests are waiting; ask again later"))
            return
        self._pool.submit(self._answer, query, req)

    def _answer(self, query: zenoh.Query, req: m.PlanRequest) -> None:
        try:
            answer = self._plan(req)
            self.notify("demonet_plan_ready", reply=answer)
            reply(query, answer)
            self.plans.put(answer)  # for watchers (view, record): every plan this host made
        except Exception as exc:  # a plugin that raised: an error reply, as on the runner's thread
            self.errors += 1
            self.last_problem = f"{type(exc).__name__}: {exc}"
            log.exception("%s: error planning", self.alive_name)
            reply_error(query, self.last_problem)
        finally:
            with self._count_lock:
                self._pending -= 1

    def _plan(self, req: m.PlanRequest) -> m.PlanReply:
        from .interfaces import Budget
        from .petri import PlanningError

        with self._net_lock:
            self._fetch_net()
            net = self.net
        if net is None:
            return m.PlanReply(ok=False, error="the planner has no net yet (no learner answered)")
        if req.planner and self.planner_name and req.planner != self.planner_name:
            return m.PlanReply(ok=False, planner=self.planner_name, initial_marking=req.initial_marking,
                               final_marking=req.final_marking,
                               error=f"this planner host runs {self.planner_name!r}, not {req.planner!r}")
        budget = capped(Budget(max_states=req.max_states, max_seconds=req.max_seconds, max_plans=req.max_plans),
                        self.caps)
        try:
            return self.obj.plan(net, req.initial_marking, req.final_marking, budget)
        except PlanningError as exc:
            return m.PlanReply(ok=False, error=str(exc), planner=self.planner_name,
                               initial_marking=req.initial_marking, final_marking=req.final_marking)

    def _fetch_net(self) -> None:
        from .petri import PetriNet

        learner = self.bus.lease_holder("learner", timeout=0.5)
        if not learner:
            return  # no learner holds the cell's lease: the net it has (nobody else's is taken)
        # only the learner's answer, whatever else answers on `net` (and so never a revision above the learner's)
        nets = self.bus.query(self.bus.keys.net, None, m.NetMsg, timeout=0.5, accept=lambda zid: zid == learner)
        for msg in sorted(nets, key=lambda n: -n.revision):
            try:
                self.net = PetriNet.from_message(msg)
                return
            except ValueError as exc:  # an inconsistent net: keep the one we have
                log.warning("planner: ignored a net that does not check: %s", exc)


# ---------------------------------------------------------------------- robot
class RobotRunner(StageRunner):
    """Answers execute queries through the core's executor (:mod:`demonet.executor`): each step with the
    robot object, looking after each (when the robot can see), re-planning with ``planner`` from what is
    seen. It executes only the model it was started with (``net``, from ``model_dir``)."""

    stage = "robot"

    def __init__(self, bus: Bus, obj: Any, *, net: Any = None, model_dir: str | None = None, planner: Any = None,
                 max_replans: int = 3, **kw: Any):
        self.net = net
        self.model_dir = Path(model_dir).resolve() if model_dir else None
        self.planner = planner
        self.max_replans = max_replans
        self._journal_file: Any = None  # opened at the first request with an id
        super().__init__(bus, obj, **kw)

    @classmethod
    def host_options(cls, *, impl: str, model: str | None, options: dict[str, Any], stages: Any) -> dict[str, Any]:
        from .model import Model

        if not model:
            return {}
        out: dict[str, Any] = {"model_dir": model,
                               "planner": stages.create("planner", str(options.get("planner") or stages.replanner()),
                                                        {"model_dir": model})}
        if Model.exists(model):
            out["net"] = Model.load(model).net  # without one it answers every request "no model"
        return out

    def setup(self) -> None:
        self.bus.lease("robot")  # one robot per cell: a second robot stage refuses to start (LeaseHeld)
        self.bus.queryable(self.bus.keys.execute, self.inbox)
        self.steps = self.bus.publisher(self.bus.keys.steps)

    def _on_event(self, event: m.StepEvent) -> None:
        self.steps.put(event)  # for watchers (view, record): each step as it is done
        self.notify("demonet_step_done", event=event)

    def handle_query(self, query: zenoh.Query) -> None:
        if query.payload is None:
            raise m.MalformedMessage("an execute query needs an ExecuteRequest payload")
        req = m.decode(m.ExecuteRequest, query.payload.to_bytes())
        from .modelio import bad_id, check_id

        for what, value in [("request id", req.id)] * bool(req.id) + [("transition", t) for t in req.plan] + \
                [("place", p) for p in [*req.initial, *req.goal]]:
            if bad_id(value):
                try:
                    check_id(value, what)
                except ValueError as exc:
                    reply(query, m.ExecuteReply(ok=False, error=f"refused: {exc}"))
                    return
        if req.model_dir and (self.model_dir is None or Path(req.model_dir).resolve() != self.model_dir):
            reply(query, m.ExecuteReply(ok=False, error=f"refused: this robot executes only its own model "
                                                        f"({self.model_dir or 'none'}), not {req.model_dir}"))
            return
        if self.net is None:
            reply(query, m.ExecuteReply(ok=False, error="the robot stage has no model (start it with --model)"))
            return
        reply(query, self.execute(req))

    JOURNAL = "executions.jsonl"
    MAX_ID = 200

    def execute(self, req: m.ExecuteRequest) -> m.ExecuteReply:
        """Run one request through the executor; one with an ``id`` is journaled (:mod:`demonet.journal`) and
        resumed, or answered again, when the same id comes back."""
        from .executor import Executor

        history: dict[str, Any] = {}
        journal = None
        if req.id:
            if len(req.id) > self.MAX_ID:
                return m.ExecuteReply(ok=False, error=f"refused: a request id is at most {self.MAX_ID} characters")
            journal = self._journal()
            run = journal.get(req.id)
            if run is not None:
                if run["request"]["plan"] != list(req.plan):
                    return m.ExecuteReply(ok=False, error=f"refused: request id {req.id} was used for another plan "
                                                          f"({' '.join(run['request']['plan'])})")
                if run["reply"] is not None:
                    log.info("%s: request %s was answered before: the same answer again", self.alive_name, req.id)
                    return msgspec.convert(run["reply"], m.ExecuteReply)
                history = {"start": run["start"], "entries": list(run["entries"])}
                log.info("%s: resuming request %s after %d step(s)", self.alive_name, req.id,
                         sum(1 for e in history["entries"] if "transition" in e))
            else:
                journal.write(req.id, "request", {"plan": list(req.plan), "goal": dict(req.goal),
                                                  "initial": dict(req.initial)})
        ex = Executor(self.obj, self.net, self.planner, model_dir=str(self.model_dir or ""),
                      max_replans=self.max_replans, name=self.alive_name, on_event=self._on_event,
                      step_ids=req.id, journal=(lambda kind, d: journal.write(req.id, kind, d)) if journal else None)
        res = ex.run(list(req.plan), goal=dict(req.goal) or None, initial=dict(req.initial) or None,
                     history=history)
        lines = []
        for s in res.steps:
            if "replan" in s:
                lines.append(f"re-plan: {s['replan'] if isinstance(s['replan'], str) else ' '.join(s['replan'])}")
            else:
                lines.append(f"{s['transition']}: {'done' if s['ok'] else 'failed'}: {s.get('message', '')}")
        out = m.ExecuteReply(ok=res.success, error="" if res.success else (res.problem or
                             "the goal marking was not reached"), steps_done=res.steps_done,
                             final_marking=res.final_marking, replans=res.replans, steps=lines)
        if journal is not None:
            journal.write(req.id, "reply", m.to_builtins(out))
        return out

    def _journal(self) -> Any:
        from .journal import ExecutionJournal

        if self._journal_file is None:
            self._journal_file = ExecutionJournal(self.model_dir / self.JOURNAL)
        return self._journal_file


# each stage's runner, as its declaration names it (demonet.interfaces.STAGE_SPECS)
RUNNERS: dict[str, type[StageRunner]] = {s.name: s.load_runner() for s in STAGE_SPECS}
