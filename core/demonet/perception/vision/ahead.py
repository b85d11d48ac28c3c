"""A frame's segmentation begun before its turn, in a process of its own (:meth:`Segmenter.prefetch`).

A frame's segmentation has two parts (``segment._front`` and ``segment._back``): the front needs the frame
alone (and the video's first frame) and is mostly OpenCV; the back carries the demonstrator over from the
frame before and measures the blobs, mostly Python. When a file or a recording plays, the next frame is
already waiting, so its front can run while this process works out the back of the frame before and
tracks it. A thread would not do: each OpenCV call gives up the interpreter's lock, and two threads of
one process handing it to and fro lost most of the second core (tried). So the fronts run in a worker
process (``_ahead_worker.py``, OpenCV
and NumPy only): the frame goes to it and the front's arrays come back through memory both processes map
(``SLOTS`` slots of ``SLOT_BYTES``: a frame up to 1920x1080 and its front), the rest over a pipe.

Whether to use it is worked out on the frames themselves (:meth:`Ahead.timed`): only with a core idle,
and only while frames are faster with it. It is started by the first prefetch that wants it, and used
once it has said it is ready (until then, and for a frame it cannot take, frames are segmented here as
ever). Where it cannot start, dies, or neither reads nor answers within ``ANSWER`` seconds, it is given up
and every frame is segmented here. Its answers are the same arrays ``_front`` gives here (the same code,
on the same pixels). It exits when this process closes its pipe, however this process ends;
:func:`stop` (at exit) kills it at once.
"""

from __future__ import annotations

import atexit
import collections
import logging
import math
import mmap
import os
import pickle
import select
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

SLOTS = 3  # a frame the back works on, the next in the worker, and one more
SLOT_BYTES = 16 << 20  # a 1920x1080 frame (6.2 MB) and its front (at a quarter of its size) with room to spare
ANSWER = 10.0  # s: a front takes milliseconds (and a request is read at once)
WORKER = Path(__file__).with_name("_ahead_worker.py")  # (run by path, never imported here)
PROBE = 12  # frames each way is timed for
KEEP = 600  # frames the faster way is kept for before both are timed again
WARM = 8  # fronts a new worker gives before its frames are timed (its first are slower: its memory, its caches)
CHECK = 30  # frames over which the machine's idle cores are measured before the worker is tried
IDLE = 0.25  # idle cores the worker needs (less: every core is another's already, and it would only add its copies)
MARGIN = 0.92  # the worker is kept when a frame with it takes at most this share of one segmented here


class Ahead:
    """The worker process and its slots, for every Segmenter of this process (:func:`ahead`)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.proc: subprocess.Popen | None = None
        self.mem: mmap.mmap | None = None
        self.ready = False
        self.failed = False
        self.free = list(range(SLOTS))
        self.waiting: collections.OrderedDict[int, int] = collections.OrderedDict()  # ticket -> slot, in order
        self.done: dict[int, Any] = {}  # ticket -> its answer, read while waiting for another
        self.discarded: set[int] = set()  # tickets whose answers are not wanted
        self.tickets = 0
        self.answered = 0  # fronts the worker gave
        self.since = 0  # ``answered`` when the worker last started
        self.first: Any = None  # the first frame last sent
        self.threads: int | None = None  # OpenCV's thread count here before the worker was ready
        # which way is faster on this machine now: the worker takes a core, which may be another stage's
        # (``demonet learn`` on two cores: the source, the motion stage's imports), and then it only adds
        # its copies; the frames of each way are timed (PROBE each), the faster kept for KEEP, and so on
        self.pinned: str | None = None
        self.times: dict[str, list[float]] = {"ahead": [], "here": []}
        self._phase("check")

    # ------------------------------------------------------------------ the worker
    def _start(self) -> None:
        try:
            if not sys.executable:
                raise OSError("no interpreter to run (sys.executable is empty)")
            if hasattr(os, "memfd_create"):
                fd = os.memfd_create("demonet-ahead")
            else:
                with tempfile.TemporaryFile() as tf:  # (unlinked already: only the descriptors hold it)
                    fd = os.dup(tf.fileno())
            try:
                os.ftruncate(fd, SLOTS * SLOT_BYTES)  # (pages are taken only as they are written)
                self.mem = mmap.mmap(fd, SLOTS * SLOT_BYTES)
                self.since = self.answered
                self.first = None  # (a new worker knows no first frame)
                self.proc = subprocess.Popen(
                    [sys.executable, str(WORKER), str(fd), str(SLOTS), str(SLOT_BYTES)],
                    stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, pass_fds=(fd,))
                os.set_blocking(self.proc.stdin.fileno(), False)
            finally:
                os.close(fd)
        except (OSError, ValueError, TypeError) as e:
            log.debug("vision: no worker process (%s): every frame is segmented in this process", e)
            self._fail()

    def _one_thread(self) -> None:
        """With the worker on the other core, OpenCV's own threads here would only contend with it (the back's
        calls are on a few thousand pixels each): this process's OpenCV works in its thread while the worker
        is used, or an idle core is looked for (given back when it is not, or stops)."""
        import cv2

        if self.threads is None:
            self.threads = cv2.getNumThreads()
            cv2.setNumThreads(1)

    def _all_threads(self) -> None:
        if self.threads is not None:
            import cv2

            cv2.setNumThreads(self.threads)
            self.threads = None

    def _fail(self) -> None:
        self._all_threads()
        self.failed, self.ready, self.first = True, False, None
        self.waiting.clear()
        self.done.clear()
        self.discarded.clear()
        self.free = list(range(SLOTS))
        if self.proc is not None:
            try:
                self.proc.kill()
                self.proc.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                pass
            for f in (self.proc.stdin, self.proc.stdout):
                try:
                    f.close()
                except OSError:
                    pass
        self.proc = None

    def _recv(self, timeout: float) -> Any:
        """One answer: a length (4 bytes) and a pickle, read from the pipe itself (no buffer of this process's
        own could hold an answer that ``select`` does not see); None when none came within ``timeout``."""
        fd = self.proc.stdout.fileno()
        head = b""
        while len(head) < 4:
            if not select.select([fd], [], [], timeout if not head else ANSWER)[0]:
                if not head:
                    return None
                raise TimeoutError("half an answer")
            got = os.read(fd, 4 - len(head))
            if not got:
                raise EOFError("the worker exited")
            head += got
        n = int.from_bytes(head, "little")
        body = bytearray()
        while len(body) < n:
            if not select.select([fd], [], [], ANSWER)[0]:
                raise TimeoutError("half an answer")
            got = os.read(fd, n - len(body))
            if not got:
                raise EOFError("the worker exited")
            body += got
        return pickle.loads(body)

    def _poll_ready(self, timeout: float = 0.0) -> bool:
        """Has the worker said it is ready (waiting up to ``timeout`` s for it to)?"""
        if self.ready:
            return True
        if self.proc is None:
            return False
        try:
            msg = self._recv(timeout)
        except Exception:  # noqa: BLE001 - it died as it started (no OpenCV there, ...)
            self._fail()
            return False
        if msg is None:
            return False
        self.ready = msg[0] == "ready"
        if not self.ready:
            self._fail()
        elif self.way == "ahead":
            self._one_thread()
        return self.ready

    def wait_ready(self, timeout: float) -> bool:
        """Start the worker if it is not, and wait up to ``timeout`` s for it to say it is ready (tests, and a
        caller that would rather wait than segment its first frames here)."""
        with self.lock:
            if self.failed:
                return False
            if self.proc is None:
                self._start()
            return self._poll_ready(timeout)

    def _send(self, msg: Any) -> None:
        """A request on the pipe itself, within ``ANSWER`` s (a worker that stops reading is given up, never
        waited for: a first frame's message is larger than the pipe holds)."""
        data = memoryview(pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL))
        fd = self.proc.stdin.fileno()  # (non-blocking: a write never waits on the worker beyond the select)
        while len(data):
            if not select.select([], [fd], [], ANSWER)[1]:
                raise TimeoutError(f"the worker read nothing in {ANSWER:.0f} s")
            try:
                data = data[os.write(fd, data):]
            except BlockingIOError:
                pass

    # ------------------------------------------------------------------ which way
    def pin(self, way: str | None) -> None:
        """Always ``way`` ("ahead", "here"), or None: chosen as the frames go (the default)."""
        with self.lock:
            self.pinned = way
            self._phase("check" if way is None else way)

    def _phase(self, phase: str) -> None:
        if phase != "probe-here":  # (its times are read beside probe-ahead's)
            self.times = {"ahead": [], "here": []}
        self.phase, self.idle_at = phase, None
        self.way = "ahead" if phase in ("ahead", "probe-ahead") else "here"
        self.left = {"check": CHECK, "probe-ahead": PROBE, "probe-here": PROBE}.get(phase, KEEP)
        self.unserved_run = 0
        if phase == "check" or (self.way == "ahead" and self.ready):
            self._one_thread()  # (checking: OpenCV's threads here would take the idle core it looks for)
        elif self.way != "ahead":
            self._all_threads()

    def unserved(self) -> None:
        """A frame announced while the worker is wanted that it did not give (it is starting, the frame does not
        fit a slot, ...): after PROBE such frames in a row, once it is ready, the frames go on here for KEEP."""
        with self.lock:
            if self.way != "ahead" or self.pinned or not (self.ready or self.failed or self.proc is None):
                return
            self.unserved_run += 1
            if self.unserved_run >= PROBE:
                log.debug("vision: the worker gave none of %d frames: none for %d frames", PROBE, KEEP)
                self._phase("here")

    def served(self) -> None:
        self.unserved_run = 0

    def wanted(self) -> bool:
        """Is a frame announced now to be begun in the worker (or segmented here on its turn)?"""
        return self.way == "ahead"

    def timed(self, seconds: float, way: str) -> None:
        """A frame that had been waiting took ``seconds`` to go through, its front begun ``way`` ("ahead" in the
        worker, "here" on its turn). The phases: ``check`` (CHECK frames here: is a core idle? the worker needs
        one), ``probe-ahead`` and ``probe-here`` (PROBE frames each, timed), then the faster kept (KEEP frames),
        then both timed again (after ``here``, the idle core checked first)."""
        with self.lock:
            if way != self.way or self.pinned or (way == "ahead" and self.answered - self.since < WARM):
                return
            if self.phase == "check" and self.idle_at is None:
                self.idle_at = _cpu_times()
            if self.phase.startswith("probe"):
                self.times[way].append(seconds)
            self.left -= 1
            if self.left > 0:
                return
            if self.phase == "check":
                idle = _idle_cores(self.idle_at)
                if idle is None or idle >= IDLE:
                    self._phase("probe-ahead")
                else:
                    log.debug("vision: %.1f core(s) idle, no worker for %d frames", idle, KEEP)
                    self._phase("here")
            elif self.phase == "probe-ahead":
                self._phase("probe-here")
            elif self.phase == "probe-here":
                ahead_, here = (float(np.median(self.times[k])) for k in ("ahead", "here"))
                kept = "ahead" if ahead_ <= MARGIN * here else "here"
                log.debug("vision: a frame %.2f ms with the worker, %.2f ms without: %s for %d frames", ahead_ * 1e3,
                          here * 1e3, "with" if kept == "ahead" else "without", KEEP)
                self._phase(kept)
            else:  # kept long enough: timed again (an idle core first, unless the worker was the one using it)
                self._phase("probe-ahead" if self.phase == "ahead" else "check")

    # ------------------------------------------------------------------ the calls
    def submit(self, bgr: np.ndarray, min_area_frac: float, first: Any) -> int | None:
        """Begin ``bgr``'s front in the worker; a ticket for :meth:`result`, or None (not begun: no worker yet,
        none to be had, no free slot, a frame too large or not 8-bit)."""
        with self.lock:
            if self.failed or not fits(bgr):
                return None
            if self.proc is None:
                self._start()
                return None
            if not self._poll_ready():
                return None
            if not self.free:  # answers already in for tickets given up free their slots
                self._drain()
            if not self.free:  # (every slot begun for frames not yet taken: the oldest is given up)
                self.discarded.update(t for t in list(self.waiting)[:1] if t not in self.done)
                for t in [t for t in list(self.waiting)[:1] if t in self.done]:
                    self.done.pop(t)
                    self.free.append(self.waiting.pop(t))
                return None
            try:
                if first is not self.first:
                    self._send(("first",) + ((None,) * 5 if first is None else
                                             (first.of.shape, first.lo, first.hi, first.luma, first.since_min)))
                    self.first = first
                slot = self.free.pop()
                base = slot * SLOT_BYTES
                np.copyto(np.frombuffer(self.mem, np.uint8, bgr.size, base).reshape(bgr.shape), bgr)
                self.tickets += 1
                self._send(("front", self.tickets, slot, bgr.shape, min_area_frac))
                self.waiting[self.tickets] = slot
                return self.tickets
            except (OSError, ValueError):  # the worker is gone
                self._fail()
                return None

    def result(self, ticket: int) -> dict[str, Any] | None:
        """The front begun for ``ticket``, as the fields of a ``segment._Front`` (its arrays copied out of the
        slot; ``grey_shape`` for a frame too small to segment), or None (it failed there, or the worker was
        given up): the caller then works it out itself. Answers to tickets before it are kept for theirs."""
        with self.lock:
            if ticket not in self.waiting or ticket in self.discarded:
                return None
            while ticket not in self.done:
                if not self._read():
                    return None
            answer = self.done.pop(ticket)
            self.answered += answer[0] == "front"
            slot = self.waiting.pop(ticket)
            try:
                if answer[0] != "front":
                    return None
                fields = dict(answer[2])
                for name, (at, shape, dtype) in fields.pop("arrays").items():
                    fields[name] = np.frombuffer(self.mem, np.dtype(dtype), math.prod(shape), at).reshape(shape).copy()
                return fields
            finally:
                self.free.append(slot)

    def discard(self, ticket: int) -> None:
        """A ticket whose frame never came: its slot is freed once its answer is in (read now if it is)."""
        with self.lock:
            if ticket in self.done:
                self.done.pop(ticket)
                self.free.append(self.waiting.pop(ticket))
            elif ticket in self.waiting:
                self.discarded.add(ticket)
                self._drain()

    def _drain(self) -> None:
        """Every answer already in the pipe, read without waiting for more."""
        while self.proc is not None and self.waiting and select.select([self.proc.stdout.fileno()], [], [], 0)[0]:
            if not self._read():
                return

    def _read(self) -> bool:
        """One answer into ``done`` (a discarded ticket's slot freed); False when the worker was given up."""
        if self.proc is None:
            return False
        try:
            answer = self._recv(ANSWER)
            if answer is None:
                raise TimeoutError(f"no answer in {ANSWER:.0f} s")
            kind, ticket, body = answer
        except Exception as e:  # noqa: BLE001 - died, or hung: every frame is segmented here from now on
            log.warning("vision: the worker process failed (%s: %s); frames are segmented in this process",
                        type(e).__name__, e)
            self._fail()
            return False
        if ticket in self.discarded:
            self.discarded.discard(ticket)
            self.free.append(self.waiting.pop(ticket))
        else:
            self.done[ticket] = (kind, ticket, body)
        return True

    def stop(self) -> None:
        """Kill the worker (a later prefetch starts another). Never waits on a call in progress for long: at
        exit a thread may still be blocked on the worker (up to ``ANSWER`` s)."""
        locked = self.lock.acquire(timeout=1.0)
        try:
            if not locked and self.proc is not None:
                try:
                    self.proc.kill()  # (the blocked call then fails at once)
                except OSError:
                    pass
                locked = self.lock.acquire(timeout=1.0)
                if not locked:
                    return
            self._fail()
            self.failed = False
            if self.mem is not None:
                try:
                    self.mem.close()
                except BufferError:  # (a view of it still alive somewhere: the mapping goes with the process)
                    pass
                self.mem = None
        finally:
            if locked:
                self.lock.release()

    def _forget_in_child(self) -> None:
        """A forked child: the parent's worker is not its own (its pipes closed here, the worker left alone)."""
        for f in (getattr(self.proc, "stdin", None), getattr(self.proc, "stdout", None)):
            try:
                if f is not None:
                    os.close(f.fileno())
            except (OSError, ValueError):
                pass


def fits(bgr: np.ndarray) -> bool:
    """Can the worker take this frame: 8-bit, and the frame and its front within a slot (the front is about
    eleven bytes a pixel of the image it segments: at 1/1, 1/2 or 1/4 of the frame's size)?"""
    if bgr.dtype != np.uint8 or bgr.ndim not in (2, 3):
        return False
    h, w = bgr.shape[:2]
    k = 1 if w <= 400 else 2 if w <= 960 else 4  # (segment._front's scale)
    return bgr.nbytes + 12 * (h // k + 1) * (w // k + 1) + 64 * 16 <= SLOT_BYTES


def _cpu_times() -> tuple[int, int] | None:
    """The machine's idle and total CPU time so far (Linux's /proc/stat, in ticks); None where it cannot say."""
    try:
        with open("/proc/stat") as f:
            ticks = [int(v) for v in f.readline().split()[1:9]]
        return ticks[3] + ticks[4], sum(ticks)  # (idle and waiting for I/O)
    except (OSError, ValueError, IndexError):
        return None


def _idle_cores(since: tuple[int, int] | None) -> float | None:
    """How many of the machine's cores were idle since ``since`` (``_cpu_times``), on average; None: unknown."""
    now = _cpu_times()
    if since is None or now is None or now[1] <= since[1]:
        return None
    return (now[0] - since[0]) / (now[1] - since[1]) * (os.cpu_count() or 1)


_ahead: Ahead | None = None
_owner = 0
_made = threading.Lock()


def ahead() -> Ahead:
    """This process's worker (made on first use; a forked child makes its own)."""
    global _ahead, _owner
    if _ahead is None or _owner != os.getpid():
        with _made:
            if _ahead is None or _owner != os.getpid():
                _ahead, _owner = Ahead(), os.getpid()
    return _ahead


def _after_fork_in_child() -> None:
    global _ahead, _made
    _made = threading.Lock()
    if _ahead is not None:
        _ahead._forget_in_child()
        _ahead = None


os.register_at_fork(after_in_child=_after_fork_in_child)


@atexit.register
def stop() -> None:
    """Kill the worker at once (it would exit by itself when the pipe closes)."""
    if _ahead is not None and _owner == os.getpid():
        _ahead.stop()
