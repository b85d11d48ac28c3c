"""The robot stage's journal of execute requests, ``executions.jsonl`` in its model folder.

An :class:`~demonet.messages.ExecuteRequest` with an ``id`` is written down as it runs: the request,
then the start and goal markings once the executor knows them, then each step and re-plan as it
is done, then the reply. A robot stage killed mid-plan and started again reads it back: the same
``id`` sent again (the client's retry) goes on where the run stopped — no step done twice, the
step in flight sent again under its idempotency key — and a request already answered is answered
again from here. One JSON line a record, appended and fsynced (a step takes seconds: one fsync a
step costs nothing); a torn last line (a kill mid-write) is cut off on open, an unreadable line is
skipped (so is one longer than ``MAX_LINE`` or nested deeper than ``MAX_DEPTH``); the file is
compacted (rewritten whole, atomically) to the runs not finished and the last
``KEEP`` finished ones whenever it holds twice that. One robot stage per journal (a lock).
"""

from __future__ import annotations

import fcntl
import json
import logging
import os
from pathlib import Path
from typing import Any

from .files import atomic_write

log = logging.getLogger("demonet.journal")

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
    """``path``: the journal (created on the first write); ``runs[id]``: {"request", "start", "entries",
    "reply"} of every run it holds."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.runs: dict[str, dict[str, Any]] = {}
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
                rec = json.loads(line)
                self._apply(str(rec["id"]), str(rec["k"]), rec["d"])
            except (ValueError, KeyError, TypeError, RecursionError) as exc:  # one bad line loses that record only
                log.warning("%s: skipped an unreadable record (%s): %.80r", self.path, exc, line)
        if good < len(data):
            log.warning("%s: cut off a torn last line (%d bytes)", self.path, len(data) - good)
            with open(self.path, "r+b") as fh:
                fh.truncate(good)
        self._compact()

    def _compact(self) -> None:
        finished = [k for k, r in self.runs.items() if r["reply"] is not None]
        if len(finished) <= 2 * KEEP:
            return
        for k in finished[:-KEEP]:
            del self.runs[k]
        self.close()
        atomic_write(self.path, "".join(self._line(k, kind, d) for k, r in self.runs.items()
                                        for kind, d in self._records(r)))

    @staticmethod
    def _records(run: dict[str, Any]) -> list[tuple[str, Any]]:
        out: list[tuple[str, Any]] = [("request", run["request"])]
        if run["start"] is not None:
            out.append(("start", run["start"]))
        out += [("entry", e) for e in run["entries"]]
        if run["reply"] is not None:
            out.append(("reply", run["reply"]))
        return out

    def _apply(self, rid: str, kind: str, data: Any) -> None:
        if kind == "request":
            self.runs[rid] = {"request": data, "start": None, "entries": [], "reply": None}
            return
        run = self.runs[rid]
        if kind == "start":
            run["start"] = data
        elif kind == "entry":
            run["entries"].append(data)
        elif kind == "reply":
            run["reply"] = data
        else:
            raise ValueError(kind)

    @staticmethod
    def _line(rid: str, kind: str, data: Any) -> str:
        return json.dumps({"id": rid, "k": kind, "d": data}, separators=(",", ":")) + "\n"

    def write(self, rid: str, kind: str, data: Any) -> None:
        """Record one thing of run ``rid`` ("request", "start", "entry", "reply"), on disk before it returns.
        One robot stage writes a journal: a second one opening it for writing gets an error (a lock that
        dies with its process)."""
        if kind != "request" and rid not in self.runs:
            raise ValueError(f"{self.path}: no request {rid!r} to add a {kind!r} to")
        self._apply(rid, kind, data)
        if self._fh is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            fh = open(self.path, "a", encoding="utf-8")
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                fh.close()
                raise OSError(f"{self.path} is in use by another robot stage (one robot stage per model folder)")
            self._fh = fh
        self._fh.write(self._line(rid, kind, data))
        self._fh.flush()
        os.fsync(self._fh.fileno())
        if kind == "reply":
            self._compact()

    def get(self, rid: str) -> dict[str, Any] | None:
        return self.runs.get(rid)

    def close(self) -> None:
        if self._fh is not None:
            self._fh.close()
            self._fh = None
