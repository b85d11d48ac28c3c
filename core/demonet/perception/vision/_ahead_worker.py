"""The process :mod:`demonet.perception.vision.ahead` starts: each frame's front (``segment._front``) worked out
on a core of its own, the frame and the arrays in memory both processes map, the rest over a pipe.

Run by path (``python _ahead_worker.py FD SLOTS SLOT_BYTES``), not imported: it loads ``segment.py`` from its
own folder, and nothing of the package (an OpenCV and NumPy process, started in a tenth of a second).
Requests are pickles on standard input, answers pickles on standard output (see ``ahead.py``); it exits when
its input closes, however its parent ended.
"""

import os
import sys

if sys.path and sys.path[0] == os.path.dirname(os.path.abspath(__file__)):
    del sys.path[0]  # (the folder of a script run by path: its modules' names are not to shadow any)


def _load_segment():
    import importlib.util

    here = os.path.dirname(os.path.abspath(__file__))
    spec = importlib.util.spec_from_file_location("_demonet_segment", os.path.join(here, "segment.py"))
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # (its dataclasses look themselves up by module name)
    spec.loader.exec_module(mod)
    return mod


def serve() -> None:
    import math
    import mmap
    import pickle

    import cv2
    import numpy as np

    fd, slots, slot_bytes = (int(v) for v in sys.argv[1:4])
    answers = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())  # what a library prints goes where errors go
    cv2.setNumThreads(1)  # one core's work: the other is the stage's own
    seg = _load_segment()
    mem = mmap.mmap(fd, slots * slot_bytes)
    requests = sys.stdin.buffer

    def send(msg) -> None:  # a length, then the pickle
        data = pickle.dumps(msg, protocol=pickle.HIGHEST_PROTOCOL)
        answers.write(len(data).to_bytes(4, "little") + data)
        answers.flush()

    send(("ready", os.getpid()))
    first = None
    while True:
        try:
            msg = pickle.load(requests)
        except EOFError:  # the parent closed the pipe (or is gone)
            return
        if msg[0] == "first":
            _, shape, lo, hi, luma, since_min = msg
            first = None if shape is None else seg._First(of=np.empty(shape, np.uint8), lo=lo, hi=hi, luma=luma,
                                                          since_min=since_min)
            continue
        _, ticket, slot, shape, min_area_frac = msg
        base = slot * slot_bytes
        try:
            bgr = np.frombuffer(mem, np.uint8, math.prod(shape), base).reshape(shape)
            f = seg._front(bgr, min_area_frac, first)
            send(("front", ticket, _write(f, mem, base + _aligned(bgr.nbytes), base + slot_bytes, np)))
        except Exception as e:  # noqa: BLE001 - the caller works the frame out itself, and meets it there
            send(("error", ticket, f"{type(e).__name__}: {e}"))


def _aligned(n: int) -> int:
    return (n + 63) // 64 * 64


ARRAYS = ("small", "ycc", "tiny", "hue", "sat", "colour_half", "fg", "cc", "labels")


def _write(f, mem, at: int, end: int, np) -> dict:
    """The front's arrays into the slot from ``at`` (each as (offset, shape, dtype)), and the rest as it is."""
    out = {"scale": f.scale, "c_min": f.c_min, "n": f.n, "stats": f.stats, "movers": f.movers,
           "min_area": f.min_area, "enough": f.enough, "hues": f.hues, "arrays": {}}
    if f.ycc is None:
        out["grey_shape"] = f.grey.shape
        return out
    for name in ARRAYS:
        a = getattr(f, name)
        if a is None:
            continue
        if at + a.nbytes > end:
            raise ValueError(f"a frame's {name} does not fit the slot ({a.nbytes} bytes)")
        np.copyto(np.frombuffer(mem, a.dtype, a.size, at).reshape(a.shape), a)
        out["arrays"][name] = (at, a.shape, a.dtype.str)
        at = _aligned(at + a.nbytes)
    return out


if __name__ == "__main__":
    serve()
