"""Affinity propagation (Frey & Dueck 2007) on a precomputed similarity matrix.

This is scikit-learn's algorithm (``sklearn.cluster.AffinityPropagation``, 1.x) step for
step, the same damping, noise (``RandomState(random_state)``), convergence rule and
exemplar refinement, so it gives the same clusters; a test compares the two on many
inputs. It is here and not imported because importing scikit-learn takes ~1.4 s, more than
learning a whole 10 s demonstration (``demonet learn`` must take at most 0.2x the video).
"""

from __future__ import annotations

import numpy as np


def affinity_propagation(similarity: np.ndarray, preference: np.ndarray | float, *, damping: float = 0.5,
                         max_iter: int = 200, convergence_iter: int = 15, random_state: int = 0
                         ) -> tuple[np.ndarray, np.ndarray, bool]:
    """(exemplar indices, labels, converged). Labels are -1 and exemplars empty when none emerge."""
    s = np.array(similarity, dtype=float)
    n = s.shape[0]
    pref = np.broadcast_to(np.asarray(preference, float), (n,))
    if n == 1 or (np.all(s[~np.eye(n, dtype=bool)] == s[~np.eye(n, dtype=bool)][0]) and np.all(pref == pref[0])):
        # all similarities and preferences equal: every sample its own exemplar, or one for all
        if pref[0] > s.flat[n - 1]:
            return np.arange(n), np.arange(n), True
        return np.array([0]), np.zeros(n, int), True
    s.flat[:: n + 1] = pref
    a = np.zeros((n, n))
    r = np.zeros((n, n))
    tmp = np.zeros((n, n))
    rng = np.random.RandomState(random_state)
    s += (np.finfo(s.dtype).eps * s + np.finfo(s.dtype).tiny * 100) * rng.standard_normal(size=(n, n))
    e = np.zeros((n, convergence_iter))
    ind = np.arange(n)
    converged = False
    exemplars = np.zeros(n, bool)
    for it in range(max_iter):
        np.add(a, s, tmp)
        best = np.argmax(tmp, axis=1)
        y = tmp[ind, best]
        tmp[ind, best] = -np.inf
        y2 = np.max(tmp, axis=1)
        np.subtract(s, y[:, None], tmp)
        tmp[ind, best] = s[ind, best] - y2
        tmp *= 1 - damping
        r *= damping
        r += tmp
        np.maximum(r, 0, out=tmp)
        tmp.flat[:: n + 1] = r.flat[:: n + 1]
        tmp -= np.sum(tmp, axis=0)
        da = np.diag(tmp).copy()
        tmp.clip(0, np.inf, tmp)
        tmp.flat[:: n + 1] = da
        tmp *= 1 - damping
        a *= damping
        a -= tmp
        exemplars = (np.diag(a) + np.diag(r)) > 0
        e[:, it % convergence_iter] = exemplars
        k = int(np.sum(exemplars))
        if it >= convergence_iter:
            se = np.sum(e, axis=1)
            unconverged = np.sum((se == convergence_iter) + (se == 0)) != n
            if not unconverged and k > 0:
                converged = True
                break
    idx = np.flatnonzero(exemplars)
    k = idx.size
    if k == 0:
        return np.array([], int), np.full(n, -1), False
    c = np.argmax(s[:, idx], axis=1)
    c[idx] = np.arange(k)
    for j in range(k):
        members = np.asarray(c == j).nonzero()[0]
        idx[j] = members[np.argmax(np.sum(s[members[:, None], members], axis=0))]
    c = np.argmax(s[:, idx], axis=1)
    c[idx] = np.arange(k)
    labels = idx[c]
    centres = np.unique(labels)
    return centres, np.searchsorted(centres, labels), converged
