"""The cell's key-space, declared once.

Everything the stages say to each other goes to a zenoh key below ``demonet/<cell>/``. :data:`KEYSPACE`
declares each key once: its pattern, how it is used, the message types on it, which host identities (the
common names of the cell's certificates) publish, subscribe, answer, ask, hold or watch it, whether a
recording keeps it, and for the liveliness keys the forms of the names on them. Everything else is derived:

* the bus's keys: :class:`demonet.runtime.bus.Keys` (``keys.observations``, ``keys.frames("front")``, ...);
* the wire reference and the shipped JSON Schemas: :mod:`demonet.contract.wire` (docs/wire.md, generated; a test
  fails when it is out of date);
* the router's default-deny access control: :mod:`demonet.runtime.acl` (``ROLES``, per identity);
* the recorder's message types and schema names: :mod:`demonet.runtime.record`.

A new key is one :class:`Key` here (``KEYSPACE.with_key(...)`` makes a key-space with one more, for a test).

Liveliness names are structured: a token on ``alive/<name>`` names what holds it in one of
:data:`ALIVE_FORMS` (a stage, a stage of ``demonet learn``, a launch, the hardware bridge, a command), made
by :func:`alive_name` and read back by :func:`parse_alive`; nothing matches them by string prefixes.

This module imports only the message types and the stages' names: it is part of the contract every plugin
sees.
"""

from __future__ import annotations

import dataclasses
import functools
import re
from dataclasses import dataclass, field
from typing import Any

from . import messages as m
from .interfaces import STAGES  # the stages, from their declarations (interfaces.STAGE_SPECS)
ROLES = ("publish", "subscribe", "answer", "ask", "token", "watch")  # what an identity may do on a key
USES = ("put", "query", "put and query", "liveliness token")

NAME_MAX = 64  # a cell, camera, host or stage name: at most this many characters of NAME_CHARS
NAME_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.-")
WILDCARDS = ("*", "**")


def _shown(text: str, limit: int = 40) -> str:
    """A name quoted for an error line: printable ASCII only, cut to ``limit`` characters."""
    text = str(text)
    return ascii(text[:limit]) + (f" (... {len(text)} characters)" if len(text) > limit else "")


def check_name(name: str, what: str = "name") -> str:
    """A cell, camera, host or stage name: 1 to NAME_MAX characters of letters, digits, ``_ . -``."""
    if not isinstance(name, str) or not name or len(name) > NAME_MAX or not set(name) <= NAME_CHARS \
            or name in (".", ".."):
        raise ValueError(f"{what} {_shown(name)} must be 1 to {NAME_MAX} characters of letters, digits, _ . -")
    return name


# ------------------------------------------------------------------ parameters of a key's pattern
@dataclass(frozen=True)
class Param:
    """A ``<name>`` in a key's pattern.

    ``default``: what :class:`demonet.runtime.bus.Keys` puts there when not told (a wildcard reading every instance;
    None: it must be given). For the access control: ``reader`` is what an identity that reads (subscribe,
    ask, watch) gets there, ``owner`` what one that declares (publish, answer, token) gets: a wildcard, the
    placeholder kept (``<camera>``: the router config lists each camera), or ``{identity}``, ``{tokens}``,
    ``{leases}``: the identity's name, each liveliness name its processes hold, each lease it takes. A
    ``**`` ends the key expression (``lease/**``)."""

    name: str
    what: str
    default: str | None = "*"
    reader: str = "*"
    owner: str = "{identity}"


PARAMS: dict[str, Param] = {p.name: p for p in (
    Param("camera", "camera name", default="*", reader="<camera>", owner="<camera>"),
    Param("host", "host name", default="*", reader="*", owner="{identity}"),
    Param("stage", "stage name", default="**", reader="**", owner="{tokens}"),
    Param("role", "role", default=None, reader="**", owner="{leases}"),
    Param("holder", "name", default="*", reader="*", owner="*"),
)}

_PLACEHOLDER = re.compile(r"<([a-z_]+)>")


# ------------------------------------------------------------------------------------ a key
@dataclass(frozen=True)
class Key:
    """One key below ``demonet/<cell>/``.

    ``name``: its attribute on :class:`demonet.runtime.bus.Keys`; ``pattern``: the key, ``<param>`` where a name goes
    (:data:`PARAMS`); ``use``: one of :data:`USES`; ``payload``: the message put, or sent with a query (None:
    a query without payload); ``reply``: a query's answer; ``note``: QoS and who, for docs/wire.md;
    ``recorded``: a recording keeps what is put on it (as ``payload``'s type). The roles (:data:`ROLES`) name
    the identities (:data:`KEYSPACE`'s ``identities``) that may do each on this key."""

    name: str
    pattern: str
    use: str
    payload: Any = None
    reply: Any = None
    note: str = ""
    recorded: bool = False
    publish: tuple[str, ...] = ()
    subscribe: tuple[str, ...] = ()
    answer: tuple[str, ...] = ()
    ask: tuple[str, ...] = ()
    token: tuple[str, ...] = ()
    watch: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.use not in USES:
            raise ValueError(f"key {self.pattern}: use {self.use!r} is none of {USES}")
        unknown = [p for p in self.params if p not in PARAMS]
        if unknown:
            raise ValueError(f"key {self.pattern}: no parameter <{unknown[0]}> (known: {', '.join(PARAMS)})")
        if self.recorded and self.payload is None:
            raise ValueError(f"key {self.pattern}: a recorded key needs the type put on it")
        if (self.use == "liveliness token") != (self.payload is None and self.reply is None and not any(
                getattr(self, r) for r in ROLES[:4])):
            raise ValueError(f"key {self.pattern}: a liveliness key carries no message and is only held or watched")

    @property
    def params(self) -> list[str]:
        return _PLACEHOLDER.findall(self.pattern)

    def below(self, *args: str, **values: str) -> str:
        """The key below the cell with its parameters filled (positionally or by name; a missing one gets its
        default). A name is :func:`check_name`'s; ``*`` and ``**`` are wildcards; ``""`` gives the key up to
        that parameter (``alive/``: what the names on a liveliness key follow)."""
        names = self.params
        if len(args) > len(names):
            raise TypeError(f"key {self.pattern} takes {len(names)} parameter(s), not {len(args)}")
        given = dict(zip(names, args))
        for k, v in values.items():
            if k not in names or k in given:
                raise TypeError(f"key {self.pattern}: no parameter {k!r}, or given twice")
            given[k] = v
        out = self.pattern
        for name in names:
            value = given.get(name, PARAMS[name].default)
            if value is None:
                raise TypeError(f"key {self.pattern}: <{name}> must be given")
            if value == "":
                return out.split(f"<{name}>", 1)[0]
            if value not in WILDCARDS:
                check_name(value, PARAMS[name].what)
            out = out.replace(f"<{name}>", value, 1)
        return out

    def match(self, below: str) -> dict[str, str] | None:
        """The parameters of ``below`` (a key below the cell) if it is an instance of this key, else None."""
        got = _regex(self.pattern, "[^/]+").fullmatch(below)
        return None if got is None else got.groupdict()

    def acl_keys(self, role: str, identity: "Identity") -> list[str]:
        """What ``identity`` gets in its ``role`` rule on this key (below the cell; ``<camera>`` kept)."""
        fills: list[dict[str, str]] = [{}]
        for name in self.params:
            p = PARAMS[name]
            spec = p.reader if role in ("subscribe", "ask", "watch") else p.owner
            values = {"{identity}": [identity.name], "{tokens}": list(identity.tokens),
                      "{leases}": list(identity.leases)}.get(spec, [spec])
            fills = [{**f, name: v} for f in fills for v in values]
        out = []
        for f in fills:
            levels = []
            for level in self.pattern.split("/"):
                for name, value in f.items():
                    level = level.replace(f"<{name}>", value)
                levels.append(level)
                if level == "**":
                    break
            key = "/".join(levels)
            if key not in out:
                out.append(key)
        return out


@functools.lru_cache(maxsize=None)
def _regex(pattern: str, part: str, choices: tuple[tuple[str, tuple[str, ...]], ...] = ()) -> re.Pattern[str]:
    """``pattern`` as a regular expression: each ``<name>`` a named group of ``part``, or of one of its
    ``choices`` (``(("stage", STAGES),)``)."""
    among = dict(choices)
    parts = _PLACEHOLDER.split(pattern)  # literal, name, literal, name, ...
    return re.compile("".join(
        re.escape(p) if i % 2 == 0 else f"(?P<{p}>{'|'.join(map(re.escape, among[p])) if p in among else part})"
        for i, p in enumerate(parts)))


# ------------------------------------------------------------------------------- identities
@dataclass(frozen=True)
class Identity:
    """A host's certificate identity: what runs there (``tokens``: the liveliness names its processes hold on
    ``alive/``; ``leases``: the cell's leases they take), and ``reads_all``: it may subscribe to every key
    (``**``; a viewer or recorder)."""

    name: str
    note: str = ""
    tokens: tuple[str, ...] = ()
    leases: tuple[str, ...] = ()
    reads_all: bool = False


# ------------------------------------------------------------------------- liveliness names
@dataclass(frozen=True)
class AliveForm:
    """One form of the names on ``alive/<stage>``: ``kind`` and the form, ``<part>`` where a name goes
    (``<stage>``: one of :data:`STAGES`; ``<command>``: one of :data:`COMMANDS`; any other part: a name)."""

    kind: str
    form: str
    note: str


COMMANDS = ("plan", "imitate")  # commands that join a cell to be watched (demonet.runtime.watch)
ALIVE_FORMS: tuple[AliveForm, ...] = (
    AliveForm("stage", "<stage>", "a stage's runner (`demonet run STAGE`, `demonet launch`)"),
    AliveForm("stage", "<stage>-<instance>", "another of the stage, by `--name` (a vision per camera, say)"),
    AliveForm("learn", "learn-<stage>", "a stage of `demonet learn --connect`, a thread of that command"),
    AliveForm("launch", "launch-<host>", "`demonet launch` on a host, once its `launch/<host>` answers"),
    AliveForm("bridge", "hw-bridge", "the hardware arm's bridge (it answers `robot/hw/trajectory`)"),
    AliveForm("command", "<command>", "`demonet plan` or `imitate` joined to the cell (`--connect`)"),
)
_CHOICES = (("stage", STAGES), ("command", COMMANDS))


@dataclass(frozen=True)
class AliveName:
    """A liveliness name read by :func:`parse_alive`: its ``kind`` (``other`` when it has none of the
    forms) and parts (``stage``, ``instance``, ``host``, ``command``: "" when absent)."""

    name: str
    kind: str
    stage: str = ""
    instance: str = ""
    host: str = ""
    command: str = ""

    def is_stage(self, stage: str) -> bool:
        """A runner of ``stage`` in the cell (not a thread of ``demonet learn``)."""
        return self.kind == "stage" and self.stage == stage


def parse_alive(name: str) -> AliveName:
    """What a liveliness name says (``vision`` -> a stage vision; ``learn-motion``; ``launch-robot`` -> the
    launch of host robot; ``hw-bridge``; ``plan``): the first of :data:`ALIVE_FORMS` it has."""
    for form in ALIVE_FORMS:
        got = _regex(form.form, "[A-Za-z0-9_.-]+", _CHOICES).fullmatch(name)
        if got is not None:
            return AliveName(name, form.kind, **got.groupdict())
    return AliveName(name, "other")


def alive_name(kind: str, **parts: str) -> str:
    """The liveliness name of ``kind`` with these parts (``alive_name("launch", host="robot")`` ->
    ``launch-robot``), in the first of :data:`ALIVE_FORMS` of that kind with just these parts."""
    given = {k for k, v in parts.items() if v}
    for form in ALIVE_FORMS:
        if form.kind == kind and set(_PLACEHOLDER.findall(form.form)) == given:
            out = form.form
            for k in given:
                out = out.replace(f"<{k}>", parts[k])
            if parse_alive(out).kind != kind:
                raise ValueError(f"{_shown(out)} is no {kind} name ({form.form})")
            return check_name(out, f"{kind} name")
    raise ValueError(f"no liveliness name of kind {kind!r} with parts {sorted(given)}")


# -------------------------------------------------------------------------------- the space
@dataclass(frozen=True)
class KeySpace:
    """The declared keys and identities; checked when made (every identity a key names is declared, every
    liveliness name an identity holds has a form, no two keys share a name or pattern)."""

    keys: tuple[Key, ...]
    identities: tuple[Identity, ...]
    alive_forms: tuple[AliveForm, ...] = ALIVE_FORMS
    _by_name: dict[str, Key] = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        names = [k.name for k in self.keys]
        for attr, values in (("name", names), ("pattern", [k.pattern for k in self.keys])):
            dup = sorted({v for v in values if values.count(v) > 1})
            if dup:
                raise ValueError(f"two keys of one {attr}: {dup[0]}")
        if {"prefix", "cell", "all", "space"} & set(names):
            raise ValueError("a key may not be named prefix, cell, all or space (Keys has those)")
        known = {i.name for i in self.identities}
        for k in self.keys:
            for role in ROLES:
                bad = [who for who in getattr(k, role) if who not in known]
                if bad:
                    raise ValueError(f"key {k.pattern}: {role} names {bad[0]!r}, no declared identity")
        for ident in self.identities:
            for t in ident.tokens:
                if parse_alive(t).kind == "other":
                    raise ValueError(f"identity {ident.name}: liveliness name {t!r} has none of the forms")
        self._by_name.update({k.name: k for k in self.keys})

    def __getitem__(self, name: str) -> Key:
        return self._by_name[name]

    def with_key(self, key: Key, *, before: str | None = None) -> "KeySpace":
        """This key-space with one more key (at the end, or before the key named ``before``)."""
        keys = list(self.keys)
        at = next((i for i, k in enumerate(keys) if k.name == before), len(keys)) if before else len(keys)
        keys.insert(at, key)
        return dataclasses.replace(self, keys=tuple(keys))

    def find(self, below: str) -> tuple[Key, dict[str, str]] | None:
        """The key ``below`` (a key below the cell, no wildcard) is an instance of, with its parameters."""
        for k in self.keys:
            got = k.match(below)
            if got is not None:
                return k, got
        return None

    @property
    def recorded(self) -> list[Key]:
        return [k for k in self.keys if k.recorded]

    def roles(self) -> dict[str, dict[str, list[str]]]:
        """identity -> role -> keys below the cell (``<camera>`` kept): the router's access control table."""
        out: dict[str, dict[str, list[str]]] = {}
        for ident in self.identities:
            mine: dict[str, list[str]] = {}
            if ident.reads_all:
                mine["subscribe"] = ["**"]
            for role in ROLES:
                for k in self.keys:
                    if ident.name in getattr(k, role):
                        got = mine.setdefault(role, [])
                        got += [x for x in k.acl_keys(role, ident) if x not in got]
            out[ident.name] = {r: mine[r] for r in ROLES if r in mine}
        return out

    def who(self, key: Key) -> str:
        """Who does what on ``key``, for docs/wire.md (``publish: perception; subscribe: learning``)."""
        parts = [f"{role}: {', '.join(getattr(key, role))}" for role in ROLES if getattr(key, role)]
        readers = [i.name for i in self.identities if i.reads_all and key.use in ("put", "put and query")]
        if readers:
            parts.append(f"({', '.join(readers)}: every put)")
        return "; ".join(parts) or "—"


KEYSPACE = KeySpace(
    identities=(
        Identity("perception", "the camera source (or `demonet replay`) and the vision",
                 tokens=("vision", "source", alive_name("launch", host="perception"))),
        Identity("learning", "the motion stage, the learner and the planner (and the router)",
                 tokens=("motion", "learner", "planner", alive_name("launch", host="learning")),
                 leases=("learner",)),
        Identity("robot", "the robot stage, and the hardware bridge beside it",
                 tokens=("robot", alive_name("bridge"), alive_name("launch", host="robot")), leases=("robot",)),
        Identity("viewer", "`demonet view`, `record`, `status`: reads everything, sends nothing", reads_all=True),
    ),
    keys=(
        Key("frames", "frames/<camera>", "put", m.Frame, recorded=True,
            note="RELIABLE; live cameras DROP under congestion (their end-of-demonstration marks BLOCK); files and "
                 "recordings BLOCK, with credit from observations",
            publish=("perception",), subscribe=("perception",)),  # the vision reads frames
        Key("observations", "observations", "put", m.Observations, recorded=True, note="RELIABLE + BLOCK",
            publish=("perception",), subscribe=("perception", "learning")),  # a file source takes its credit
        Key("observation_log", "observations/log", "query", reply=m.ObservationsLog,
            note="the vision stage answers with its recent starts, motions and ends of demonstrations",
            answer=("perception",), ask=("learning",)),  # a motion stage catching up
        Key("motions", "motions", "put", m.MotionMsg, recorded=True, note="RELIABLE + BLOCK",
            publish=("learning",), subscribe=("learning",)),
        Key("motion_log", "motions/log", "query", reply=m.MotionLog,
            note="the motion stage answers with every motion message it sent",
            answer=("learning",), ask=("learning",)),  # a learner catching up
        Key("net", "net", "put and query", m.NetMsg, m.NetMsg, recorded=True,
            note="put after every change; a query (no payload) gets the latest",
            publish=("learning",), answer=("learning",), ask=("learning", "robot")),  # the planner; the robot
        Key("plan", "plan", "query", m.PlanRequest, m.PlanReply, note="the planner host answers",
            answer=("learning",), ask=("robot",)),
        Key("execute", "robot/execute", "query", m.ExecuteRequest, m.ExecuteReply,
            note="the robot stage answers, through the core's executor (one loop for every robot: fire a step, "
                 "look when the robot can see, re-plan from what is seen), and executes only the model it was "
                 "started with", answer=("robot",), ask=("learning",)),
        Key("plans", "plans", "put", m.PlanReply, recorded=True,
            note="RELIABLE + BLOCK; the planner host (or `demonet plan --cell`) puts every plan it answers with, "
                 "for watchers", publish=("learning",)),
        Key("steps", "robot/steps", "put", m.StepEvent, recorded=True,
            note="RELIABLE + BLOCK; the robot stage (or `demonet imitate --cell`) puts each step, re-plan and end "
                 "of a run, for watchers", publish=("robot",)),
        Key("hw_trajectory", "robot/hw/trajectory", "query", m.HwTrajectory, m.HwAck,
            note="the hardware bridge answers the hardware stub", answer=("robot",), ask=("robot",)),
        Key("launch", "launch/<host>", "query", reply=m.LaunchStatus,
            note="`demonet launch` answers with its stages' states, given-up ones included (`demonet status` asks)",
            answer=("perception", "learning", "robot"), ask=("viewer",)),
        Key("alive", "alive/<stage>", "liveliness token",
            note="one per running stage; gone when it stops or dies (the names: below)",
            token=("perception", "learning", "robot"), watch=("perception", "learning", "robot", "viewer")),
        Key("lease", "lease/<role>/<holder>", "liveliness token",
            note="the cell's one learner and one robot (`<holder>`: `<since>-<zid>`; the earliest holds it): a "
                 "planner takes a net, a client an execution reply, from the holder's session only",
            token=("learning", "robot"), watch=("learning", "robot", "viewer")),
        Key("insecure", "insecure/<stage>", "liveliness token",
            note="a stage running over plain TCP beyond its host (`--insecure`), for `demonet status`"),
    ),
)
