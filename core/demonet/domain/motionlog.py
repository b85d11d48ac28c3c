"""The motion stage's log, ``motions.log`` in the model folder: every motion message it sent, append-only.

A file is a header line, then records, each a 4-byte little-endian length and a MessagePack
:class:`Record`: the message, and the demonstration and ``seq`` of the observation it came from (how a
restarted motion stage knows what it has already turned into messages). Appending is O(1); records are
written at once (a killed process loses none) and fsynced in batches — every ``FSYNC_EVERY`` records,
at each end of a demonstration, and on close (a power cut loses at most the unsynced tail). A torn last
record (a crash mid-write) is cut off on open. Opening compacts: a file holding the same observation's
messages twice (a stream sent again) is rewritten without the repeats. Logs of the first format (one
MessagePack ``MotionLog``) are read and rewritten in this one.
"""

from __future__ import annotations

import logging
import os
import struct
from pathlib import Path
from typing import Any

import msgspec

from demonet.contract import messages as m

log = logging.getLogger("demonet.motionlog")

HEADER = b"demonet motions.log 2\n"
FSYNC_EVERY = 64


class Record(msgspec.Struct, array_like=True):
    demo: str  # the observation's demonstration ("" if unknown: a log of the first format)
    seq: int  # and its seq (-1 if unknown)
    message: m.MotionMsg


_encoder = msgspec.msgpack.Encoder()
_decoder = msgspec.msgpack.Decoder(Record)


def _frame(rec: Record) -> bytes:
    data = _encoder.encode(rec)
    return struct.pack("<I", len(data)) + data


def _records(data: bytes) -> tuple[list[Record], int]:
    """The records of a log of this format (``data`` starts with :data:`HEADER`), and where its good part
    ends (a torn or damaged tail begins there)."""
    records, pos = [], len(HEADER)
    while pos + 4 <= len(data):
        (n,) = struct.unpack_from("<I", data, pos)
        if pos + 4 + n > len(data):
            break
        try:
            records.append(_decoder.decode(data[pos + 4:pos + 4 + n]))
        except (msgspec.DecodeError, msgspec.ValidationError):
            break
        pos += 4 + n
    return records, pos


def demos(path: str | Path) -> set[str]:
    """The demonstrations a log holds messages of (read only; an unreadable log holds none known)."""
    try:
        data = Path(path).read_bytes()
    except OSError:
        return set()
    if data.startswith(HEADER):
        messages = [r.message for r in _records(data)[0]]
    else:
        try:
            messages = m.decode(m.MotionLog, data).messages if data else []
        except m.MalformedMessage:
            messages = []
    return {getattr(msg, "demo", "") for msg in messages} - {""}


class MotionLogFile:
    """``path``: the log (created if missing); ``records`` what it holds, in order."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.records: list[Record] = []
        self._unsynced = 0
        rewrite = False
        if self.path.exists():
            data = self.path.read_bytes()
            if data.startswith(HEADER):
                self.records, good = _records(data)
                if good < len(data):
                    log.warning("%s: cut off a torn last record (%d bytes)", self.path, len(data) - good)
                    with open(self.path, "r+b") as fh:
                        fh.truncate(good)
            elif data:
                try:
                    old = m.decode(m.MotionLog, data)
                except m.MalformedMessage as exc:
                    log.warning("%s: ignored a damaged log: %s", self.path, exc)
                    old = m.MotionLog(messages=[])
                self.records = [Record("", -1, msg) for msg in old.messages]
                rewrite = True
            else:
                rewrite = True
        else:
            rewrite = True
        compacted = self._compact()
        if rewrite or compacted:
            self._rewrite()
        self._fh = open(self.path, "ab")


    def _compact(self) -> bool:
        seen: set[tuple[str, int, str, str]] = set()
        keep = []
        for r in self.records:
            msg = r.message
            key = (r.demo, r.seq, type(msg).__name__, getattr(msg, "edge", "")) if r.seq >= 0 else None
            if key is not None and key in seen:
                continue
            if key is not None:
                seen.add(key)
            keep.append(r)
        changed = len(keep) != len(self.records)
        self.records = keep
        return changed

    def _rewrite(self) -> None:
        from .files import atomic_write

        atomic_write(self.path, HEADER + b"".join(_frame(r) for r in self.records))

    def append(self, rec: Record) -> None:
        self._fh.write(_frame(rec))
        self._fh.flush()
        self.records.append(rec)
        self._unsynced += 1
        if self._unsynced >= FSYNC_EVERY or (isinstance(rec.message, m.DemoBoundary) and rec.message.edge == "end"):
            self.sync()

    def sync(self) -> None:
        if self._unsynced:
            os.fsync(self._fh.fileno())
            self._unsynced = 0

    def close(self) -> None:
        if not self._fh.closed:
            self.sync()
            self._fh.close()

    @property
    def messages(self) -> list[Any]:
        return [r.message for r in self.records]
