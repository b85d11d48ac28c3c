"""SciPy's Savitzky-Golay and scikit-learn's affinity propagation for a learning motion stage, imported
while the stage starts: beside it in a thread, or in a helper process when the stage shares its process.

Importing ``scipy.signal`` and ``sklearn.cluster`` takes about 1.5 CPU-seconds here. A motion stage object
that learns starts the import when it is made (:func:`start`), before its first motion:

- with a process of its own (``demonet run motion``), at once, before the stage declares itself alive:
  imported in a thread, they would take the CPU from the stages of a cell that has begun its work (twelve
  cells on two cores answered 93-94 % of their frames, not 99-100 %);
- as a thread beside other stages of one process (``demonet learn``: the stage options'
  ``shared_process``), in a helper process: in a thread, the import would hold the interpreter's lock the
  vision thread needs between its OpenCV calls (+1.4 s a learn, measured), and ``demonet learn`` may
  spend only 0.2 x a demonstration's length in all. The helper is ``_helper.py`` run by this interpreter:
  it imports the two on the machine's other core, then answers calls over a pipe (the Savitzky-Golay
  coefficients, a few window sizes a run, cached here; each affinity-propagation fit, a few ms). A call
  made before the helper has its imports waits for them.

Where the helper cannot start, dies, or gives no answer within ``ANSWER`` seconds (``FIRST_ANSWER`` for
the first, which waits for its imports), the calls run in this process instead (the libraries imported
here then), with the same results. The helper reads its requests from a pipe that closes when
this process exits, however it exits, and then exits too; :func:`stop` (at exit) kills it at once.
"""

from __future__ import annotations

import atexit
import logging
import os
import pickle
import select
import subprocess
import sys
import threading
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np

from . import _helper

log = logging.getLogger(__name__)

_lock = threading.Lock()
_proc: subprocess.Popen | None = None
_owner = 0  # the pid that started _proc
_failed = False  # the helper could not start, died or stopped answering: calls run here
_imported = False  # imported here (a stage with a process of its own)
_answered = False  # the helper has answered once (its imports are done)
FIRST_ANSWER = 120.0  # s: the helper's first answer waits for its imports (seconds on a loaded machine)
ANSWER = 30.0  # s: any later one (a few ms of work)


def _forget_in_child() -> None:
    """A forked child has no helper of its own, and no lock held by a thread it did not inherit."""
    global _lock, _proc, _failed, _answered
    _lock, _proc, _failed, _answered = threading.Lock(), None, False, False


os.register_at_fork(after_in_child=_forget_in_child)


def start(helper: bool) -> None:
    """Import SciPy and scikit-learn (once per process): in a helper process (``helper``), begun and left to
    run, else here and now; nothing when either was done, or the helper has failed and they are imported."""
    global _proc, _owner, _failed, _imported
    with _lock:
        if (_proc is not None and _owner == os.getpid()) or _imported:
            return
        if helper and not _failed:
            try:
                if not sys.executable:
                    raise OSError("no interpreter to run (sys.executable is empty)")
                _proc = subprocess.Popen([sys.executable, str(Path(_helper.__file__))], stdin=subprocess.PIPE,
                                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, close_fds=True)
                _owner = os.getpid()
                return
            except (OSError, ValueError, TypeError) as e:
                log.debug("motion: no helper process (%s): SciPy and scikit-learn are imported here", e)
                _proc, _failed = None, True
        _helper.load()
        _imported = True


def stop() -> None:
    """End the helper at once, without waiting for a call in progress (which then runs here). It holds
    nothing to keep (each call is answered before the next is sent), and an interpreter with SciPy and
    scikit-learn loaded takes 0.2 s to finalise: the exit of every ``demonet learn`` would wait for it."""
    global _proc
    proc, _proc = _proc, None
    if proc is None or _owner != os.getpid():
        return
    proc.kill()
    proc.wait()
    for pipe in (proc.stdin, proc.stdout):
        try:
            pipe.close()
        except (OSError, ValueError):  # (a request half-written to a helper that died; a pipe in use)
            pass


atexit.register(stop)


def _give_up(proc: subprocess.Popen, why: object) -> None:
    global _failed
    log.warning("motion: the SciPy/scikit-learn helper %s; calls now run in this process", why)
    _failed = True
    proc.kill()
    proc.wait()


def call(name: str, *args: Any) -> Any:
    """``_helper.CALLS[name](*args)``, in the helper when it runs, else here. An exception the call raised
    in the helper is raised here as it was; a helper that dies, stops answering or leaves its pipe in an
    unknown state (a call interrupted between request and answer) is given up for the rest of the process."""
    global _answered
    with _lock:
        proc = _proc if _owner == os.getpid() else None
        if proc is not None and not _failed:
            try:
                pickle.dump((name, args), proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
                proc.stdin.flush()
                wait = ANSWER if _answered else FIRST_ANSWER
                if not select.select([proc.stdout], [], [], wait)[0]:
                    raise TimeoutError(f"no answer to {name} in {wait:.0f} s")
                ok, result = pickle.load(proc.stdout)
                _answered = True
            except (OSError, EOFError, ValueError, pickle.PickleError) as e:  # (a pipe stop() closed: ValueError)
                _give_up(proc, f"stopped ({type(e).__name__}: {e})")
            except BaseException:  # interrupted mid-call: its answer may still come, to the next request
                _give_up(proc, "was interrupted mid-call")
                raise
            else:
                if ok:
                    return result
                raise result
    return _helper.CALLS[name](*args)


@lru_cache(maxsize=64)
def savgol(win: int, order: int, deriv: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`_helper.savgol`, cached (a run uses a few window sizes)."""
    return call("savgol", win, order, deriv)


def savgol_filter(y: np.ndarray, win: int, order: int, deriv: int = 0, delta: float = 1.0) -> np.ndarray:
    """``scipy.signal.savgol_filter(y, win, order, deriv, delta, axis=0, mode="interp")`` from SciPy's
    coefficients: the convolution inside, each end's window polynomial at the ends (``win`` odd, at most
    ``len(y)``)."""
    conv, head, tail = savgol(win, order, deriv)
    scale = 1.0 / delta ** deriv  # (savgol_coeffs scales by exactly this)
    out = np.stack([np.convolve(y[:, j], conv, mode="same") for j in range(y.shape[1])], axis=1)
    half = win // 2
    out[:half] = head @ y[:win]
    out[len(y) - half:] = tail @ y[len(y) - win:]
    return out * scale if deriv else out


def affinity_propagation(similarity: np.ndarray, preference: np.ndarray, *, damping: float, max_iter: int,
                         convergence_iter: int) -> tuple[np.ndarray, np.ndarray, bool]:
    """:func:`_helper.affinity_propagation` (scikit-learn's), in the helper."""
    return call("affinity_propagation", similarity, preference, damping, max_iter, convergence_iter)
