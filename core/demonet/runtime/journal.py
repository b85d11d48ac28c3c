"""The robot stage's journal of execute requests, ``executions.jsonl`` in its model folder.

An :class:`~demonet.contract.messages.ExecuteRequest` with an ``id`` is written down as it runs: the request,
then the start and goal markings once the executor knows them, then each step and re-plan as it
is done, then the reply. A robot stage killed mid-plan and started again reads it back: the same
``id`` sent again (the client's retry) goes on where the run stopped — no step done twice, the
step in flight sent again under its idempotency key — and a request already answered is answered
again from here. One JSON line a record, appended and fsynced (a step takes seconds: one fsync a
step costs nothing); a torn last line (a kill mid-write) is cut off on open, an unreadable line is
skipped (so is one longer than ``MAX_LINE`` or nested deeper than ``MAX_DEPTH``); the file is
compacted (rewritten whole, atomically) to the runs not finished and the last
``KEEP`` finished ones whenever it holds twice that. One robot stage per journal (a lock).

The records are typed (:class:`Request`, :class:`Start`, an :data:`Entry`, the reply, an
:class:`~demonet.contract.messages.ExecuteReply`); an entry is one of a tagged union: a :class:`Step` the robot was
given, a :class:`Replan` (a new plan) or a :class:`ReplanFailed` (no plan, and why). Journals written before
the entries were typed (an entry a plain object, ``"replan"`` holding a plan or an error) still load.
"""

from __future__ import annotations

import fcntl
import logging
import os
from pathlib import Path
from typing import Any, Union

import msgspec

from demonet.contract import messages as m
from demonet.domain.files import atomic_write

log = logging.getLogger("demonet.journal")


# ------------------------------------------------------------------------------------------ records
class Request(msgspec.Struct, forbid_unknown_fields=True):
    """An execute request, as it came (its plan; its goal and start markings, empty when it gave none)."""

    plan: list[str]
    goal: dict[str, int] = {}
    initial: dict[str, int] = {}
    goal_mode: str = "exact"  # how the goal is met (exact, at-least); a journal written before it: exact


class Start(msgspec.Struct, forbid_unknown_fields=True):
    """The markings the run starts from and aims at, once the executor knows them."""

    initial: dict[str, int]
    goal: dict[str, int]
    mode: str = "exact"  # the goal's mode (exact, at-least); a journal written before it: exact


class Step(msgspec.Struct, tag_field="entry", tag="step", omit_defaults=True, forbid_unknown_fields=True):
    """A step the run came to: ``ok``, the robot's ``message``; ``marking_expected``, what the net expected
    after it (None: it was not enabled, never sent); ``marking_seen``, what the robot then saw (None: the run
    ended there — not enabled, or sent and then seen outside the net)."""

    transition: str
    ok: bool
    message: str = ""
    marking_seen: dict[str, int] | None = None
    marking_expected: dict[str, int] | None = None

    def as_dict(self) -> dict[str, Any]:
        """As ``result.json`` has a step (and journals before typed entries had it)."""
        out: dict[str, Any] = {"transition": self.transition, "ok": self.ok, "message": self.message}
        if self.marking_seen is not None:
            out["marking_seen"] = self.marking_seen
        if self.marking_expected is not None:
            out["marking_expected"] = self.marking_expected
        return out


class Replan(msgspec.Struct, tag_field="entry", tag="replan", forbid_unknown_fields=True):
    """A new plan, made from the marking ``seen``."""

    plan: list[str]
    seen: dict[str, int] = msgspec.field(name="from", default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"replan": list(self.plan), "from": self.seen}


class ReplanFailed(msgspec.Struct, tag_field="entry", tag="replan-failed", forbid_unknown_fields=True):
    """No plan from the marking ``seen`` (the planner's ``error``): the run ends."""

    error: str
    seen: dict[str, int] = msgspec.field(name="from", default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"replan": self.error, "from": self.seen}


Entry = Union[Step, Replan, ReplanFailed]
ENTRIES = (Step, Replan, ReplanFailed)


def entry_of(data: Any) -> Entry:
    """An entry from its JSON object: a tagged one (``"entry": "step"``, ...), or one of a journal written
    before the entries were typed (a step's fields; ``{"replan": [...] | "error", "from": {...}}``)."""
    if isinstance(data, dict) and "entry" not in data:
        if "replan" in data:
            plan = data["replan"]
            seen = data.get("from") or {}
            return msgspec.convert({"plan": plan, "from": seen} if isinstance(plan, list) else
                                   {"error": plan, "from": seen}, Replan if isinstance(plan, list) else ReplanFailed)
        markings = {k: data[k] for k in ("marking_seen", "marking_expected") if data.get(k) is not None}
        return msgspec.convert({"transition": data.get("transition"), "ok": data.get("ok"),
                                "message": str(data.get("message") or ""), **markings}, Step)
    return msgspec.convert(data, Entry)


class Run(msgspec.Struct):
    """What the journal holds of one request: the request, the start (None until the executor knew it), the
    entries in order, the reply (None until it was answered)."""

    request: Request
    start: Start | None = None
    entries: list[Entry] = []
    reply: m.ExecuteReply | None = None


Record = Union[Request, Start, Step, Replan, ReplanFailed, m.ExecuteReply]


def _kind(record: Any) -> str:
    if isinstance(record, Request):
        return "request"
    if isinstance(record, Start):
        return "start"
    if isinstance(record, ENTRIES):
        return "entry"
    if isinstance(record, m.ExecuteReply):
        return "reply"
    raise TypeError(f"a journal record is a Request, Start, entry or ExecuteReply, not {type(record).__name__}")


KEEP = 100
MAX_LINE = 1 << 20  # a record longer than this (bytes) is skipped like any unreadable one
MAX_DEPTH = 16  # so is one nested deeper than this (the journal's records are 4 deep)


def _too_deep(line: bytes, limit: int = MAX_DEPTH) -> bool:
    """Whether JSON text nests more than ``limit`` deep (brackets outside strings), without parsing it."""
    depth, in_str, esc = 0, False, False
    for c in line:
        if in_str:
            if esc:
                esc = False
            elif c == 0x5C:  # backslash
                esc = True
            elif c == 0x22:
                in_str = False
        elif c == 0x22:
            in_str = True
        elif c in (0x5B, 0x7B):
            depth += 1
            if depth > limit:
                return True
        elif c in (0x5D, 0x7D):
            depth -= 1
    return False


class ExecutionJournal:
    """``path``: the journal (created on the first write); ``runs[id]``: the :class:`Run` of every request it
    holds."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.runs: dict[str, Run] = {}
        self._fh = None
        if self.path.exists():
            self._load()

    def _load(self) -> None:
        data = self.path.read_bytes()
        good = 0
        for line in data.splitlines(keepends=True):
            if not line.endswith(b"\n"):
                break  # a torn last line: a kill mid-write
            good += len(line)
            try:
                if len(line) > MAX_LINE:
                    raise ValueError(f"a record of {len(line)} bytes, more than {MAX_LINE}")
                if _too_deep(line):
                    raise ValueError(f"a record nested deeper than {MAX_DEPTH}")
                rec = msgspec.json.decode(line)
                self._apply(str(rec["id"]), self._record(str(rec["k"]), rec["d"]))
            except (ValueError, KeyError, TypeError, RecursionError, msgspec.MsgspecError) as exc:  # one bad
                # line loses that record only
                log.warning("%s: skipped an unreadable record (%s): %.80r", self.path, exc, line)
        if good < len(data):
            log.warning("%s: cut off a torn last line (%d bytes)", self.path, len(data) - good)
            with open(self.path, "r+b") as fh:
                fh.truncate(good)
        self._compact()

    @staticmethod
    def _record(kind: str, data: Any) -> Record:
        """One record from its line's kind and data (typed, or as journals before typed entries wrote it)."""
        if kind == "request":
            return msgspec.convert(data, Request)
        if kind == "start":
            return msgspec.convert(data, Start)
        if kind == "entry":
            return entry_of(data)
        if kind == "reply":
            return msgspec.convert(data, m.ExecuteReply)
        raise ValueError(f"no record of kind {kind!r}")

    def _compact(self) -> None:
        finished = [k for k, r in self.runs.items() if r.reply is not None]
        if len(finished) <= 2 * KEEP:
            return
        for k in finished[:-KEEP]:
            del self.runs[k]
        self.close()
        atomic_write(self.path, b"".join(self._line(k, rec) for k, r in self.runs.items()
                                         for rec in self._records(r)))

    @staticmethod
    def _records(run: Run) -> list[Record]:
        out: list[Record] = [run.request]
        if run.start is not None:
            out.append(run.start)
        out += run.entries
        if run.reply is not None:
            out.append(run.reply)
        return out

    def _apply(self, rid: str, record: Record) -> None:
        if isinstance(record, Request):
            self.runs[rid] = Run(request=record)
            return
        run = self.runs[rid]
        if isinstance(record, Start):
            run.start = record
        elif isinstance(record, ENTRIES):
            run.entries.append(record)
        else:
            run.reply = record

    @staticmethod
    def _line(rid: str, record: Record) -> bytes:
        return msgspec.json.encode({"id": rid, "k": _kind(record), "d": record}) + b"\n"

    def write(self, rid: str, record: Record) -> None:
        """Record one thing of run ``rid`` (its :class:`Request` first, then its :class:`Start`, its entries,
        its reply), on disk before it returns. One robot stage writes a journal: a second one opening it for
        writing gets an error (a lock that dies with its process)."""
        line = self._line(rid, record)  # a record of no journal kind: a TypeError, before anything is kept
        if not isinstance(record, Request) and rid not in self.runs:
            raise ValueError(f"{self.path}: no request {rid!r} to add a {_kind(record)!r} to")
        self._apply(rid, record)
        if self._fh is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fh = open(self.path, "ab")
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.close()
                raise OSError(f"{self.path} is in use by another robot stage (one robot stage per model folder)")
            self._fh = fh
        self._fh.write(line)
        self._fh.flush()
        os.fsync(self._fh.fileno())
        if isinstance(record, m.ExecuteReply):
            self._compact()

    def get(self, rid: str) -> Run | None:
        return self.runs.get(rid)

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
