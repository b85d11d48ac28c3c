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
import functools
import logging
import os
import queue
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import zenoh

from demonet.contract import messages as m
from demonet.contract.keyspace import KEYSPACE, Key, KeySpace, _shown, check_name  # a name's rules: the contract's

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
    # plain TCP/UDP (no TLS) to or from anywhere but this host: refused unless asked for (``--insecure``, or
    # DEMONET_INSECURE=1 in the environment); a stage that uses it says so in `demonet status`
    insecure: bool = field(default_factory=lambda: os.environ.get("DEMONET_INSECURE", "") not in ("", "0"))

    def plain_off_host(self, conf: zenoh.Config | None = None) -> list[str]:
        """The endpoints of this config that are plain (no TLS) and reach beyond this host."""
        import json as _json_mod

        eps = list(self.connect) + list(self.listen)
        if conf is not None:
            try:
                mode = _json_mod.loads(conf.get_json("mode")) or "peer"
            except Exception:
                mode = self.mode or "peer"
            for key in ("connect/endpoints", "listen/endpoints"):
                try:
                    got = _json_mod.loads(conf.get_json(key))
                except Exception:  # absent
                    got = []
                if isinstance(got, dict):  # zenoh's default: a list per mode ({router: [...], peer: [...]})
                    got = got.get(mode) or []
                eps += [e for e in got if isinstance(e, str)] if isinstance(got, list) else []
        return sorted({e for e in eps if _plain(e) and not _loopback(e)})

    def to_zenoh(self) -> zenoh.Config:
        conf = self._to_zenoh()
        off = self.plain_off_host(conf)
        if off and not self.insecure:
            raise ValueError(f"plain (unencrypted, unauthenticated) endpoint {off[0]} reaches beyond this host: use "
                             f"TLS (deploy/tls/host-tls.json5), or pass --insecure to accept it (shown in `demonet "
                             f"status`)")
        return conf

    def _to_zenoh(self) -> zenoh.Config:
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
        elif not self.config_file and (self.mode or "peer") == "peer" and not self.insecure:
            conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')  # plain TCP: on this host only
        return conf


PLAIN = ("tcp", "udp", "ws")  # zenoh link protocols without TLS (tls/ and quic/ have it; unixsock is this host's)


def _plain(endpoint: str) -> bool:
    return endpoint.split("/", 1)[0].lower() in PLAIN


def _loopback(endpoint: str) -> bool:
    """Whether an endpoint's address is this host's loopback (127.0.0.0/8, ::1, localhost)."""
    import ipaddress

    addr = endpoint.split("/", 1)[-1].split("#", 1)[0].split("?", 1)[0]
    host = addr.rsplit(":", 1)[0] if addr.count(":") == 1 or addr.startswith("[") else addr
    host = host.strip("[]")
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _json(s: str) -> str:
    import json

    return json.dumps(s)


def _json_list(items: Iterable[str]) -> str:
    import json

    return json.dumps(list(items))


KEY_MAX = 1024  # a whole key expression


def check_key(key: str, *, wildcards: bool = False, what: str = "key") -> str:
    """A key expression a put may go to (``wildcards=False``: no ``*``, ``$*``, ``?``, ``#``) or one a subscriber
    or a query names: no empty level, no leading or trailing ``/``, at most KEY_MAX characters, printable."""
    if not isinstance(key, str) or not key or len(key) > KEY_MAX:
        raise ValueError(f"{what} {_shown(key)} must be 1 to {KEY_MAX} characters")
    if any(not c.isprintable() or c.isspace() for c in key) or any(c in key for c in "?#"):
        raise ValueError(f"{what} {_shown(key)} has a character a key may not have")
    levels = key.split("/")
    if any(not lv for lv in levels):
        raise ValueError(f"{what} {_shown(key)} has an empty level (a leading, trailing or double /)")
    if not wildcards and ("*" in key or "$" in key):
        raise ValueError(f"{what} {_shown(key)} has a wildcard; a message goes to one exact key")
    return key


class Keys:
    """The key-space of one cell, ``demonet/<cell>/...``, from its one declaration
    (:data:`demonet.contract.keyspace.KEYSPACE`, or ``space``): each declared key is an attribute named as the
    key is, a string for a key without parameters (``keys.observations``, ``keys.net``), a function of them for
    one with (``keys.frames("front")``, ``keys.launch("robot")``, ``keys.alive("vision")``, ``keys.lease("robot")``;
    a parameter not given is the wildcard that reads every instance: ``keys.frames()`` is ``.../frames/*``).
    Every name in a key (cell, camera, host, stage) is :func:`check_name`'s."""

    def __init__(self, cell: str = "default", space: KeySpace = KEYSPACE):
        check_name(cell, "cell name")
        self.cell = cell
        self.prefix = f"demonet/{cell}"
        self.space = space
        for key in space.keys:
            if key.params:
                setattr(self, key.name, functools.partial(self._key, key))
            else:
                setattr(self, key.name, f"{self.prefix}/{key.pattern}")

    def _key(self, key: Key, *args: str, **values: str) -> str:
        return f"{self.prefix}/{key.below(*args, **values)}"

    def hw(self, what: str = "**") -> str:
        """A key of the hardware bridge's, ``robot/hw/<what>`` (``hw("trajectory")`` is ``keys.hw_trajectory``)."""
        return f"{self.prefix}/robot/hw/{what if what == '**' else check_name(what)}"

    def find(self, key_expr: str) -> tuple[Key, dict[str, str]] | None:
        """The declared key a full key of this cell is an instance of, and its parameters (None: no such key)."""
        head = self.prefix + "/"
        return self.space.find(key_expr[len(head):]) if key_expr.startswith(head) else None

    def param(self, key_expr: str, key: str, param: str) -> str:
        """Parameter ``param`` of a full key that is an instance of the declared key ``key`` ("" if it is not)."""
        got = self.find(key_expr)
        return got[1].get(param, "") if got is not None and got[0].name == key else ""

    def alive_name(self, key_expr: str) -> str:
        """The liveliness name of a token on this cell's ``alive/<stage>`` ("" for any other key)."""
        return self.param(key_expr, "alive", "stage")

    @property
    def all(self) -> str:
        return f"{self.prefix}/**"


class LeaseHeld(RuntimeError):
    """The cell's lease of a role is another session's (one robot, one learner per cell)."""


FDS_NEEDED = 48  # descriptors a session needs free (its runtime's threads, sockets and pipes), with room


def _check_descriptors() -> None:
    """Refuse, in one line, to open a session that would run out of file descriptors (zenoh panics then)."""
    import os
    import resource

    soft, _hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft == resource.RLIM_INFINITY:
        return
    try:
        used = len(os.listdir("/proc/self/fd"))
    except OSError:
        return
    if soft - used < FDS_NEEDED:
        raise OSError(f"too few file descriptors to open a zenoh session: {used} of the limit {soft} in use, "
                      f"{FDS_NEEDED} more needed (raise it: ulimit -n 1024)")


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

    def peek(self) -> Any | None:
        """A ring's oldest item, left in it (None when it is empty, or for an inbox that is no ring)."""
        if not self._ring:
            return None
        with self._cv:
            return self._dq[0] if self._dq else None

    def __len__(self) -> int:
        return len(self._dq) if self._ring else self._q.qsize()


_encodings: dict[Any, zenoh.Encoding] = {}


def encoding(msg_or_kind: Any) -> zenoh.Encoding:
    """The zenoh encoding of a message (see :func:`demonet.contract.messages.encoding_of`), made once per type."""
    cls = msg_or_kind if isinstance(msg_or_kind, type) else type(msg_or_kind)
    enc = _encodings.get(cls)
    if enc is None:
        enc = _encodings[cls] = zenoh.Encoding(m.encoding_of(cls))
    return enc


class Publisher:
    """A typed publisher: ``put(msg)`` encodes and sends, with the message's zenoh encoding."""

    def __init__(self, pub: zenoh.Publisher):
        self._pub = pub
        self._id = pub.id  # every sample says which session (and publisher) sent it: sample.source_info
        self._sn = 0

    def _source(self) -> Any:
        self._sn += 1
        return zenoh.SourceInfo(self._id, self._sn)

    def put(self, msg: m.Msg) -> None:
        self._pub.put(m.encode(msg), encoding=encoding(msg), source_info=self._source())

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
            self._pub.put(payload, encoding=zenoh.Encoding(encoding), source_info=self._source())
        else:
            self._pub.put(payload, source_info=self._source())


class LeaseWatch:
    """A role's lease in the cell as its tokens come and go (a liveliness subscriber with history: the tokens there
    when it is declared, then each PUT and DELETE) — what holds the lease now, without a liveliness query
    that a loaded machine can leave unanswered."""

    def __init__(self, bus: "Bus", role: str):
        self.bus, self.role = bus, role
        self.sub: Any = None  # the subscriber (:meth:`Bus.release` it when done)
        self.present: set[tuple[int, str]] = set()
        self.changed = threading.Condition()

    def __call__(self, sample: zenoh.Sample) -> None:  # from zenoh's thread
        since, _, zid = self.bus.keys.param(str(sample.key_expr), "lease", "holder").partition("-")
        if not (since.isdigit() and zid):
            return
        with self.changed:
            if sample.kind == zenoh.SampleKind.PUT:
                self.present.add((int(since), zid))
            else:
                self.present.discard((int(since), zid))
            self.changed.notify_all()

    def holder(self, timeout: float = 0.0) -> str:
        """The zid of the earliest holder ("" when none is seen within ``timeout`` s)."""
        with self.changed:
            self.changed.wait_for(lambda: bool(self.present), timeout=timeout)
            return min(self.present)[1] if self.present else ""


class Bus:
    """One zenoh session bound to a cell. Use as a context manager."""

    def __init__(self, config: BusConfig | None = None, cell: str = "default", space: KeySpace = KEYSPACE):
        """``space``: the key-space its :attr:`keys` come from (the declared one; a test's own with one key more)."""
        global _log_started
        if not _log_started:
            zenoh.init_log_from_env_or("error")
            _log_started = True
        self.config = config or BusConfig()
        self.keys = Keys(cell, space)
        _check_descriptors()
        conf = self.config.to_zenoh()
        self.insecure_endpoints = self.config.plain_off_host(conf)  # accepted with --insecure: `status` shows them
        try:
            self.session = zenoh.open(conf)
        except zenoh.ZError as exc:
            raise ConnectionError(f"cannot open a zenoh session ({self.config}): {exc}") from None
        except BaseException as exc:  # zenoh's Rust panics (pyo3's PanicException is no Exception): one line
            if type(exc).__name__ != "PanicException":
                raise
            raise ConnectionError(f"cannot open a zenoh session ({self.config}): zenoh failed: "
                                  f"{str(exc).splitlines()[0] if str(exc) else 'panic'}") from None
        self._resources: list[Any] = []
        self._lock = threading.Lock()
        self._closed = False
        self.refused_replies = 0
        self.refused_from: set[str] = set()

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
        check_key(key)
        pub = self.session.declare_publisher(key, congestion_control=congestion,
                                             reliability=zenoh.Reliability.RELIABLE, priority=priority)
        return Publisher(self._keep(pub))

    def subscribe(self, key: str, inbox: Inbox | None = None, *, with_source: bool = False) -> Inbox:
        """Queue every sample on ``key`` as ``(key, bytes)`` into an inbox (``with_source``: ``(key, bytes,
        source)``, the zenoh id of the session that sent it, "" when the sample does not say)."""
        inbox = Inbox() if inbox is None else inbox

        def on_sample(sample: zenoh.Sample) -> None:
            if with_source:
                inbox.put((str(sample.key_expr), sample.payload.to_bytes(), source_of(sample)))
            else:
                inbox.put((str(sample.key_expr), sample.payload.to_bytes()))

        self._keep(self.session.declare_subscriber(check_key(key, wildcards=True), on_sample))
        return inbox

    def on_sample(self, key: str, callback: Any) -> None:
        """Call ``callback(sample)`` from zenoh's thread for every sample on ``key``. It must not block
        or call zenoh (count, stamp, enqueue, notify); use :meth:`subscribe` for anything more."""
        self._keep(self.session.declare_subscriber(check_key(key, wildcards=True), callback))

    def queryable(self, key: str, inbox: Inbox | None = None) -> Inbox:
        """Queue every query on ``key``; the stage thread answers it with :func:`reply`."""
        inbox = Inbox() if inbox is None else inbox
        self._keep(self.session.declare_queryable(check_key(key, wildcards=True), inbox.put))
        return inbox

    def wait_queryable(self, key: str, timeout: float) -> bool:
        """Wait until this session knows of a queryable on ``key`` (a query sent before the declaration has
        reached it gets no answer at all); False after ``timeout`` s."""
        querier = self.session.declare_querier(check_key(key, wildcards=True))
        try:
            if querier.matching_status.matching:
                return True
            done = threading.Event()
            listener = querier.declare_matching_listener(lambda status: status.matching and done.set())
            try:
                return querier.matching_status.matching or done.wait(timeout)
            finally:
                listener.undeclare()
        finally:
            querier.undeclare()

    def query(self, key: str, msg: m.Msg | None, reply_kind: object, timeout: float = 10.0,
              accept: Callable[[str], bool] | None = None) -> list[Any]:
        """Send a query and decode every ok reply as ``reply_kind`` (malformed replies are skipped; ``accept``:
        as :meth:`query_replies`)."""
        out, errors = self.query_replies(key, msg, reply_kind, timeout, accept)
        for text in errors:
            log.warning("query %s: error reply %s", key, text)
        return out

    def query_replies(self, key: str, msg: m.Msg | None, reply_kind: object, timeout: float = 10.0,
                      accept: Callable[[str], bool] | None = None) -> tuple[list[Any], list[str]]:
        """Send a query: (every ok reply decoded as ``reply_kind``, the text of every error reply — a
        malformed ok reply is one too; zenoh's own "Timeout" is not: it is no answer). ``accept(zid)``: only
        replies from sessions it accepts count; the others are dropped, counted in ``refused_replies`` and
        their repliers kept in ``refused_from``."""
        payload = m.encode(msg) if msg is not None else None
        out, errors = [], []
        extra = {"encoding": encoding(msg)} if msg is not None else {}
        for reply in self.session.get(check_key(key, wildcards=True), payload=payload, timeout=timeout, **extra):
            if accept is not None and not accept(replier_of(reply)):
                self.refused_replies += 1
                self.refused_from.add(replier_of(reply))
                log.warning("refused a reply on %s from session %s: not the one that may answer", key,
                            replier_of(reply)[:12] or "(unnamed)")
                continue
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
    def insecure_token(self, name: str) -> None:
        """Say on the cell that ``name`` runs over plain TCP beyond its host (``--insecure``): ``insecure/<name>``."""
        if self.insecure_endpoints:
            self._keep(self.session.liveliness().declare_token(self.keys.insecure(name)))

    def insecure(self, timeout: float = 1.0) -> list[str]:
        """The stages of this cell that said they run over plain TCP beyond their host."""
        out = []
        for rep in self.session.liveliness().get(self.keys.insecure("*"), timeout=timeout):
            if rep.ok is not None:
                out.append(self.keys.param(str(rep.ok.key_expr), "insecure", "stage"))
        return sorted(set(out) - {""})

    def token(self, stage: str) -> None:
        self._keep(self.session.liveliness().declare_token(self.keys.alive(stage)))

    @property
    def zid(self) -> str:
        """This session's zenoh id (what :func:`source_of` and :func:`replier_of` give for what it sends)."""
        return str(self.session.info.zid())

    def lease_holders(self, role: str, timeout: float = 1.0) -> list[tuple[int, str]]:
        """Who holds ``role``'s lease in this cell: (since, zid) of each token, the first the holder."""
        out = []
        for rep in self.session.liveliness().get(self.keys.lease(role), timeout=timeout):
            if rep.ok is None:
                continue
            since, _, zid = self.keys.param(str(rep.ok.key_expr), "lease", "holder").partition("-")
            if since.isdigit() and zid:
                out.append((int(since), zid))
        return sorted(set(out))

    def lease_holder(self, role: str, timeout: float = 1.0) -> str:
        """The zid of the session that holds ``role``'s lease ("" when none does)."""
        holders = self.lease_holders(role, timeout)
        return holders[0][1] if holders else ""

    def watch_lease(self, role: str) -> LeaseWatch:
        """Follow who holds ``role``'s lease in this cell (:class:`LeaseWatch`: ``holder(timeout)``), from a
        liveliness subscriber kept until :meth:`release` (of ``.sub``) or :meth:`close`."""
        watch = LeaseWatch(self, role)
        watch.sub = self.on_liveliness(self.keys.lease(role), watch)
        return watch

    def lease(self, role: str, wait: float = 3.0, on_lost: Callable[[str], None] | None = None) -> None:
        """Hold the cell's lease of ``role``: one session per cell (a liveliness token ``lease/<role>/<since>-<zid>``,
        which goes with the session). Of two holders the earlier keeps it; a later one waits up to ``wait`` s for
        the earlier to go (a restarted stage whose predecessor's token the router has not dropped yet) and then
        raises :class:`LeaseHeld`, naming the holder. The lease is watched for as long as the session holds it:
        an earlier holder seen later (two started at once, each before the other's token reached it; two halves
        of a cell joined again) takes it, and ``on_lost(why)`` is called once (from zenoh's thread, or from this
        call when the earlier one came while it was taking the lease; None: an error logged only); the token
        stays until the session closes, so a client keeps taking the earlier one. Without TLS and the ACL anyone
        on the cell can so stop a stage, by declaring an earlier lease (docs/deploy.md)."""
        since = time.time_ns()
        mine = (since, self.zid)
        token = self.session.liveliness().declare_token(self.keys.lease(role, f"{since}-{self.zid}"))
        gone = threading.Condition()
        lock = threading.Lock()
        state = {"held": False, "lost": False}
        present: set[tuple[int, str]] = set()  # earlier holders that came (PUT) and have not gone (DELETE)

        def holder_of(sample: zenoh.Sample) -> tuple[int, str] | None:
            since_s, _, zid = self.keys.param(str(sample.key_expr), "lease", "holder").partition("-")
            return (int(since_s), zid) if since_s.isdigit() and zid else None

        def lost_to(holder: tuple[int, str]) -> None:  # called with ``lock`` not held
            with lock:
                if state["lost"]:
                    return
                state["lost"] = True
            at = time.strftime("%H:%M:%S", time.localtime(holder[0] / 1e9))
            why = (f"lost the cell's {role} lease to session {holder[1][:12]} (its lease is from {at}, earlier "
                   f"than this one's: two {role}s in cell {self.keys.cell}; the earlier one keeps it)")
            log.error("%s", why)
            if on_lost is not None:
                try:
                    on_lost(why)
                except Exception:  # noqa: BLE001 - zenoh's thread must not die of it
                    log.exception("the lease's on_lost raised")

        def on_change(sample: zenoh.Sample) -> None:
            holder = holder_of(sample)
            lose = None
            if holder is not None and holder < mine:
                with lock:
                    if sample.kind == zenoh.SampleKind.PUT:
                        present.add(holder)
                        lose = holder if state["held"] else None
                    else:
                        present.discard(holder)
            if lose is not None:
                lost_to(lose)
            with gone:
                gone.notify_all()

        sub = self.session.liveliness().declare_subscriber(self.keys.lease(role), on_change)
        try:
            deadline = time.monotonic() + wait
            while True:
                earlier = [h for h in self.lease_holders(role) if h < mine]
                if not earlier:
                    break
                left = deadline - time.monotonic()
                if left <= 0:
                    token.undeclare()
                    held = time.strftime("%H:%M:%S", time.localtime(earlier[0][0] / 1e9))
                    raise LeaseHeld(f"cell {self.keys.cell} has a {role} already: session {earlier[0][1][:12]} holds "
                                    f"{self.keys.lease(role)} since {held} (one {role} per cell; stop that one "
                                    f"first, or use another --cell)")
                with gone:
                    gone.wait(timeout=min(left, 0.5))
        except BaseException:
            sub.undeclare()
            raise
        self._keep(token)
        self._keep(sub)
        with lock:
            state["held"] = True
            late = min(present) if present else None  # came while it was taking it, and is still there
        if late is not None:
            lost_to(late)

    def on_liveliness(self, key: str, callback: Any) -> Any:
        """Call ``callback(sample)`` from zenoh's thread for every liveliness token on ``key`` now (history)
        and as they come (``SampleKind.PUT``) and go (``DELETE``); the same rules as :meth:`on_sample`.
        Returns the subscriber (for :meth:`release`)."""
        return self._keep(self.session.liveliness().declare_subscriber(key, callback, history=True))

    def alive(self, timeout: float = 1.0) -> list[str]:
        """Stages alive in this cell, from liveliness tokens. A peer session just opened asks only the
        nodes it has links to, and misses a stage whose link gossip has not opened yet (milliseconds after
        the router's): a stage watches with :meth:`wait_alive`, and a one-shot question (``demonet status``)
        asks as a zenoh client, whose router holds every token."""
        names = []
        for reply in self.session.liveliness().get(self.keys.alive(), timeout=timeout):
            if reply.ok is not None:
                names.append(self.keys.alive_name(str(reply.ok.key_expr)))
        return sorted(set(names) - {""})

    def wait_alive(self, stages: Iterable[str], timeout: float = 10.0) -> bool:
        """Wait until every one of ``stages`` (liveliness names: :func:`demonet.contract.keyspace.alive_name`)
        holds its token in this cell: the tokens there now and as they come, from a liveliness subscriber."""
        want = set(stages)
        holders: collections.Counter[str] = collections.Counter()  # a stage restarted holds its name twice
        have = holders.keys()  # until the old session's token goes
        changed = threading.Condition()

        def on_token(sample: Any) -> None:
            name = self.keys.alive_name(str(sample.key_expr))
            if not name:
                return
            with changed:
                holders[name] += 1 if sample.kind == zenoh.SampleKind.PUT else -1
                if holders[name] <= 0:
                    del holders[name]
                changed.notify_all()

        def met() -> bool:
            return all(w in have for w in want)

        sub = self.on_liveliness(self.keys.alive(), on_token)
        try:
            with changed:
                return changed.wait_for(met, timeout=timeout)
        finally:
            self.release(sub)


def source_of(sample: Any) -> str:
    """The zenoh id of the session that sent a sample ("" when it does not say)."""
    info = getattr(sample, "source_info", None)
    return str(info.source_id.zid) if info is not None and info.source_id is not None else ""


def replier_of(rep: Any) -> str:
    """The zenoh id of the session that sent a reply ("" when unknown)."""
    rid = getattr(rep, "replier_id", None)
    return str(rid.zid) if rid is not None else ""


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

