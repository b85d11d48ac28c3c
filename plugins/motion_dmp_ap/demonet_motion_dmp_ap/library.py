"""The motion stage object: segment -> DMP -> kind; exemplar -> motion to a new goal; motion.json."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from demonet import messages as m
from demonet.modelio import atomic_write

from . import libs
from .dmp import DMP
from .kinds import KindLibrary, Motion, features

FILE = "motion.json"
VERSION = 1


def trim(t: np.ndarray, xy: np.ndarray, still: float = 0.03) -> tuple[np.ndarray, np.ndarray]:
    """Drop the rest before the motion starts and after it ends: how long a block waits before
    the segment closes says nothing about the motion, but would change its DMP's weights."""
    d0 = np.linalg.norm(xy - xy[0], axis=1)
    d1 = np.linalg.norm(xy - xy[-1], axis=1)
    first = max(0, int(np.argmax(d0 > still)) - 1) if (d0 > still).any() else 0
    last = min(len(xy) - 1, len(xy) - int(np.argmax(d1[::-1] > still))) if (d1 > still).any() else len(xy) - 1
    if last - first < 3:
        return t, xy
    return t[first:last + 1], xy[first:last + 1]


def despike(xy: np.ndarray, window: int = 5) -> np.ndarray:
    """A running median over ``window`` readings, per axis: a tracked block's position jumps for a
    frame or two when the hand covers part of it; a median drops such jumps and keeps the path's
    corners (a mean would round them off). Paths shorter than the window are left as they are."""
    if len(xy) < window:
        return xy
    h = window // 2
    padded = np.concatenate([np.repeat(xy[:1], h, axis=0), xy, np.repeat(xy[-1:], h, axis=0)])
    return np.median(np.lib.stride_tricks.sliding_window_view(padded, window, axis=0), axis=-1)


def resample(traj: list[m.TrajectoryPoint], samples: int | None = None) -> tuple[np.ndarray, float]:
    """Uniform-time samples of a (t, x, y) trajectory, despiked, its rest trimmed off, and its duration."""
    if len(traj) < 2:
        raise ValueError(f"a motion needs at least 2 trajectory points, got {len(traj)}")
    t = np.array([p.t for p in traj], float)
    xy = np.array([[p.x, p.y] for p in traj], float)
    order = np.argsort(t, kind="stable")
    t, xy = trim(t[order], despike(xy[order]))
    duration = float(t[-1] - t[0])
    if duration <= 0:
        raise ValueError("a motion's trajectory has no duration (all time stamps equal)")
    n = samples or max(20, min(200, len(traj)))
    grid = np.linspace(t[0], t[-1], n)
    out = np.stack([np.interp(grid, t, xy[:, d]) for d in range(xy.shape[1])], axis=1)
    return out, duration


def _flag(value: Any) -> bool:
    """An option's truth, from a bool or from ``--option KEY=VALUE``'s text (false, no, off, 0: false)."""
    if isinstance(value, str):
        return value.strip().lower() not in ("", "false", "no", "off", "0")
    return bool(value)


class DmpApMotion:
    """Options: ``n_basis`` (20), ``radius`` (AP preference radius in feature units, 0.6),
    ``shape_weight`` (0.3), ``time_weight`` (0), ``model_dir`` (load motion.json from it), ``learn``
    (true: a stage that learns; false for a library that only generates, such as a robot's, which then does
    not import what learning needs: :mod:`~demonet_motion_dmp_ap.libs`), ``shared_process`` (given by the
    core: true when the stage runs beside others in one process, so that those imports go to a helper)."""

    def __init__(self, options: dict[str, Any] | None = None):
        o = dict(options or {})
        if _flag(o.get("learn", True)):
            # scikit-learn and scipy.signal, imported as the stage starts: by a helper process where the
            # stage shares its process with others (the vision: demonet learn), else here and now
            libs.start(helper=_flag(o.get("shared_process", False)))
        self.n_basis = int(o.get("n_basis", 20))
        self.shape_weight = float(o.get("shape_weight", 0.3))
        self.time_weight = float(o.get("time_weight", 0.0))
        self.lib = KindLibrary(radius=float(o.get("radius", 0.6)), max_iter=int(o.get("max_iter", 400)),
                               damping=float(o.get("damping", 0.7)))
        if o.get("model_dir") and (Path(o["model_dir"]) / FILE).exists():
            self.load(Path(o["model_dir"]))

    # ---------------------------------------------------------------- hooks
    def fit(self, traj: list[m.TrajectoryPoint]) -> DMP:
        y, duration = resample(traj)
        return DMP.fit(y, duration, n_basis=self.n_basis)

    def identify(self, segment: m.MotionSegment, demo: str, index: int) -> m.MotionEvent:
        dmp = self.fit(segment.trajectory)
        motion = Motion(demo, index, segment.object, dmp, self.features(dmp), "")
        kind = self.lib.add(motion)
        return m.MotionEvent(demo=demo, index=index, object=segment.object, kind=kind, changes=segment.changes,
                             trajectory=segment.trajectory, duration=dmp.tau)

    def features(self, dmp: DMP) -> np.ndarray:
        return features(dmp, self.shape_weight, self.time_weight)

    def generate(self, kind: str, start: Any, goal: Any, samples: int = 100, duration: float | None = None,
                 dims: int | None = None) -> np.ndarray:
        """The kind's exemplar, generated from ``start`` to ``goal``. A 3-D start/goal with a 2-D
        exemplar (image plane: x across, y up) is generated in the vertical plane through both points."""
        ex = self.lib.exemplar(kind).dmp
        start, goal = np.asarray(start, float), np.asarray(goal, float)
        if len(start) == ex.y0.shape[0]:
            return ex.rollout(start, goal, duration or ex.tau, samples)
        if len(start) == 3 and ex.y0.shape[0] == 2:
            return lift_planar(ex, start, goal, samples, duration or ex.tau)
        raise ValueError(f"cannot generate a {ex.y0.shape[0]}-D motion kind between {len(start)}-D points")

    # -------------------------------------------------------------- storage
    def save(self, model_dir: Path) -> None:
        doc = {
            "format": "demonet-motion", "version": VERSION,
            "options": {"n_basis": self.n_basis, "shape_weight": self.shape_weight,
                        "time_weight": self.time_weight, "radius": self.lib.radius},
            "next_id": self.lib.next_id, "fallbacks": self.lib.fallbacks,
            "motions": [{"demo": x.demo, "index": x.index, "object": x.obj, "kind": x.kind,
                         "dmp": x.dmp.to_json()} for x in self.lib.motions],
            "exemplars": {k: [self.lib.motions[i].demo, self.lib.motions[i].index]
                          for k, i in self.lib.exemplars.items()},
        }
        atomic_write(Path(model_dir) / FILE, json.dumps(doc))

    def load(self, model_dir: Path) -> None:
        path = Path(model_dir) / FILE
        try:
            doc = json.loads(path.read_text())
            if doc.get("format") != "demonet-motion" or doc.get("version") != VERSION:
                raise ValueError("wrong format or version")
            self.lib.motions = []
            for x in doc["motions"]:
                dmp = DMP.from_json(x["dmp"])
                self.lib.motions.append(Motion(x["demo"], int(x["index"]), x["object"], dmp,
                                               self.features(dmp), x["kind"]))
            index = {(x.demo, x.index): i for i, x in enumerate(self.lib.motions)}
            self.lib.exemplars = {k: index[(d, int(i))] for k, (d, i) in doc["exemplars"].items()}
            self.lib.next_id = int(doc["next_id"])
            self.lib.fallbacks = int(doc.get("fallbacks", 0))
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{path}: not a readable motion library ({type(exc).__name__}: {exc})") from None

    def kinds(self) -> list[str]:
        return self.lib.kinds()


def lift_planar(ex: DMP, start: np.ndarray, goal: np.ndarray, samples: int, duration: float) -> np.ndarray:
    """Generate a 2-D (across, up) exemplar between 3-D points: horizontal distance becomes 'across'."""
    h = goal[:2] - start[:2]
    dist = float(np.linalg.norm(h))
    direction = h / dist if dist > 1e-9 else np.array([1.0, 0.0])
    sign = 1.0 if (ex.g[0] - ex.y0[0]) >= 0 else -1.0
    plane = ex.rollout(np.array([0.0, start[2]]), np.array([sign * dist, goal[2]]), duration, samples)
    out = np.empty((samples, 3))
    out[:, :2] = start[:2][None, :] + (sign * plane[:, :1]) * direction[None, :]
    out[:, 2] = plane[:, 1]
    return out
