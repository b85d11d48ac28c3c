"""The vision stage's runner: frames in, observations out; the streams are the runner's, whatever the vision."""

from __future__ import annotations

import collections
import logging
import time
from typing import Any

import msgspec
import zenoh

from demonet.contract import messages as m
from demonet.contract.interfaces import Prefetches, capability
from demonet.runtime.bus import Inbox, reply
from .base import StageRunner

log = logging.getLogger("demonet.stage")


class _Mark(msgspec.Struct, tag="frame"):
    """Of a frame, only whether it ends its stream (the rest, its pixels included, is skipped unread)."""

    eos: bool = False


_marks = msgspec.msgpack.Decoder(_Mark)


def end_of_stream(item: tuple) -> bool:
    """Whether an inbox item (``(key, payload, source)``) is a frame that ends its stream (``Frame.eos``): the
    ring never drops one. Told by the frame's own mark, read without decoding its pixels; anything that is no
    frame is not one."""
    try:
        return _marks.decode(item[1]).eos
    except (msgspec.DecodeError, msgspec.ValidationError):
        return False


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

    def key(self, name: str) -> str:
        return self.bus.keys.frames("*") if name == "frames" else super().key(name)

    def subscribe(self, name: str, key: str) -> None:
        """Frames into a ring of ``RING`` that never drops an end-of-demonstration mark, with the session that
        sent each (the stream's owner)."""
        self.bus.subscribe(key, self.inbox, with_source=True)

    def setup(self) -> None:
        self.inbox = Inbox(ring=self.RING, precious=end_of_stream)
        super().setup()

    def wire(self) -> None:
        self.pub = self.pubs["observations"]
        self.kept: collections.deque = collections.deque(maxlen=self.KEEP)
        self.playing: dict[str, dict[str, Any]] = {}  # camera -> the stream it plays
        self.names: dict[str, int] = {}  # demonstration name -> how many streams of it were played
        self.ended: collections.OrderedDict[str, str] = collections.OrderedDict()  # stream id -> its name
        self._ack_name = ""
        self.prefetcher = capability(self.obj, Prefetches)  # None: a vision that begins nothing ahead
        self.prefetched = 0  # frames handed to prefetch
        self._decoded: tuple[bytes, m.Frame] | None = None  # the next frame, decoded by _prefetch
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
                                      "owner": source, "began": (now, frame.stamp)}
        self._ended(frame, name)
        return name

    def _ended(self, frame: m.Frame, name: str) -> None:
        if frame.eos and frame.stream:
            self.ended[frame.stream] = name
            while len(self.ended) > self.KEEP:
                self.ended.popitem(last=False)

    FAST = 1.5  # a stream whose stamps run this much faster than the clock is played, not filmed live

    def _played_fast(self, frame: m.Frame) -> bool:
        """Is ``frame``'s stream played faster than it was filmed (a file or a recording, as fast as the vision
        goes)? A live camera's frames come as they are taken: prefetching them would gain nothing (the vision
        keeps up, or every core is busy already: sixteen cells of live vision on two cores answered 93-96 % of
        their frames with it, 95-98 % without)."""
        cur = self.playing.get(frame.camera)
        if cur is None:
            return False
        t0, s0 = cur["began"]
        return frame.stamp - s0 > self.FAST * (time.monotonic() - t0)

    def _prefetch(self) -> None:
        """Hand a vision that prefetches (:class:`~demonet.contract.interfaces.Prefetches`) the frame waiting next
        in the ring, decoded once (``handle`` takes it as decoded here). A live camera's frames, which come one
        at a time, are seldom waiting: only a file or a recording played faster than the vision runs."""
        nxt = self.inbox.peek()
        if nxt is None or not isinstance(nxt, tuple) or len(nxt) < 2:
            return
        try:
            frame = m.decode(m.Frame, nxt[1])
        except m.MalformedMessage:
            return  # (dropped as malformed on its turn)
        self._decoded = (nxt[1], frame)
        if frame.eos:
            return
        try:
            self.prefetcher.prefetch(frame)
            self.prefetched += 1
        except Exception as exc:  # a hint that failed: prefetching stops, and every frame is processed as ever
            log.warning("vision: prefetch failed (%s: %s); frames are processed without it", type(exc).__name__, exc)
            self.prefetcher = None

    def handle(self, key: str, payload: bytes, source: str = "") -> None:
        decoded, self._decoded = self._decoded, None
        frame = decoded[1] if decoded is not None and decoded[0] is payload else m.decode(m.Frame, payload)
        name = self._stream(frame, source)
        if name is None:
            return
        if name == "":  # acknowledged again, so that a source sending it again is not held up
            self.pub.put(m.Observations(camera=frame.camera, seq=frame.seq, stamp=frame.stamp, objects=[],
                                        demo=self._ack_name, stream=frame.stream))
            return
        frame.demo = name
        if self.prefetcher is not None and self._played_fast(frame):
            self._prefetch()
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
        if frame.eos:
            log.debug("vision: %s ended at frame %d; %d frame(s) prefetched so far", frame.demo, frame.seq,
                      self.prefetched)
