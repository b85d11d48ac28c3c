"""A small typed bus over eclipse-zenoh 1.x: config, cell keys, publish/subscribe/query, liveliness.

Rules this module enforces (measured with zenoh 1.10.2, see docs/architecture.md):

* Everything but live frames is published RELIABLE with BLOCK congestion control: the
  default DROP loses messages silently after ~1 ms of congestion.
* zenoh callbacks never block and never call zenoh: a subscription's callback only
  appends the raw sample to a Python queue; the stage's own thread decodes it.
  A FIFO inbox is lossless (recordings, motion events); a ring inbox keeps the
  latest N (a live camera).
* Multicast scouting is off unless asked for, so nothing leaves the host unasked.
* A :class:`Bus` is a context manager; closing it undeclares everything and closes
  the session (a session left open can hang the interpreter at exit).
"""

from __future__ import annotations

import collections
import logging
import queue
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import zenoh

from . import messages as m

log = logging.getLogger("demonet.bus")

DEFAULT_ROUTER = "tcp/127.0.0.1:7447"
_log_started = False


@dataclass
class BusConfig:
    """Where a session connects. ``config_file`` is a zenoh JSON5 file; flags override it."""

    mode: str | None = None  # peer, client or router; None: the config file's, else peer
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    config_file: str | None = None
    multicast: bool = False
    local: bool = False  # no listening socket at all: the session serves its own process only
    # zenoh's shared memory between local processes: off unless asked for (or set in a config file). A receiver
    # maps each sender's pool and keeps it mapped after the sender exits: the vision grew 17 MB with every
    # `demonet replay` (benchmarks/soak.py: 1047 MB after 50 demonstrations, 84 MB without; as fast)
    shared_memory: bool = False

    def to_zenoh(self) -> zenoh.Config:
        if self.config_file:
            path = Path(self.config_file)
            if not path.is_file():
                raise ValueError(f"zenoh config file {path} does not exist")
            conf = zenoh.Config.from_json5(path.read_text())
        else:
            conf = zenoh.Config()
        if self.mode or not self.config_file:
            conf.insert_json5("mode", _json(self.mode or "peer"))
        if not self.config_file or self.multicast:
            conf.insert_json5("scouting/multicast/enabled", "true" if self.multicast else "false")
        if not self.config_file or self.shared_memory:
            conf.insert_json5("transport/shared_memory/enabled", "true" if self.shared_memory else "false")
        if self.connect:
            conf.insert_json5("connect/endpoints", _json_list(self.connect))
        if self.listen:
            conf.insert_json5("listen/endpoints", _json_list(self.listen))
        elif self.local:  # a peer otherwise listens on every interface, on a random port
            conf.insert_json5("listen/endpoints", "[]")
        return conf


def _json(s: str) -> str:
    import json

    return json.dumps(s)


def _json_list(items: Iterable[str]) -> str:
    import json

    return json.dumps(list(items))


class Keys:
    """The key-space of one cell (docs/architecture.md): ``demonet/<cell>/...``."""

    def __init__(self, cell: str = "default"):
        if not cell or any(c in cell for c in "/*$?#"):
            raise ValueError(f"cell name {cell!r} must be a non-empty key chunk without / * $ ? #")
        self.cell = cell
        self.prefix = f"demonet/{cell}"

    def frames(self, camera: str = "*") -> str:
        return f"{self.prefix}/frames/{camera}"

    @property
    def observations(self) -> str:
        return f"{self.prefix}/observations"

    def launch(self, host: str = "*") -> str:
        return f"{self.prefix}/launch/{host}"

    @property
    def observation_log(self) -> str:
        return f"{self.prefix}/observations/log"

    @property
    def motions(self) -> str:
        return f"{self.prefix}/motions"

    @property
    def motion_log(self) -> str:
        return f"{self.prefix}/motions/log"

    @property
    def net(self) -> str:
        return f"{self.prefix}/net"

    @property
    def plan(self) -> str:
        return f"{self.prefix}/plan"

    @property
    def execute(self) -> str:
        return f"{self.prefix}/robot/execute"

    @property
    def plans(self) -> str:
        return f"{self.prefix}/plans"

    @property
    def steps(self) -> str:
        return f"{self.prefix}/robot/steps"

    def hw(self, what: str = "**") -> str:
        return f"{self.prefix}/robot/hw/{what}"

    def alive(self, stage: str = "**") -> str:
        return f"{self.prefix}/alive/{stage}"

    @property
    def all(self) -> str:
        return f"{self.prefix}/**"


INBOX_LIMIT = 10_000


class Inbox:
    """What a subscription or queryable delivers, queued for the stage's own thread.

    Bounded, so that a flood cannot grow a stage without end: a ``ring`` (live frames) keeps the newest
    ``ring`` items, dropping the oldest that is not ``precious`` (an end-of-stream mark is); any other inbox
    holds at most ``limit`` items and drops what arrives beyond that (counted in :attr:`overflowed`, logged;
    a dropped query gets no answer, and its querier times out). A stage that keeps up never comes near
    the limit: sources are credit-based (8 frames in flight), and the learner catches up on missed motions
    from the motion stage's log."""

    def __init__(self, ring: int | None = None, precious: Callable[[Any], bool] | None = None,
                 limit: int = INBOX_LIMIT):
        """``ring``: keep at most that many items, dropping the oldest, except ``precious`` ones."""
        self._ring = ring
        self._precious = precious
        self.limit = limit
        self.overflowed = 0
        if ring:
            self._dq: collections.deque = collections.deque()
            self._cv = threading.Condition()
        else:
            self._q: queue.SimpleQueue = queue.SimpleQueue()
        self.received = 0

    def put(self, item: Any) -> None:  # called from zenoh's thread: never blocks
        self.received += 1
        if self._ring:
            with self._cv:
                self._dq.append(item)
                if len(self._dq) > self._ring:
                    self._drop_oldest()
                self._cv.notify()
        elif self._q.qsize() >= self.limit:
            self.overflowed += 1
            if self.overflowed == 1 or self.overflowed % 1000 == 0:
                log.warning("an inbox is full (%d items): %d dropped so far", self.limit, self.overflowed)
        else:
            self._q.put_nowait(item)

    def _drop_oldest(self) -> None:
        for i, old in enumerate(self._dq):
            if self._precious is None or not self._precious(old):
                del self._dq[i]
                return

    def get(self, timeout: float | None = None) -> Any | None:
        if self._ring:
            with self._cv:
                if not self._dq and not self._cv.wait_for(lambda: bool(self._dq), timeout):
                    return None
                return self._dq.popleft()
        try:
            return self._q.get(timeout=timeout)
        except queue.Empty:
            return None

    def __len__(self) -> int:
        return len(self._dq) if self._ring else self._q.qsize()


_encodings: dict[Any, zenoh.Encoding] = {}


def encoding(msg_or_kind: Any) -> zenoh.Encoding:
    """The zenoh encoding of a message (see :func:`demonet.messages.encoding_of`), made once per type."""
    cls = msg_or_kind if isinstance(msg_or_kind, type) else type(msg_or_kind)
    enc = _encodings.get(cls)
    if enc is None:
        enc = _encodings[cls] = zenoh.Encoding(m.encoding_of(cls))
    return enc


class Publisher:
    """A typed publisher: ``put(msg)`` encodes and sends, with the message's zenoh encoding."""

    def __init__(self, pub: zenoh.Publisher):
        self._pub = pub

    def put(self, msg: m.Msg) -> None:
        self._pub.put(m.encode(msg), encoding=encoding(msg))

    def wait_matched(self, timeout: float) -> bool:
        """Wait until some subscriber matches this publisher (a sample put before this session knows of
        one goes nowhere); False after ``timeout`` s."""
        if self._pub.matching_status.matching:
            return True
        done = threading.Event()
        listener = self._pub.declare_matching_listener(lambda status: status.matching and done.set())
        try:
            return self._pub.matching_status.matching or done.wait(timeout)
        finally:
            listener.undeclare()

    def put_bytes(self, payload: bytes, encoding: str | None = None) -> None:
        """An already encoded message (a replay); ``encoding``: the one it was recorded with, if known."""
        if encoding:
            self._pub.put(payload, encoding=zenoh.Encoding(encoding))
        else:
            self._pub.put(payload)


class Bus:
    """One zenoh session bound to a cell. Use as a context manager."""

    def __init__(self, config: BusConfig | None = None, cell: str = "default"):
        global _log_started
        if not _log_started:
            zenoh.init_log_from_env_or("error")
            _log_started = True
        self.config = config or BusConfig()
        self.keys = Keys(cell)
        try:
            self.session = zenoh.open(self.config.to_zenoh())
        except zenoh.ZError as exc:
            raise ConnectionError(f"cannot open a zenoh session ({self.config}): {exc}") from None
        self._resources: list[Any] = []
        self._lock = threading.Lock()
        self._closed = False

    # -------------------------------------------------------------- lifecycle
    def __enter__(self) -> "Bus":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            resources, self._resources = self._resources, []
        for r in reversed(resources):
            try:
                r.undeclare()
            except Exception:  # already gone with its session
                pass
        try:
            self.session.close()
        except Exception as exc:  # pragma: no cover - closing twice etc.
            log.debug("session close: %s", exc)

    def _keep(self, r: Any) -> Any:
        with self._lock:
            self._resources.append(r)
        return r

    def release(self, r: Any) -> None:
        """Undeclare one subscriber, queryable or token this bus declared (else it lives until :meth:`close`)."""
        with self._lock:
            if r not in self._resources:
                return
            self._resources.remove(r)
        r.undeclare()

    # --------------------------------------------------------------- traffic
    def publisher(self, key: str, *, frames: bool = False, marks: bool = False) -> Publisher:
        """Live frames: DROP (latest matters). Everything else: RELIABLE + BLOCK. ``marks``: the
        end-of-demonstration marks of a live stream, BLOCK at the frames' priority, so that they are never
        dropped and never overtake the frames before them."""
        congestion = zenoh.CongestionControl.DROP if frames and not marks else zenoh.CongestionControl.BLOCK
        priority = zenoh.Priority.DATA if frames or marks else zenoh.Priority.DATA_HIGH
        pub = self.session.declare_publisher(key, congestion_control=congestion,
                                             reliability=zenoh.Reliability.RELIABLE, priority=priority)
        return Publisher(self._keep(pub))

    def subscribe(self, key: str, inbox: Inbox | None = None) -> Inbox:
        """Queue every sample on ``key`` as ``(key, bytes)`` into an inbox."""
        inbox = Inbox() if inbox is None else inbox

        def on_sample(sample: zenoh.Sample) -> None:
            inbox.put((str(sample.key_expr), sample.payload.to_bytes()))

        self._keep(self.session.declare_subscriber(key, on_sample))
        return inbox

    def on_sample(self, key: str, callback: Any) -> None:
        """Call ``callback(sample)`` from zenoh's thread for every sample on ``key``. It must not block
        or call zenoh (count, stamp, enqueue, notify); use :meth:`subscribe` for anything more."""
        self._keep(self.session.declare_subscriber(key, callback))

    def queryable(self, key: str, inbox: Inbox | None = None) -> Inbox:
        """Queue every query on ``key``; the stage thread answers it with :func:`reply`."""
        inbox = Inbox() if inbox is None else inbox
        self._keep(self.session.declare_queryable(key, inbox.put))
        return inbox

    def query(self, key: str, msg: m.Msg | None, reply_kind: object, timeout: float = 10.0) -> list[Any]:
        """Send a query and decode every ok reply as ``reply_kind`` (malformed replies are skipped)."""
        out, errors = self.query_replies(key, msg, reply_kind, timeout)
        for text in errors:
            log.warning("query %s: error reply %s", key, text)
        return out

    def query_replies(self, key: str, msg: m.Msg | None, reply_kind: object,
                      timeout: float = 10.0) -> tuple[list[Any], list[str]]:
        """Send a query: (every ok reply decoded as ``reply_kind``, the text of every error reply — a
        malformed ok reply is one too; zenoh's own "Timeout" is not: it is no answer)."""
        payload = m.encode(msg) if msg is not None else None
        out, errors = [], []
        extra = {"encoding": encoding(msg)} if msg is not None else {}
        for reply in self.session.get(key, payload=payload, timeout=timeout, **extra):
            if reply.ok is None:
                text = _err_text(reply)
                if text != "Timeout":
                    errors.append(text)
                continue
            try:
                out.append(m.decode(reply_kind, reply.ok.payload.to_bytes()))
            except m.MalformedMessage as exc:
                errors.append(str(exc))
        return out, errors

    def wait_connected(self, timeout: float = 3.0) -> bool:
        """Wait until the session reaches a router or a peer (only when it was told to connect)."""
        if not self.config.connect:
            return True
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            info = self.session.info
            if list(info.routers_zid()) or list(info.peers_zid()):
                return True
            time.sleep(0.02)
        return False

    # ------------------------------------------------------------ liveliness
    def token(self, stage: str) -> None:
        self._keep(self.session.liveliness().declare_token(self.keys.alive(stage)))

    def on_liveliness(self, key: str, callback: Any) -> Any:
        """Call ``callback(sample)`` from zenoh's thread for every liveliness token on ``key`` now (history)
        and as they come (``SampleKind.PUT``) and go (``DELETE``); the same rules as :meth:`on_sample`.
        Returns the subscriber (for :meth:`release`)."""
        return self._keep(self.session.liveliness().declare_subscriber(key, callback, history=True))

    def alive(self, timeout: float = 1.0) -> list[str]:
        """Stages alive in this cell, from liveliness tokens."""
        prefix = self.keys.alive("")
        names = []
        for reply in self.session.liveliness().get(self.keys.alive("**"), timeout=timeout):
            if reply.ok is not None:
                names.append(str(reply.ok.key_expr)[len(prefix):])
        return sorted(set(names))

    def wait_alive(self, stages: Iterable[str], timeout: float = 10.0) -> bool:
        """Wait until every stage of ``stages`` (``name*``: one whose name begins so) holds its liveliness
        token in this cell: the tokens there now and as they come, from a liveliness subscriber."""
        want = set(stages)
        prefix = self.keys.alive("")
        holders: collections.Counter[str] = collections.Counter()  # a stage restarted holds its name twice
        have = holders.keys()  # until the old session's token goes
        changed = threading.Condition()

        def on_token(sample: Any) -> None:
            name = str(sample.key_expr)[len(prefix):]
            with changed:
                holders[name] += 1 if sample.kind == zenoh.SampleKind.PUT else -1
                if holders[name] <= 0:
                    del holders[name]
                changed.notify_all()

        def met() -> bool:
            return all(w in have or (w.endswith("*") and any(h.startswith(w[:-1]) for h in have)) for w in want)

        sub = self.on_liveliness(self.keys.alive("**"), on_token)
        try:
            with changed:
                return changed.wait_for(met, timeout=timeout)
        finally:
            self.release(sub)


def reply(query: zenoh.Query, msg: m.Msg) -> None:
    query.reply(query.key_expr, m.encode(msg), encoding=encoding(msg))
    query.drop()


def reply_error(query: zenoh.Query, text: str) -> None:
    """A zenoh error reply: one line of plain text (``text/plain``)."""
    try:
        query.reply_err(text.encode(), encoding=zenoh.Encoding.TEXT_PLAIN)
        query.drop()
    except Exception:  # the querier may be gone
        pass


def _err_text(reply: Any) -> str:
    try:
        return reply.err.payload.to_string()
    except Exception:
        return str(reply.err)

