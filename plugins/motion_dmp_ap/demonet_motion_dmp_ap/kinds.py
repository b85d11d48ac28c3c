"""Motion kinds by affinity propagation over DMP features, online, with ids that never change.

Features of a motion (what makes two motions "the same kind"):

* its displacement (goal - start), in block units: direction and how far, and so the
  height it ends at relative to where it began;
* its shape: the DMP's own path (its rollout) at ``SHAPE_SAMPLES`` points evenly spaced *along
  the path* (by arc length), in the start->goal frame (translated to the start and rotated so
  that the displacement lies on the first axis, not rescaled), as the deviation from the
  straight line across. We first used the raw forcing weights here, as the paper's companion
  does; on tracked video they proved unstable: a few frames' difference in when a block starts
  to move changes the weights of one and the same motion by as much as those of different
  motions, because the forcing term absorbs the timing. Reading the rollout at fixed phases was
  stable on even-paced demonstrations but not under human timing (a hesitation, a slow start, a
  fast finish move the phases along the path); read by arc length, the shape is the path's
  geometry alone, whatever the speed along it;
* optionally its duration (weight 0 by default: a demonstrator's speed varies).

Similarity is the negative squared distance between features; scikit-learn's
``AffinityPropagation`` runs on it (``affinity="precomputed"``) with a fixed preference
``-radius**2``: a motion more than about ``radius`` away (in feature units) from every
other starts its own cluster. AP is re-run over the whole library when a motion
arrives, but kinds are never renamed: a motion already issued keeps its kind; a new
motion takes the kind that most of its AP cluster-mates hold, or a new kind when its
cluster holds no issued motion. The exemplar of a kind is the AP exemplar of the
cluster that holds most of its members when it belongs to that kind, else the kind's
medoid. A motion within half the radius of a member of a kind joins that kind at once (AP
would put it there too; skipping it keeps a library of a thousand motions cheap). When AP
does not converge (scikit-learn warns) the library falls back to the
nearest kind within ``radius`` (or a new kind) and records it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .dmp import DMP, rotation_between
from .libs import affinity_propagation


def canonical_frame(d: np.ndarray) -> np.ndarray:
    """Rotation taking the displacement ``d`` onto the first axis (identity for a null displacement)."""
    n = np.linalg.norm(d)
    dim = len(d)
    if n < 1e-9:
        return np.eye(dim)
    e1 = np.zeros(dim)
    e1[0] = 1.0
    if dim == 2:
        ang = -np.arctan2(d[1], d[0])
        c, s = np.cos(ang), np.sin(ang)
        return np.array([[c, -s], [s, c]])
    return rotation_between(d / n, e1)


SHAPE_SAMPLES = 8
ROLLOUT_SAMPLES = 120


def along_path(path: np.ndarray, n: int) -> np.ndarray:
    """``n`` points of ``path`` evenly spaced by arc length, its first and last included (the
    path's own samples when it has no length)."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if s[-1] < 1e-9:
        return path[np.linspace(0, len(path) - 1, n).round().astype(int)]
    q = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(q, s, path[:, k]) for k in range(path.shape[1])], axis=1)


def features(dmp: DMP, shape_weight: float = 1.0, time_weight: float = 0.0) -> np.ndarray:
    d = dmp.g - dmp.y0
    r = canonical_frame(d)
    path = along_path(dmp.rollout(samples=ROLLOUT_SAMPLES), SHAPE_SAMPLES + 2)[1:-1]
    local = (path - dmp.y0) @ r.T  # in the start->goal frame: first axis along the displacement
    across = local[:, 0] - np.linspace(0, 1, SHAPE_SAMPLES + 2)[1:-1] * np.linalg.norm(d)
    shape = np.concatenate([local[:, 1:].ravel(), 0.5 * across]) * (shape_weight / np.sqrt(SHAPE_SAMPLES))
    return np.concatenate([d, shape, [dmp.tau * time_weight]])


@dataclass
class Motion:
    demo: str
    index: int
    obj: str
    dmp: DMP
    feature: np.ndarray
    kind: str


@dataclass
class KindLibrary:
    radius: float = 0.5
    damping: float = 0.7
    max_iter: int = 400
    motions: list[Motion] = field(default_factory=list)
    exemplars: dict[str, int] = field(default_factory=dict)
    fallbacks: int = 0
    fast_joins: int = 0
    next_id: int = 1
    full_ap: int = 32  # up to this many motions AP runs over them all; beyond, the nearest-within-radius rule

    def kinds(self) -> list[str]:
        return sorted({m.kind for m in self.motions}, key=lambda k: int(k[1:]) if k[1:].isdigit() else 0)

    def add(self, motion: Motion) -> str:
        """Give ``motion`` a kind (joining one or starting one) and refresh the exemplars."""
        for old in self.motions:
            if (old.demo, old.index) == (motion.demo, motion.index):
                return old.kind  # the same motion again (a replay): same kind
        if self.motions:
            # a motion well inside a kind (within half the radius of one of its members) joins it
            # without re-running AP: AP would put it there too, and this keeps a large library cheap
            feats_old = np.stack([m.feature for m in self.motions])
            d = np.sqrt(((feats_old - motion.feature[None, :]) ** 2).sum(axis=1))
            i = int(np.argmin(d))
            if d[i] < 0.5 * self.radius:
                motion.kind = self.motions[i].kind
                self.motions.append(motion)
                self.fast_joins += 1
                return motion.kind
        if len(self.motions) >= self.full_ap:
            return self._add_local(motion, d)
        self.motions.append(motion)
        feats = np.stack([m.feature for m in self.motions])
        labels, centres = self._cluster(feats)
        n = len(self.motions) - 1
        if labels is None:
            self.fallbacks += 1
            motion.kind = self._nearest(feats) or self._new_kind()
        else:
            mates = [self.motions[i].kind for i in np.flatnonzero(labels == labels[n]) if i != n]
            motion.kind = max(set(mates), key=lambda k: (mates.count(k), -int(k[1:]))) if mates else self._new_kind()
        self._exemplars(feats, labels, centres)
        return motion.kind

    def _add_local(self, motion: Motion, d: np.ndarray) -> str:
        """A large library: the new motion joins the kind of its nearest motion when that is within the
        preference radius — where affinity propagation with that preference puts a point next to a cluster
        — else it starts a kind. O(library) distances, no AP: its cost would grow with the library (AP over
        the whole library took 118 ms at 400 motions; over 64 neighbours still 8 ms). Kinds and exemplars
        already given stay."""
        i = int(np.argmin(d))
        self.motions.append(motion)
        motion.kind = self.motions[i].kind if d[i] <= self.radius else self._new_kind()
        self.exemplars.setdefault(motion.kind, len(self.motions) - 1)
        return motion.kind

    def _cluster(self, feats: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
        if len(feats) == 1:
            return np.zeros(1, int), np.zeros(1, int)
        d2 = ((feats[:, None, :] - feats[None, :, :]) ** 2).sum(-1)
        sim = -d2
        # Near-identical motions make AP's messages symmetric, and it then keeps both (or neither) as
        # exemplars. A preference that falls slightly with arrival order breaks the tie in favour of the
        # older motion, which also keeps exemplars stable as motions arrive.
        n = len(feats)
        preference = -self.radius ** 2 * (1.0 + 0.05 * np.arange(n) / n)
        centres, labels, converged = affinity_propagation(sim, preference, damping=self.damping,
                                                          max_iter=self.max_iter, convergence_iter=30)
        if not converged or (labels < 0).any() or len(centres) == 0:
            return None, None
        return labels, centres

    def _nearest(self, feats: np.ndarray) -> str | None:
        n = len(feats) - 1
        if n == 0:
            return None
        dist = np.sqrt(((feats[:n] - feats[n]) ** 2).sum(-1))
        i = int(np.argmin(dist))
        return self.motions[i].kind if dist[i] <= self.radius else None

    def _new_kind(self) -> str:
        k = f"m{self.next_id}"
        self.next_id += 1
        return k

    def _exemplars(self, feats: np.ndarray, labels: np.ndarray | None, centres: np.ndarray | None) -> None:
        self.exemplars = {}
        for kind in self.kinds():
            members = [i for i, m in enumerate(self.motions) if m.kind == kind]
            chosen = None
            if labels is not None and centres is not None:
                counts = np.bincount(labels[members], minlength=len(centres))
                c = int(centres[int(np.argmax(counts))])
                if self.motions[c].kind == kind:
                    chosen = c
            if chosen is None:  # the medoid of the kind
                sub = feats[members]
                cost = ((sub[:, None, :] - sub[None, :, :]) ** 2).sum(-1).sum(1)
                chosen = members[int(np.argmin(cost))]
            self.exemplars[kind] = chosen

    def exemplar(self, kind: str) -> Motion:
        if kind not in self.exemplars:
            raise KeyError(f"motion kind {kind!r} is not in the motion library (kinds: {', '.join(self.kinds())})")
        return self.motions[self.exemplars[kind]]
