"""The calls into SciPy and scikit-learn that learning motions makes, run in the helper process
(:mod:`~demonet_motion_dmp_ap.libs`) or, where it cannot run, in the caller's own.

Run as a script (``python _helper.py``), it imports the two libraries and then answers requests read from its
standard input until that closes: each a pickled ``(name, args)``, answered by a pickled ``(True, result)``
or ``(False, exception)``. It imports nothing of demonet, so that it starts on the libraries at once.
"""

from __future__ import annotations

import numpy as np


def savgol(win: int, order: int, deriv: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SciPy's Savitzky-Golay coefficients for ``savgol_filter(..., mode="interp")`` at ``delta`` 1: the
    convolution's (the window's middle) and, for each of the ``win // 2`` samples at either end, the window's
    own polynomial evaluated there (``savgol_coeffs(pos=...)``: what ``mode="interp"`` fits at the edges), as
    rows that multiply the first and the last ``win`` samples."""
    from scipy.signal import savgol_coeffs

    half = win // 2
    head = np.stack([savgol_coeffs(win, order, deriv=deriv, pos=i, use="dot") for i in range(half)])
    tail = np.stack([savgol_coeffs(win, order, deriv=deriv, pos=i, use="dot") for i in range(win - half, win)])
    return savgol_coeffs(win, order, deriv=deriv, use="conv"), head, tail


def affinity_propagation(similarity: np.ndarray, preference: np.ndarray, damping: float, max_iter: int,
                         convergence_iter: int) -> tuple[np.ndarray, np.ndarray, bool]:
    """scikit-learn's ``AffinityPropagation`` on a precomputed similarity matrix, its noise seeded (the same
    library gives the same clusters every time): (exemplar indices, labels, converged). Its warnings (no
    convergence; every similarity equal) are not shown: a run that did not converge says so."""
    import warnings

    from sklearn.cluster import AffinityPropagation
    from sklearn.exceptions import ConvergenceWarning

    with warnings.catch_warnings(record=True) as caught:  # (process-wide for the few ms AP takes)
        warnings.simplefilter("always")
        ap = AffinityPropagation(affinity="precomputed", preference=preference, damping=damping,
                                 max_iter=max_iter, convergence_iter=convergence_iter, random_state=0).fit(similarity)
    converged = not any(issubclass(w.category, ConvergenceWarning) for w in caught)
    return np.asarray(ap.cluster_centers_indices_, int), np.asarray(ap.labels_, int), converged


CALLS = {"savgol": savgol, "affinity_propagation": affinity_propagation}
FIRST, LATER = "scipy.signal", "sklearn.cluster"  # the first motion's fit; the second motion's kinds


def load() -> None:
    """Import both (a stage with a process of its own, as it starts). One that fails to import fails again
    where it is called, and is reported there."""
    import importlib

    for name in (FIRST, LATER):
        try:
            importlib.import_module(name)
        except Exception:  # noqa: BLE001 - see above
            pass


def serve() -> None:
    import os
    import pickle
    import select
    import sys

    # the answers go to the pipe standard output was; whatever a library prints goes where errors go
    answers = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    __import__(FIRST)
    requests = sys.stdin.buffer
    later = [LATER]  # imported once no request waits
    while True:
        if later and not select.select([requests], [], [], 0)[0]:
            __import__(later.pop())
        try:
            name, args = pickle.load(requests)
        except EOFError:  # the parent closed the pipe (or is gone)
            return
        try:
            answer = (True, CALLS[name](*args))
        except Exception as e:  # noqa: BLE001 - sent back, raised in the caller as it was raised here
            answer = (False, e)
        try:
            data = pickle.dumps(answer, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as e:  # noqa: BLE001 - an exception that does not pickle: its message
            data = pickle.dumps((False, RuntimeError(f"{type(answer[1]).__name__}: {answer[1]}: ({e})")))
        answers.write(data)
        answers.flush()


if __name__ == "__main__":
    serve()
