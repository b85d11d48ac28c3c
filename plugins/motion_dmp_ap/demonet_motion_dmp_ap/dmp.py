"""Discrete dynamic movement primitives (Ijspeert et al. 2013) with the goal fix of
Pastor et al. (2009) / Hoffmann et al. (2009), one transformation system per dimension
and a shared canonical system.

Transformation system (Hoffmann form), per dimension, ``z = tau * dy/dt``::

    tau dz/dt = K (g - y) - D z - K (g - y0) s + K f(s)
    tau ds/dt = -alpha_s s,            f(s) = sum_i psi_i(s) w_i s / sum_i psi_i(s)

The forcing term is *not* multiplied by ``(g - y0)``, so a dimension whose start and
goal coincide (a block carried along the table ends at the height it started) does
not blow its weights up (pydmps issue #5). To keep the motion's shape when it is
generated between a new start and goal, the forcing term is mapped by the similarity
transform that takes the demonstrated start->goal vector onto the new one (rotation, or
in the image plane the mirror image when that keeps "up" up, and a uniform scale of the
whole vector, not a per-dimension ratio): the rollout is then
the demonstration's shape between the new endpoints (movement_primitives issue #29's
miss does not happen). When either vector is (nearly) zero, only translation applies.

Fitting: the demonstration is smoothed and differentiated with a Savitzky-Golay filter
(degree 5 over ~15 % of the samples, at least 7), which differentiates a polynomial
window instead of raw samples, so tracking noise does not swamp the second derivative;
the forcing-term target is then fitted by ridge-regularised least squares, all
dimensions at once. Rollout integrates the (linear, given s(t)) system exactly with a
first-order hold: the error of ``y - y0`` is a zero-state LTI response (SciPy's FOH discretisation and
filter, written out in numpy: see below).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from . import libs


# The rollout's two signal-processing steps below are SciPy's (cont2discrete with method="foh", lfilter),
# written out in numpy: a robot generates motions from a learned library without importing scipy.signal
# (~1 s). A test checks each against SciPy. The fit's smoothing is SciPy's Savitzky-Golay (smooth, below),
# imported as a learning stage starts, in its own process or a helper's (libs).


def _expm(m: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring of a Taylor series (small matrices, double precision)."""
    norm = np.abs(m).sum(axis=1).max()
    k = max(0, int(np.ceil(np.log2(norm))) + 1) if norm > 0.5 else 0
    a = m / (2.0 ** k)
    out = np.eye(len(m))
    term = np.eye(len(m))
    for i in range(1, 20):
        term = term @ a / i
        out = out + term
    for _ in range(k):
        out = out @ out
    return out


def foh_filter(num: list[float], den: list[float], dt: float) -> tuple[np.ndarray, np.ndarray]:
    """The discrete transfer function (b, a) of a continuous one under a first-order hold
    (scipy.signal.cont2discrete(..., method="foh"))."""
    den = np.asarray(den, float) / den[0]
    num = np.asarray(num, float) / float(np.asarray(den)[0])
    n = len(den) - 1
    num = np.concatenate([np.zeros(n + 1 - len(num)), num])
    # controllable canonical form (scipy.signal.tf2ss)
    a = np.zeros((n, n))
    a[0, :] = -den[1:]
    a[1:, :-1] = np.eye(n - 1)
    b = np.zeros((n, 1))
    b[0, 0] = 1.0
    c = (num[1:] - num[0] * den[1:]).reshape(1, n)
    d = num[0]
    em = np.zeros((n + 2, n + 2))
    em[:n, :n] = a * dt
    em[:n, n:n + 1] = b * dt
    em[n, n + 1] = 1.0
    ms = _expm(em)
    ad, ms12, ms13 = ms[:n, :n], ms[:n, n:n + 1], ms[:n, n + 1:]
    bd = ms12 - ms13 + ad @ ms13
    dd = d + (c @ ms13)[0, 0]
    # back to a transfer function (scipy.signal.ss2tf)
    den_d = np.poly(ad)
    num_d = np.poly(ad - bd @ c) + (dd - 1.0) * den_d
    return np.real(num_d), np.real(den_d)


@lru_cache(maxsize=256)
def _impulse(b: tuple[float, ...], a: tuple[float, ...], n: int) -> np.ndarray:
    h = np.zeros(n)
    x = [0.0] * len(a)
    y = [0.0] * len(a)
    for k in range(n):
        x = [1.0 if k == 0 else 0.0] + x[:-1]
        v = sum(bi * xi for bi, xi in zip(b, x)) - sum(ai * yi for ai, yi in zip(a[1:], y[:-1]))
        y = [v / a[0]] + y[:-1]
        h[k] = y[0]
    return h


def lfilter(b: np.ndarray, a: np.ndarray, u: np.ndarray) -> np.ndarray:
    """scipy.signal.lfilter(b, a, u, axis=0) from rest: the impulse response convolved (exact, linear)."""
    n = len(u)
    h = _impulse(tuple(float(v) for v in b), tuple(float(v) for v in a), n)
    return np.stack([np.convolve(u[:, j], h)[:n] for j in range(u.shape[1])], axis=1)


ALPHA_S = float(np.log(100.0))  # s(tau) = 0.01


@lru_cache(maxsize=64)
def _basis(n: int) -> tuple[np.ndarray, np.ndarray]:
    centres = np.exp(-ALPHA_S * np.linspace(0.0, 1.0, n))
    diffs = np.diff(centres)
    widths = np.empty(n)
    widths[:-1] = 1.0 / (diffs ** 2)
    widths[-1] = widths[-2]
    return centres, widths * 1.5


def _features(s: np.ndarray, n: int) -> np.ndarray:
    c, h = _basis(n)
    psi = np.exp(-h[None, :] * (s[:, None] - c[None, :]) ** 2)
    return psi * s[:, None] / (psi.sum(axis=1, keepdims=True) + 1e-12)


@lru_cache(maxsize=256)
def _filter(k: float, d: float, tau: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    # e'' = (-K e - D tau e' + u) / tau^2 :  E/U = (1/tau^2) / (s^2 + D/tau s + K/tau^2)
    num = [1.0 / tau ** 2]
    den = [1.0, d / tau, k / tau ** 2]
    b, a = foh_filter(num, den, dt)
    return np.ravel(b), np.ravel(a)


def smooth(y: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Savitzky-Golay position, velocity and acceleration of ``y`` (T x D)."""
    t = len(y)
    win = max(7, int(0.15 * t) | 1)
    win = min(win, t if t % 2 else t - 1)
    order = min(5, win - 2)
    ys, yd, ydd = (libs.savgol_filter(y, win, order, deriv=k, delta=dt) for k in (0, 1, 2))
    return ys, yd, ydd


def frame_transform(d_old: np.ndarray, d_new: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """The similarity transform (rotation x uniform scale) taking ``d_old`` onto ``d_new``."""
    dim = len(d_old)
    n_old, n_new = np.linalg.norm(d_old), np.linalg.norm(d_new)
    if n_old < eps or n_new < eps:
        return np.eye(dim)
    scale = n_new / n_old
    a, b = d_old / n_old, d_new / n_new
    if dim == 1:
        return np.array([[d_new[0] / d_old[0]]])
    if dim == 2:
        # a rotation, or a mirror image: whichever keeps "up" (the last axis) up. A motion that
        # lifts a block on the way left->right must still lift it when generated right->left.
        ang = np.arctan2(b[1], b[0]) - np.arctan2(a[1], a[0])
        c, s = np.cos(ang), np.sin(ang)
        rot = np.array([[c, -s], [s, c]])
        axis = (a + b) / (np.linalg.norm(a + b) or 1.0) if np.linalg.norm(a + b) > 1e-9 else np.array([-a[1], a[0]])
        mirror = 2 * np.outer(axis, axis) - np.eye(2)  # reflection about the bisector of a and b
        best = rot if rot[1, 1] >= mirror[1, 1] else mirror
        return scale * best
    return scale * rotation_between(a, b)


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The minimal rotation taking unit vector ``a`` onto unit vector ``b`` (any dimension >= 2)."""
    dim = len(a)
    c = float(np.clip(a @ b, -1.0, 1.0))
    v = b - c * a
    nv = np.linalg.norm(v)
    if nv < 1e-12:
        if c > 0:
            return np.eye(dim)
        # opposite: rotate by pi in a plane holding a
        other = np.eye(dim)[np.argmin(np.abs(a))]
        u = other - (other @ a) * a
        u /= np.linalg.norm(u)
        return np.eye(dim) - 2 * np.outer(a, a) - 2 * np.outer(u, u)
    u = v / nv
    s = nv
    # rotation in the plane (a, u) by the angle between a and b
    return (np.eye(dim) + s * (np.outer(u, a) - np.outer(a, u))
            + (c - 1.0) * (np.outer(a, a) + np.outer(u, u)))


@dataclass
class DMP:
    """A fitted DMP: weights ``w`` (n_basis x D), start ``y0``, goal ``g``, duration ``tau``."""

    w: np.ndarray
    y0: np.ndarray
    g: np.ndarray
    tau: float
    samples: int
    k: float = 150.0

    @property
    def d(self) -> float:
        return 2.0 * np.sqrt(self.k)  # critically damped

    @property
    def n_basis(self) -> int:
        return self.w.shape[0]

    @classmethod
    def fit(cls, y: np.ndarray, duration: float, n_basis: int = 20, k: float = 150.0,
            ridge: float = 1e-6, smoothing: bool = True) -> "DMP":
        y = np.asarray(y, dtype=float)
        if y.ndim == 1:
            y = y[:, None]
        t = len(y)
        if t < 8:
            raise ValueError(f"a DMP needs at least 8 samples of a motion, got {t}")
        if duration <= 0:
            raise ValueError("a motion's duration must be positive")
        dt = duration / (t - 1)
        if smoothing:
            ys, yd, ydd = smooth(y, dt)
        else:
            ys, yd, ydd = y, np.gradient(y, dt, axis=0), np.gradient(np.gradient(y, dt, axis=0), dt, axis=0)
        y0, g = ys[0].copy(), ys[-1].copy()
        tau = duration
        d = 2.0 * np.sqrt(k)
        s = np.exp(-ALPHA_S * np.linspace(0.0, 1.0, t))
        e = ys - y0
        f_target = (tau ** 2 * ydd + d * tau * yd + k * e) / k - (g - y0)[None, :] * (1.0 - s)[:, None]
        phi = _features(s, n_basis)
        a = phi.T @ phi + ridge * np.eye(n_basis)
        w = np.linalg.solve(a, phi.T @ f_target)
        return cls(w=w, y0=y0, g=g, tau=tau, samples=t, k=k)

    def rollout(self, start: np.ndarray | None = None, goal: np.ndarray | None = None,
                duration: float | None = None, samples: int | None = None) -> np.ndarray:
        """The motion from ``start`` to ``goal`` (default: the demonstration's) over ``duration``."""
        y0 = self.y0 if start is None else np.asarray(start, float)
        g = self.g if goal is None else np.asarray(goal, float)
        tau = self.tau if duration is None else float(duration)
        n = self.samples if samples is None else int(samples)
        m = frame_transform(self.g - self.y0, g - y0)
        w = self.w @ m.T
        s = np.exp(-ALPHA_S * np.linspace(0.0, 1.0, n))
        f = _features(s, self.n_basis) @ w
        u = self.k * ((g - y0)[None, :] * (1.0 - s)[:, None] + f)
        dt = tau / (n - 1)
        b, a = _filter(self.k, self.d, tau, dt)
        e = lfilter(b, a, u)
        return y0[None, :] + e

    def to_json(self) -> dict:
        return {"w": self.w.tolist(), "y0": self.y0.tolist(), "g": self.g.tolist(), "tau": self.tau,
                "samples": self.samples, "k": self.k}

    @classmethod
    def from_json(cls, doc: dict) -> "DMP":
        return cls(w=np.asarray(doc["w"], float), y0=np.asarray(doc["y0"], float), g=np.asarray(doc["g"], float),
                   tau=float(doc["tau"]), samples=int(doc["samples"]), k=float(doc.get("k", 150.0)))


def minimum_jerk(start: np.ndarray, goal: np.ndarray, samples: int) -> np.ndarray:
    x = np.linspace(0.0, 1.0, samples)[:, None]
    return np.asarray(start)[None, :] + (np.asarray(goal) - np.asarray(start))[None, :] * (
        10 * x ** 3 - 15 * x ** 4 + 6 * x ** 5)
