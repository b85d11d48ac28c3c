"""What every runner shares: the loop over an inbox, the wiring from the stage's declaration, typed options.

A runner binds a stage object to its keys and runs it as a thread. The same runner serves both forms of the
pipeline: ``demonet run STAGE`` runs one runner in its own process; ``demonet learn``/``demo`` run several in
one process, each a thread, over the same zenoh messages. A runner's loop takes one item at a time from its
inbox (fed by zenoh callbacks that never block), decodes it, and hands it to the stage object. A malformed
message is logged, counted and dropped; an exception in the stage object is logged and counted: the runner
keeps going.

Its keys are its stage's declaration's (:class:`demonet.contract.stages.StageSpec`: the keys it subscribes
to, answers, publishes on and asks, the lease it holds): :meth:`StageRunner.setup` declares them all and
:meth:`StageRunner.ask` queries one; a runner only says how a key is filled in (:meth:`StageRunner.key`) or
read (:meth:`StageRunner.subscribe`) when it is not the plain way. Its options are one :class:`Options` struct a runner (the defaults are the struct's fields),
parsed once from the CLI's ``--option K=V`` or a launch file's ``options`` (:meth:`Options.parse`).
"""

from __future__ import annotations

import logging
import threading
import time
from typing import Any, ClassVar, Mapping, TypeVar

import msgspec
import zenoh

from demonet.contract import messages as m
from demonet.runtime.bus import Bus, Inbox, Publisher, reply_error
from ...contract.keyspace import parse_alive
from ...contract.stages import StageSpec
from demonet.contract.interfaces import SPECS
from demonet.runtime.plugins import notify

log = logging.getLogger("demonet.stage")

O = TypeVar("O", bound="Options")

_KINDS = {int: "an integer", float: "a number", str: "a string", bool: "true or false"}


class Options(msgspec.Struct, kw_only=True, frozen=True):
    """A runner's options: one field each, its default the one default there is. Subclasses add fields
    (``Annotated[int, msgspec.Meta(ge=1)]`` for a bound, checked when parsed)."""

    @classmethod
    def parse(cls: type[O], given: Mapping[str, Any] | None) -> O:
        """The options out of ``given`` (``--option K=V`` as :func:`demonet.cli.commands.common.parse_options`
        reads them, or a launch file's ``options``): the keys this runner has; the rest are the stage
        object's (its factory takes the same mapping). A value of the wrong type or out of bounds is a
        one-line :class:`ValueError` naming the option."""
        fields = {f.name: f for f in msgspec.structs.fields(cls)}
        values: dict[str, Any] = {}
        for name, value in (given or {}).items():
            f = fields.get(name)
            if f is None:
                continue
            if f.type is str and isinstance(value, (int, float)) and not isinstance(value, bool):
                value = str(value)  # `--option camera=2`: the command line read the name as a number
            try:
                values[name] = msgspec.convert(value, f.type, strict=False)
            except msgspec.ValidationError as exc:
                kind = f.type if isinstance(f.type, type) else getattr(f.type, "__origin__", None)
                why = str(exc).split(" - at ")[0].replace("`", "")  # "Expected int >= 1", "Expected int, got str"
                if kind in _KINDS:
                    why = why.replace(f"Expected {kind.__name__}", f"expected {_KINDS[kind]}", 1)
                raise ValueError(f"option {name}={value!r}: {why}") from None
        return cls(**values)

    def with_(self: O, **changes: Any) -> O:
        """These options with some fields changed (a runner built in code: ``SourceRunner(..., camera="top")``),
        checked as parsed ones are; an unknown field is a TypeError."""
        if not changes:
            return self
        known = {f.name for f in msgspec.structs.fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise TypeError(f"{type(self).__name__} has no option {unknown[0]!r}"
                            f" (it has {', '.join(sorted(known)) or 'none'})")
        return type(self).parse({**msgspec.structs.asdict(self), **changes})  # checked as a parsed one is


class NoOptions(Options):
    """A runner without options of its own."""


class StageRunner(threading.Thread):
    """Base class: a subclass names its ``stage`` (whose declaration gives its keys), its ``Options``, and
    handles items in :meth:`handle` (a sample) and :meth:`handle_query` (a query)."""

    stage: ClassVar[str] = "stage"
    Options: ClassVar[type[Options]] = NoOptions
    poll = 0.05
    quiet_os_errors = False

    def __init__(self, bus: Bus, obj: Any, *, name: str | None = None, token: bool = True, hooks: Any = None,
                 options: Options | None = None, **changes: Any):
        """``obj``: the stage object (as :meth:`demonet.runtime.plugins.PluginManager.create` builds it); ``hooks``: the
        plugin manager's hook relay (``manager().pm.hook``), for the notification hooks (None: none);
        ``options``: the runner's (:attr:`Options`; its defaults when None), with ``changes`` to some fields."""
        super().__init__(name=f"demonet-{name or self.stage}", daemon=True)
        self.bus = bus
        self.obj = obj
        self.hooks = hooks
        self.options = (options if options is not None else self.Options()).with_(**changes)
        self.alive_name = name or self.stage
        self.inbox = Inbox()
        self.stop_event = threading.Event()
        self.handled = 0
        self.dropped = 0
        self.errors = 0
        self.last_problem = ""
        self._token = token
        self.pubs: dict[str, Publisher] = {}
        self.finished = threading.Event()  # set when the stage ends on its own (``demonet run`` then exits)
        self.error = ""  # why it ended, if it failed (``demonet run``: the one-line error, exit 1)
        self.lease_lost = ""  # why it no longer holds its stage's lease (another holder came first)

    @property
    def spec(self) -> StageSpec | None:
        """The stage's declaration (None for a runner of no declared stage)."""
        return SPECS.get(self.stage)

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
        """The keyword arguments ``demonet run STAGE`` gives this runner beyond the stage object: its options,
        parsed once from ``options`` (a bad value: a one-line ValueError), and what a subclass builds from
        the model folder (:meth:`wiring`)."""
        parsed = cls.Options.parse(options)
        return {"options": parsed, **cls.wiring(impl=impl, model=model, options=parsed, stages=stages)}

    @classmethod
    def wiring(cls, *, impl: str, model: str | None, options: Any, stages: Any) -> dict[str, Any]:
        """The collaborators ``demonet run`` hands a runner (a model folder, a net, a planner object), from its
        implementation's name, the model folder, its parsed options and the plugin manager."""
        return {}

    def notify(self, hook: str, **kwargs: Any) -> None:
        """Call a watcher hook's every implementation (:func:`demonet.runtime.plugins.notify`)."""
        notify(self.hooks, hook, self.alive_name, **kwargs)

    @property
    def on_its_own(self) -> bool:
        """A stage of the cell in its own right, which may have been restarted and missed what came before it:
        it holds a token, and is no thread of ``demonet learn`` (``learn-<stage>``, whose stages start
        together in one process and have nothing to catch up on, least of all from another vision's log)."""
        return self._token and parse_alive(self.alive_name).kind != "learn"

    @property
    def holds_lease(self) -> bool:
        """Whether it takes its stage's lease (declared: ``StageSpec.lease``): a stage of the cell does, a thread
        of a command (no token) does not."""
        return self._token

    def wait_stage(self, stage: str, timeout: float) -> bool:
        """Wait (on its liveliness token, which a stage declares after its queryables) for a runner of
        ``stage`` in the cell (a token ``<stage>`` or ``<stage>-<instance>``: :func:`parse_alive`): a query
        sent before this session has heard of one finds no one and returns at once."""
        seen = threading.Event()

        def on_token(sample: zenoh.Sample) -> None:
            if sample.kind == zenoh.SampleKind.PUT and \
                    parse_alive(self.bus.keys.alive_name(str(sample.key_expr))).is_stage(stage):
                seen.set()

        sub = self.bus.on_liveliness(self.bus.keys.alive(), on_token)
        try:  # a stop asked for meanwhile ends the wait: the stage then exits at once, no call left in flight
            end = time.monotonic() + timeout
            while not seen.is_set() and not self.stop_event.is_set() and time.monotonic() < end:
                seen.wait(min(0.05, max(0.0, end - time.monotonic())))
            return seen.is_set()
        finally:
            self.bus.release(sub)

    # wiring, from the stage's declaration ----------------------------------
    def setup(self) -> None:
        """Declare what the stage's declaration says: its lease (when it holds one, :attr:`holds_lease`), a
        subscription into the inbox for each key it subscribes to, a queryable for each it answers, a
        publisher (``self.pubs[name]``) for each it publishes on; then :meth:`wire`."""
        spec = self.spec
        if spec is not None:
            if spec.lease and self.holds_lease:
                # one of the stage per cell: a second one refuses to start (LeaseHeld); one that finds out later
                # that another came first (two started at once, a cell joined again) ends: on_lease_lost
                self.bus.lease(spec.lease, on_lost=self.on_lease_lost)
            for name in spec.subscribes:
                self.subscribe(name, self.key(name))
            for name in spec.answers:
                self.bus.queryable(self.key(name), self.inbox)
            for name in spec.publishes:
                self.pubs[name] = self.publisher(name, self.key(name))
        self.wire()

    def on_lease_lost(self, why: str) -> None:
        """Another session holds the stage's lease from before this one took it: the item in hand is finished
        (a robot stops before its next step: :class:`RobotRunner`), every query still queued is refused with
        ``why``, and the stage ends (``finished``: ``demonet run`` exits 1 with ``why``)."""
        self.lease_lost = why
        self.error = why
        self.stop_event.set()

    def key(self, name: str) -> str:
        """The full key of the declared key ``name`` this runner uses (a key with parameters: every instance)."""
        key = getattr(self.bus.keys, name)
        return key() if callable(key) else key

    def subscribe(self, name: str, key: str) -> None:
        """Read the declared key ``name`` (at ``key``): into the inbox."""
        self.bus.subscribe(key, self.inbox)

    def publisher(self, name: str, key: str) -> Publisher:
        """The publisher of the declared key ``name`` (at ``key``): RELIABLE + BLOCK."""
        return self.bus.publisher(key)

    def wire(self) -> None:
        """What else a runner declares (a liveliness watch, its own state)."""

    def ask(self, name: str, reply_kind: Any, timeout: float, **kw: Any) -> list[Any]:
        """Query the declared key ``name`` (one its stage's declaration says it asks) and decode every reply."""
        spec = self.spec
        if spec is None or name not in spec.asks:
            raise ValueError(f"the {self.stage} stage's declaration does not say it asks {name!r}")
        return self.bus.query(self.key(name), None, reply_kind, timeout=timeout, **kw)

    # subclasses ------------------------------------------------------------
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
        if self.lease_lost:
            self._refuse_queued()

    def _refuse_queued(self) -> None:
        """The lease is another's: every query still queued gets the refusal (a sample is dropped), then the
        stage has finished."""
        try:
            while True:
                item = self.inbox.get(timeout=0)
                if item is None:
                    break
                if not isinstance(item, tuple):
                    reply_error(item, f"refused: {self.lease_lost}")
        finally:
            self.finished.set()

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
