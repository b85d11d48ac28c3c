"""Segmenting blocks from a frame by what they are in the scene, not by fixed colour thresholds.

First the frame's colour is made constant: a webcam's white balance and exposure drift, so every
frame is white-balanced on its own background (grey world on the median of each channel; the
blocks are a small part of the picture). Then the *scene's background* is modelled from the frame
itself: a median (in YCrCb: luma and two chroma channels) over a window far wider than a block (the table, the wall, their edge and
their tint, a wooden table's orange included). A block is a compact region whose chroma stands out
from the background around it (Cr/Cb distance; muted paint of saturation ~0.3 still does, grey
clutter, shadows and grain do not); the threshold follows the frame's own chroma noise.

*The demonstrator is whatever reaches in from outside*: the regions that differ from the background
(in chroma or in lightness: a white, grey or black robot arm too) and touch the frame's border,
and, in a video (:class:`Segmenter`), a region that moves on from where the demonstrator was in the
frame before. Whatever its colour (skin of any tone, a red glove), a region of it is flagged
(``Blob.mover``) and never becomes a block; a block the demonstrator holds is flagged too, and is
still tracked by its colour.

The hue histogram of the block pixels is split into modes; each pixel joins the nearest mode
within 8 hue steps (where two blocks meet, compression mixes their colours into neither); the
connected regions of one mode are one block (a hand across its middle splits it in two; the pieces
are merged when they lie within a block of each other), apart from a region of the demonstrator's.
Frames wider than 400 pixels are segmented at half or a quarter of their size (200-480 pixels wide)
and the results scaled back.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

SAT_MIN = 66  # 0.26: paint as muted as ~0.3 is colour; grey clutter (a mug, cardboard: <= 0.24) is not
VAL_MIN = 0.3  # of the background's median brightness: darker pixels carry no reliable colour
CHROMA_MIN = 11.0  # chroma distance from the background (Cr, Cb units of 0..255) a block's colour stands out by
LIGHT_MIN = 22.0  # luma distance (0..255) that makes a grey thing (a robot arm) stand out
MOVER_MEMORY = 60  # frames a part of the demonstrator stays it apart from the border (2 s at 30 fps)
TINY = 64  # width of the image the background is modelled on; its median window is ~0.4 of that
KERNEL3 = np.ones((3, 3), np.uint8)


@dataclass
class Blob:
    """A coloured region: a block, or a part of the demonstrator (``mover`` > 0.5).

    ``hue``: OpenCV hue, 0..180 (degrees / 2), white-balanced; ``lab``: mean chroma (a, b) in Lab
    scaled to about -1..1 (a/128, b/128); ``bbox`` x, y, w, h and ``centroid`` in pixels of the
    frame; ``area`` in pixels; ``base_width``/``base_centre``: the width and middle of the region's
    lowest rows (a block's front face's bottom edge, no side face); ``mover``: the fraction of its
    pixels in the demonstrator's region."""

    hue: float
    lab: tuple[float, float]
    bbox: tuple[float, float, float, float]
    area: float
    centroid: tuple[float, float]
    base_width: float = 0.0
    base_centre: float = 0.0
    mover: float = 0.0
    crcb: tuple[float, float] = (128.0, 128.0)  # its inside's mean chroma in YCrCb (the segmentation's space)

    @property
    def bottom(self) -> float:
        return self.bbox[1] + self.bbox[3]


@dataclass
class Rejected:
    """A region that is not a block, and why (for ``demonet look``)."""

    bbox: tuple[float, float, float, float]
    reason: str  # "demonstrator", "too small", "too grey"
    hue: float | None = None


@dataclass
class Scene:
    """What one frame's segmentation saw besides the blobs: the demonstrator's region (pixels of the
    segmented image, ``scale`` times smaller than the frame) and the regions rejected."""

    mover: np.ndarray | None = None
    mover_half: np.ndarray | None = None  # the same at half the resolution, where it is found
    ycc: np.ndarray | None = None  # the frame as segmented (YCrCb)
    age: np.ndarray | None = None  # frames since each pixel of the demonstrator's was last at the border or moving
    scale: int = 1
    rejected: list[Rejected] = field(default_factory=list)
    boxes: list[tuple[float, float, float, float]] | None = None  # mover_boxes, when _segment knew them

    def mover_boxes(self) -> list[tuple[float, float, float, float]]:
        if self.boxes is not None:
            return self.boxes
        if self.mover is None or not self.mover.any():
            return []
        n, _, stats, _ = cv2.connectedComponentsWithStats(self.mover, connectivity=8)
        k = self.scale
        return [tuple(float(v) * k for v in stats[j][:4]) for j in range(1, n)
                if stats[j, cv2.CC_STAT_AREA] >= 0.001 * self.mover.size]


def grid_box(box: tuple[float, float, float, float], k: int) -> tuple[int, int, int, int]:
    """A box (x, y, w, h in frame pixels) on a mask ``k`` times smaller: (x0, y0, x1, y1), every cell it
    touches."""
    return (int(box[0] // k), int(box[1] // k), int(-(-(box[0] + box[2]) // k)), int(-(-(box[1] + box[3]) // k)))


def white_balance(bgr: np.ndarray) -> tuple[np.ndarray, float]:
    """The frame white-balanced on its background (grey world on per-channel medians), and the
    background's median brightness."""
    sample = bgr[::8, ::8].reshape(-1, 3)
    med = np.partition(sample, len(sample) // 2, axis=0)[len(sample) // 2].astype(np.float64) + 1.0
    gains = np.clip(med.mean() / med, 0.6, 1.7)  # always applied: a muted colour's hue moves with 2 % of gain
    lut = np.clip(np.arange(256)[:, None] * gains[None, :], 0, 255).astype(np.uint8).reshape(256, 1, 3)
    return cv2.LUT(bgr, lut), float(med.mean())  # one pass: a per-channel table


def _background(ycc: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scene without its small things: a median of the frame (luma and chroma, YCrCb) over a window
    ~2.5 blocks and more wide (blocks, even a stack of three, are less than half of any window), on a tiny
    copy; how much the background itself changes around each pixel (its chroma, its lightness: two
    channels), where its edges (the table's far edge against the wall) lie, which the tiny copy cannot
    place to the pixel, spread two tiny pixels either side, at half resolution (what the demonstrator's
    region is found on); and the tiny background itself."""
    sh, sw = ycc.shape[:2]
    th = max(8, int(round(sh * TINY / sw)))
    tiny = cv2.medianBlur(cv2.resize(ycc, (TINY, th), interpolation=cv2.INTER_AREA), int(TINY * 0.4) | 1)
    rng = cv2.morphologyEx(tiny, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8))

    def steps(r: np.ndarray, size: tuple[int, int]) -> np.ndarray:
        r = r.astype(np.float32)
        return cv2.resize(cv2.merge([cv2.magnitude(r[:, :, 1], r[:, :, 2]), r[:, :, 0]]), size,
                          interpolation=cv2.INTER_LINEAR)

    wide = steps(cv2.dilate(rng, np.ones((5, 5), np.uint8)), (sw // 2, sh // 2))
    return cv2.resize(tiny, (sw, sh), interpolation=cv2.INTER_LINEAR), wide, tiny


class Segmenter:
    """Segmentation of a video's frames, one after another: the demonstrator's region carries over from
    frame to frame (a part of it that no longer touches the border, but moves on from where it was,
    is still the demonstrator), and ``shift`` registers each frame on the first one's background."""

    def __init__(self, min_area_frac: float = 0.0006):
        self.min_area_frac = min_area_frac
        self.prev_mover: np.ndarray | None = None
        self.ref_grey: np.ndarray | None = None
        self._grey: np.ndarray | None = None
        self._scale = 1
        self._shift: tuple[float, float] | None | bool = None
        self._first: _First | None = None  # the video's first frame (YCrCb): what has come in since
        self._pending: list[tuple] = []  # (frame, first, its ticket, the worker) begun ahead
        self._announced: list[np.ndarray] = []  # the last frames prefetch was told of (each waited its turn)
        self._since = 0.0  # when the frame before began
        self._way: str | None = None  # how its front was had: "ahead" (the worker), "here" (not wanted), None
        self.scene = Scene()

    def prefetch(self, bgr: np.ndarray) -> None:
        """The frame that comes next (``bgr``, the very array ``__call__`` will be given): its segmentation's
        part that depends on it alone is begun in a worker process (:mod:`.ahead`), so that it runs while
        this process works on the frame before. A hint only: ``__call__`` gives the same blobs whether or
        not it came."""
        worker = _worker()
        self._announced = self._announced[-1:] + [bgr]
        self._drop([p for p in self._pending if not any(p[0] is a for a in self._announced)])  # (never came)
        if not worker.wanted():
            return  # (segmented here on its turn: the faster way on this machine now)
        ticket = worker.submit(bgr, self.min_area_frac, self._first)
        if ticket is None:
            return  # (no worker yet, or none to be had: the frame is segmented here on its turn)
        if len(self._pending) >= 2:
            self._drop(self._pending[:1])
        self._pending.append((bgr, self._first, ticket, worker))

    def _drop(self, entries: list) -> None:
        """Give pending fronts up (a ticket of another worker than this process's, a forked child's parent's,
        is only forgotten: it means nothing to this one's)."""
        for entry in entries:
            if entry[3] is _worker():
                entry[3].discard(entry[2])
            self._pending.remove(entry)

    def forget(self) -> None:
        """Give up every front begun ahead (a segmenter replaced: a new video)."""
        self._drop(list(self._pending))

    def __call__(self, bgr: np.ndarray, debug: bool = False) -> list[Blob]:
        # (the first frame has no reference: nothing has come in yet, as compared with itself)
        front = None
        now, announced = time.perf_counter(), any(a is bgr for a in self._announced)
        if announced and self._way is not None:  # the frame before went through while this one waited
            _worker().timed(now - self._since, self._way)
        self._since, self._way = now, None
        mine = next((p for p in self._pending if p[0] is bgr), None)
        if mine is not None:
            self._drop(self._pending[:self._pending.index(mine)])  # (begun for frames that never came)
            self._pending.remove(mine)
            _, first, ticket, worker = mine
            if worker is not _worker():
                pass  # (a forked child's parent's: not this process's worker)
            elif first is self._first:
                fields = worker.result(ticket)
                if fields is not None:
                    shape = fields.pop("grey_shape", None)
                    front = _Front(**fields)
                    front.grey = np.zeros(shape, np.uint8) if front.ycc is None else front.ycc[:, :, 0]
                    self._way = "ahead"
                    worker.served()
            else:
                worker.discard(ticket)
        if front is None:  # (none begun, or begun before the first frame was known)
            front = _front(bgr, self.min_area_frac, self._first)
            if announced:
                _worker().unserved()
                if not _worker().wanted():  # (segmented here by choice: timed so)
                    self._way = "here"
        blobs, self.scene, grey = _back(front, self.prev_mover, self._first, debug, self.scene.age)
        if self.scene.ycc is None:  # too small a frame to segment: nothing to carry or register on
            return blobs
        self.prev_mover = self.scene.mover_half
        if self._first is None or self._first.of.shape != self.scene.ycc.shape:
            self._first = _first_frame(self.scene.ycc)  # the first frame (or the first at a new size)
            self.ref_grey = None
        self._grey, self._scale, self._shift = grey, self.scene.scale, False
        if self.ref_grey is None:
            self.ref_grey = self._small(grey, self.scene.mover)
            self.window = cv2.createHanningWindow(self.ref_grey.shape[::-1], cv2.CV_32F)
        return blobs

    def release(self, box: tuple[float, float, float, float]) -> None:
        """The demonstrator's region in ``box`` (frame pixels, one of ``scene.mover_boxes()``) is not the
        demonstrator's after all (what it left behind: the blocks it put down): it is not carried over to
        the next frame, nor shown."""
        sc = self.scene
        if sc.mover_half is None:
            return
        x0, y0, x1, y1 = grid_box(box, 2 * sc.scale)
        sc.mover_half = sc.mover_half.copy()
        sc.mover_half[y0:y1, x0:x1] = 0
        self.prev_mover = sc.mover_half
        if sc.mover is not None:  # (twice the half-size mask's)
            sc.mover = sc.mover.copy()
            sc.mover[2 * y0:2 * y1, 2 * x0:2 * x1] = 0
        sc.boxes = [b for b in sc.mover_boxes() if tuple(b) != tuple(box)]

    @staticmethod
    def _small(grey: np.ndarray, mover: np.ndarray | None) -> np.ndarray:
        g = np.float32(cv2.resize(grey, (grey.shape[1] // 2, grey.shape[0] // 2), interpolation=cv2.INTER_AREA))
        if mover is not None and mover.any():  # where the demonstrator is: no background to register on
            m = cv2.resize(mover, g.shape[::-1], interpolation=cv2.INTER_NEAREST) > 0
            g[m] = float(np.median(g[~m])) if (~m).any() else 0.0
        return g

    @property
    def shift(self) -> tuple[float, float] | None:
        """The camera's shift since the first frame, measured on the whole background (phase correlation:
        the still scene outweighs the demonstrator, whose region is masked out), in the frame's pixels;
        None when the match is weak. Measured only when asked (the tracker asks when too few blocks rest)."""
        if self._shift is False:
            g = self._small(self._grey, self.scene.mover)
            if g.shape != self.ref_grey.shape:
                self._shift = None
            else:
                (dx, dy), response = cv2.phaseCorrelate(self.ref_grey, g, self.window)
                k = 2 * self._scale
                self._shift = (float(dx) * k, float(dy) * k) if response > 0.2 else None
        return self._shift


def _worker():
    """This process's worker (:func:`.ahead.ahead`), imported when first asked for: the worker process loads
    this file alone, outside the package."""
    from .ahead import ahead

    return ahead()


def _three_channels(img: np.ndarray) -> np.ndarray:
    """A BGR frame of any OpenCV layout (grey, BGRA) as three channels."""
    if img.ndim == 2:
        return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    if img.shape[2] == 4:
        return cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    return img


def segment(bgr: np.ndarray, min_area_frac: float = 0.0006) -> list[Blob]:
    """The blobs of one still picture (the demonstrator: what touches the border)."""
    return _segment(bgr, min_area_frac)[0]


def segment_scene(bgr: np.ndarray, min_area_frac: float = 0.0006) -> tuple[list[Blob], Scene]:
    """The blobs of one still picture and what else it showed (the demonstrator, the rejected regions)."""
    blobs, scene, _ = _segment(bgr, min_area_frac, debug=True)
    return blobs, scene


@dataclass
class _First:
    """What each frame is compared with of the video's first frame (``of``), worked out once: the first frame
    at half the segmented size, its range within 3 pixels (``lo``..``hi``), its luma sampled (+1) for the
    exposure's ratio, and the luma change that counts as something come in."""

    of: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    luma: np.ndarray
    since_min: float


def _first_frame(first_ycc: np.ndarray) -> _First:
    sh, sw = first_ycc.shape[:2]
    y0 = cv2.resize(first_ycc, (sw // 2, sh // 2), interpolation=cv2.INTER_AREA)
    k7 = np.ones((7, 7), np.uint8)
    return _First(of=first_ycc, lo=cv2.erode(y0, k7), hi=cv2.dilate(y0, k7),
                  luma=y0[::4, ::4, 0].astype(np.float32) + 1.0, since_min=max(25.0, 0.12 * _median(y0[::4, ::4, 0])))


@dataclass
class _Mode:
    """One hue mode's pixels in a frame (its own box only), labelled: what a block of that colour is made of."""

    mode: float
    rx0: int
    ry0: int
    m: np.ndarray
    nm: int
    mcc: np.ndarray
    mstats: np.ndarray
    cents: np.ndarray
    typical: float
    parts: list[int]


@dataclass
class _Front:
    """What a frame's segmentation finds from the frame alone (and the video's first frame): the part that does
    not depend on the frames before it, so it may be worked out ahead of them (``Segmenter.prefetch``)."""

    scale: int
    small: np.ndarray | None = None
    ycc: np.ndarray | None = None
    grey: np.ndarray | None = None
    tiny: np.ndarray | None = None
    c_min: float = 0.0
    hue: np.ndarray | None = None
    sat: np.ndarray | None = None
    colour_half: np.ndarray | None = None
    fg: np.ndarray | None = None
    n: int = 0
    cc: np.ndarray | None = None
    stats: np.ndarray | None = None
    movers: np.ndarray | None = None
    min_area: float = 0.0
    enough: bool = False  # enough colour for a block at all
    hues: list[float] = field(default_factory=list)  # the hue modes
    labels: np.ndarray | None = None  # each pixel's mode (+1), 0 for none


def _segment(bgr: np.ndarray, min_area_frac: float, prev_mover: np.ndarray | None = None,
             first: _First | None = None, debug: bool = False, prev_age: np.ndarray | None = None
             ) -> tuple[list[Blob], Scene, np.ndarray]:
    """One frame's blobs. ``first``: the video's first frame (YCrCb, ``first.of``) as each frame is compared
    with it (None for a still picture, which has no demonstrator: only what has changed since the first frame
    and touches the border is); ``prev_mover``/``prev_age``: the demonstrator's region in the frame before,
    and its age."""
    return _back(_front(bgr, min_area_frac, first), prev_mover, first, debug, prev_age)


def _front(bgr: np.ndarray, min_area_frac: float, first: _First | None = None) -> _Front:
    """The part of a frame's segmentation that depends on the frame alone (and the video's first frame)."""
    bgr = _three_channels(bgr)
    h, w = bgr.shape[:2]
    scale = 1 if w <= 400 else 2 if w <= 960 else 4  # blocks are a few % of the width: ~320 px wide is plenty
    if h // scale < 16 or w // scale < 16:
        return _Front(scale=scale, grey=np.zeros((max(1, h // scale), max(1, w // scale)), np.uint8))
    small = cv2.resize(bgr, (w // scale, h // scale), interpolation=cv2.INTER_AREA) if scale > 1 else bgr
    small, background = white_balance(small)
    ycc = cv2.cvtColor(small, cv2.COLOR_BGR2YCrCb)  # luma and two chroma channels (a linear map: cheap)
    grey = ycc[:, :, 0]
    bg, wide, tiny = _background(ycc)
    dl, dr, db = cv2.split(cv2.absdiff(ycc, bg))  # how far each pixel is from the background, per channel
    chroma = cv2.magnitude(np.float32(dr), np.float32(db))
    light = np.float32(dl)
    # the frame's own noise sets the floor: most pixels are background
    c_min = max(CHROMA_MIN, 4.0 * _median(chroma[::8, ::8]))
    l_min = max(LIGHT_MIN, 4.0 * _median(light[::8, ::8]))
    vmin = max(20, int(VAL_MIN * background))
    hsv = cv2.cvtColor(small, cv2.COLOR_BGR2HSV)
    # (where the small model misplaces the table's far edge, a strip of wall read against the table stands
    # out too: it is not saturated, so neither the floor nor a block's own saturation lets it in)
    colourful = cv2.bitwise_and(cv2.compare(chroma, c_min, cv2.CMP_GT),
                                cv2.inRange(hsv, (0, SAT_MIN, vmin), (180, 255, 255)))
    mask = colourful
    sh, sw = mask.shape
    # the demonstrator: what stands out (colour or lightness) and reaches in from the border, or moved on
    # from there; found at half the resolution (an arm is large)
    # (against the background's edges spread wide: a strip the model misplaces along the table's far edge
    # must never join a block to something at the border)
    hs_ = (sw // 2, sh // 2)
    wide_c, wide_l = cv2.split(wide)
    colour_half = cv2.compare(cv2.resize(colourful, hs_, interpolation=cv2.INTER_AREA), 127, cv2.CMP_GT)
    half = cv2.bitwise_and(colour_half,
                           cv2.compare(cv2.resize(chroma, hs_, interpolation=cv2.INTER_AREA), wide_c + c_min,
                                       cv2.CMP_GT))
    half = cv2.bitwise_or(half, cv2.compare(cv2.resize(light, hs_, interpolation=cv2.INTER_AREA), wide_l + l_min,
                                            cv2.CMP_GT))
    since = None
    if first is not None and first.of.shape == ycc.shape:
        # and in a video, what differs from its first frame (the empty scene: a hand as large as half the
        # picture is its own background in a median, not in the first frame), in luma (exposure taken out)
        # or in chroma
        # (the exposure's change: the median of the pixels' own ratios, which a large arm cannot swing as it
        # swings the median of the frame; a pixel differs only from all of the first frame within 3 pixels
        # of it, so a camera shaken or drifted a little turns no edge into a change)
        y1 = cv2.resize(ycc, (sw // 2, sh // 2), interpolation=cv2.INTER_AREA)
        y0 = first
        ratio = _median(y0.luma / (y1[::4, ::4, 0].astype(np.float32) + 1.0))
        y1 = cv2.merge([cv2.convertScaleAbs(y1[:, :, 0], alpha=ratio), y1[:, :, 1], y1[:, :, 2]])
        out = cv2.max(cv2.subtract(y1, y0.hi), cv2.subtract(y0.lo, y1)).astype(np.float32)  # 0 within the range
        since = out[:, :, 0]
        half = cv2.bitwise_or(half, cv2.compare(since, y0.since_min, cv2.CMP_GT))
        chroma_since = cv2.compare(cv2.magnitude(out[:, :, 1], out[:, :, 2]), c_min, cv2.CMP_GT)
        half = cv2.bitwise_or(half, chroma_since)
        # come in: lighter or darker than the first frame there, or of another colour (a hand's skin over a
        # grey wall of its own lightness)
        since = cv2.bitwise_or(cv2.compare(since, 18, cv2.CMP_GT), chroma_since)
    kernel = KERNEL3
    # opened wider than a strip (what the background model misplaces along an edge is a few pixels thin;
    # an arm, a wrist, a block are not), so a strip never joins a block to something at the border; then
    # bridged across the few pixels where it crosses an edge of the background (the wrist over the table's
    # far edge), or where its colour meets the table's own (skin over a wooden table)
    fg = cv2.morphologyEx(cv2.morphologyEx(half, cv2.MORPH_OPEN, kernel), cv2.MORPH_CLOSE, np.ones((5, 5), np.uint8))
    n, cc, stats, _ = cv2.connectedComponentsWithStats(fg, connectivity=8)
    hh_, hw_ = fg.shape
    movers = np.zeros(n, bool)
    if n > 1:
        x0, y0, ww, hh = stats[:, 0], stats[:, 1], stats[:, 2], stats[:, 3]
        movers = (x0 <= 0) | (y0 <= 0) | (x0 + ww >= hw_) | (y0 + hh >= hh_)
        movers[0] = False
        if since is None:
            movers[:] = False  # a still: nothing has come in
        elif movers.any():  # what reaches in has come in: a still thing at the border (clutter) has not
            changed = np.bincount(cc[since > 0], minlength=n)
            movers &= changed >= 0.25 * stats[:, cv2.CC_STAT_AREA]
    min_area = min_area_frac * sh * sw
    hue, sat = hsv[:, :, 0], hsv[:, :, 1]
    front = _Front(scale=scale, small=small, ycc=ycc, grey=grey, tiny=tiny, c_min=c_min, hue=hue, sat=sat,
                   colour_half=colour_half, fg=fg, n=n, cc=cc, stats=stats, movers=movers, min_area=min_area)
    hist = cv2.calcHist([hue], [0], mask, [180], [0, 180]).ravel()
    if hist.sum() < min_area:
        return front
    front.enough = True
    modes = _hue_modes_hist(hist, weights_min=max(4.0, min_area / 6))
    if not modes:
        return front
    # every hue value -> the index of its mode (+1), 0 when no mode is within 8 (the pixels where two
    # blocks meet, their colours mixed by compression, belong to neither)
    lut = np.zeros(256, np.uint8)
    hs = np.arange(180, dtype=float)
    dist = np.abs(((hs[:, None] - np.array(modes)[None, :] + 90) % 180) - 90)
    near = dist.argmin(axis=1)
    lut[:180] = np.where(dist[np.arange(180), near] <= 8, near + 1, 0)
    labels = cv2.LUT(hue, lut)
    front.labels = cv2.bitwise_and(labels, mask)  # mask is 0/255: keeps labels where colourful
    front.hues = modes
    return front


def _mode_regions(f: _Front) -> list[_Mode]:
    """Each hue mode's connected regions, in its own box (begun ahead or not, this is the frame's own thread's:
    its Python would hold up the other thread's front, not shorten this one's wait)."""
    out = []
    labels, sat, min_area, kernel = f.labels, f.sat, f.min_area, KERNEL3
    for i, mode in enumerate(f.hues):
        m = cv2.compare(labels, i + 1, cv2.CMP_EQ)
        rx, ry, rw, rh = cv2.boundingRect(m)  # work on the mode's own region only
        if rw * rh == 0:
            continue
        rx0, ry0 = max(0, rx - 1), max(0, ry - 1)
        m = m[ry0:ry + rh + 1, rx0:rx + rw + 1]
        # the colour's own pixels: at least half as saturated as its typical pixel. Saturation varies at
        # the frame's full resolution (a video's chroma is stored at half of it: a mask by chroma alone
        # has edges in 2-pixel steps), so an edge blended with the table does not come and go with shake
        ss = sat[ry0:ry + rh + 1, rx0:rx + rw + 1]
        own = ss[m > 0]
        typical = 255.0
        if len(own):
            own = own[::max(1, len(own) // 256)]
            typical = float(np.partition(own, len(own) // 2)[len(own) // 2])
            m = cv2.bitwise_and(m, cv2.compare(ss, 0.5 * typical, cv2.CMP_GE))
        m = cv2.morphologyEx(m, cv2.MORPH_OPEN, kernel)
        nm, mcc, mstats, cents = cv2.connectedComponentsWithStats(m, connectivity=8)
        if nm <= 1:
            continue
        mstats[:, 0] += rx0
        mstats[:, 1] += ry0
        cents = cents + np.array([rx0, ry0])
        parts = [j for j in range(1, nm) if mstats[j, cv2.CC_STAT_AREA] >= min_area * 0.25]
        out.append(_Mode(mode, rx0, ry0, m, nm, mcc, mstats, cents, typical, parts))
    return out


def _back(f: _Front, prev_mover: np.ndarray | None, first: _First | None, debug: bool,
          prev_age: np.ndarray | None) -> tuple[list[Blob], Scene, np.ndarray]:
    """The rest of a frame's segmentation: what depends on the frame before (the demonstrator carried over from
    it), and the blobs."""
    if f.ycc is None:
        return [], Scene(scale=f.scale), f.grey
    scale, fg, cc, stats, n = f.scale, f.fg, f.cc, f.stats, f.n
    sh, sw = f.ycc.shape[:2]
    scene = Scene(scale=scale, ycc=f.ycc)
    kernel = KERNEL3
    hh_, hw_ = fg.shape
    movers = f.movers.copy()
    ages = np.zeros(n, np.int32)
    if n > 1:
        if prev_mover is not None and prev_mover.shape == fg.shape and prev_age is not None and first is not None:
            # what was the demonstrator's goes on being it, apart from the border, for two seconds (a hand come
            # to rest over a block it will take, a wrist the table's edge cuts off): the age of a region is
            # the frames since it last touched the border
            was = cv2.dilate(prev_mover, kernel) > 0
            ages = np.full(n, 255, np.int32)
            np.minimum.at(ages, cc[was], prev_age[was].astype(np.int32))
            carried = ages < MOVER_MEMORY
            carried[0] = False
            ages = np.where(movers, 0, np.minimum(ages + 1, 255))
            movers |= carried
    if movers.any():  # a few regions: one comparison each is cheaper than indexing by the label image
        mover_half = np.zeros_like(fg)
        age = np.full_like(fg, 255)
        for j in np.flatnonzero(movers):
            one = cv2.compare(cc, int(j), cv2.CMP_EQ)
            mover_half |= one
            age[one > 0] = min(int(ages[j]), 255)
        scene.mover_half, scene.age = mover_half, age
        mover = cv2.resize(mover_half, (sw, sh), interpolation=cv2.INTER_NEAREST)
        if (hw_ * 2, hh_ * 2) == (sw, sh):  # an exact doubling: the full-size regions are these, twice as wide
            k = 2 * scale
            st = stats.tolist()
            scene.boxes = [tuple(float(v) * k for v in st[j][:4]) for j in np.flatnonzero(movers).tolist()
                           if 4 * st[j][cv2.CC_STAT_AREA] >= 0.001 * sw * sh]
    else:
        scene.mover_half = np.zeros_like(fg)
        mover = np.zeros((sh, sw), np.uint8)
        scene.boxes = []
    scene.mover = mover
    min_area = f.min_area
    if debug:
        scene.rejected += _rejected(fg, cc, stats, movers, f.colour_half > 0, min_area / 4, scale * 2)
    if not f.enough:
        return [], scene, f.grey
    blobs: list[Blob] = []
    for md in _mode_regions(f):
        m, mcc, mstats, rx0, ry0, nm = md.m, md.mcc, md.mstats, md.rx0, md.ry0, md.nm
        sub_mover = mover[ry0:ry0 + m.shape[0], rx0:rx0 + m.shape[1]] > 0
        in_mover = np.bincount(mcc[sub_mover].ravel(), minlength=nm) / np.maximum(mstats[:, cv2.CC_STAT_AREA], 1)
        parts = md.parts
        # the block's own region first (apart from the demonstrator's); a region of the demonstrator's
        # of this colour is a blob of its own (a held block, or a glove of the block's colour)
        still = [j for j in parts if in_mover[j] <= 0.5]
        moved = [j for j in parts if in_mover[j] > 0.5]
        # the demonstrator's regions of this colour: pieces that touch are one (a held block's faces), apart
        # ones are not (never a piece of a block across the frame: a hand of a red block's hue, and the red
        # block it let go of a moment ago); the largest few
        st = mstats.tolist()
        for group in [still] + _touching(moved, st, gap=4)[:3]:
            blob = _blob(group, st, md.cents, mcc, m, rx0, ry0, min_area, f.small, scale, md.mode, in_mover,
                         f.hue, f.sat, md.typical)
            if blob is not None and not _like_background(blob, f.tiny, sw * scale, f.c_min):
                blobs.append(blob)
    return _merge_faces(blobs, gap=2 * scale), scene, f.grey


def _blob(parts: list[int], st: list[list[int]], cents: np.ndarray, cc: np.ndarray, m: np.ndarray, rx0: int,
          ry0: int, min_area: float, small: np.ndarray, scale: int, mode: float, in_mover: np.ndarray,
          hues: np.ndarray, sat: np.ndarray, typical: float) -> Blob | None:
    """One block's blob from the connected regions of its colour: the largest, and the pieces within half
    a block of it (the same block split by an occluder)."""
    if not parts:
        return None
    parts = sorted(parts, key=lambda j: -st[j][cv2.CC_STAT_AREA])
    main = parts[0]
    x0, y0, bw, bh, area = st[main][:5]
    if area < min_area:
        return None
    x1, y1 = x0 + bw, y0 + bh
    keep = [main]
    size = max(bw, bh)
    for j in parts[1:]:
        px, py, pw, ph, pa = st[j][:5]
        if px < x1 + size * 0.5 and px + pw > x0 - size * 0.5 and py < y1 + size * 0.5 and py + ph > y0 - size * 0.5:
            keep.append(j)
            x0, y0, x1, y1 = min(x0, px), min(y0, py), max(x1, px + pw), max(y1, py + ph)
    if len(keep) == 1:  # (the same arithmetic as below, one region: x * area / area)
        total = float(area)
        cx, cy = (float(cents[main][0]) * total) / total, (float(cents[main][1]) * total) / total
    else:
        areas = np.array([st[j][cv2.CC_STAT_AREA] for j in keep], float)
        total = float(areas.sum())
        cx, cy = (cents[keep] * areas[:, None]).sum(axis=0) / total
    sub = (slice(y0, y1), slice(x0, x1))
    loc = (slice(y0 - ry0, y1 - ry0), slice(x0 - rx0, x1 - rx0))
    piece = cv2.compare(cc[loc], main, cv2.CMP_EQ)  # the main region only: its colour and its bottom edge
    inner = cv2.erode(piece, KERNEL3)  # the colour of its inside: edges blend with the table
    if cv2.countNonZero(inner) < 0.3 * cv2.countNonZero(piece):
        inner = piece  # (too thin to have an inside)
    b, g, r = cv2.mean(small[sub], mask=inner)[:3]
    lab, crcb = _colour(int(b), int(g), int(r))  # (its mean colour as a pixel holds it: truncated, as uint8)
    # the median hue of its inside, not the histogram's mode: a muted colour's hues spread wide, and
    # the mode wanders within the spread from picture to picture; the median holds against the band
    # where it meets another block (their colours blended)
    c = cv2.calcHist([hues[sub]], [0], inner, [180], [0, 180]).ravel()
    hue = (mode + _median_offset(c, mode)) % 180 if c.any() else mode
    # the front face's bottom edge: the extent of the lowest rows (a seventh of the height, at least
    # two, the very last left out), each row's ends taken by the median, so that one row of noise
    # at the mask's edge does not move it
    hh = piece.shape[0]
    r0 = max(0, hh - 1 - max(2, hh // 7))
    rows = piece[r0:hh - 1] > 0
    filled = rows.any(axis=1)
    if filled.any():
        ys = np.flatnonzero(filled) + r0 + y0  # the rows, in the segmented image
        rows = rows[filled]
        firsts = rows.argmax(axis=1) + x0
        lasts = rows.shape[1] - 1 - rows[:, ::-1].argmax(axis=1) + x0
        # to a fraction of a pixel: the pixel just outside each end, as far as its saturation lies between
        # the table's beyond it and the block's own, is that much block (a tap of 0.15 block is 4-5 pixels
        # at 320 wide; whole pixels would blur it by one)
        sw_ = sat.shape[1]
        ends = np.concatenate([firsts - 1, lasts + 1])  # both ends in one pass
        beyond = np.minimum(np.maximum(np.concatenate([firsts - 3, lasts + 3]), 0), sw_ - 1)
        cover = _coverage(sat, np.concatenate([ys, ys]), ends, beyond, typical)
        fl, fr = cover[:len(ys)], cover[len(ys):]
        lo = float(_median_rows(firsts - fl)) - x0
        hi = float(_median_rows(lasts + fr)) - x0
        base, mid = (hi - lo + 1) * scale, (x0 + (lo + hi + 1) / 2) * scale
    else:
        base, mid = float((x1 - x0) * scale), float((x0 + x1) / 2 * scale)
    mover = (float(in_mover[main]) * total) / total if len(keep) == 1 else float((in_mover[keep] * areas).sum() / total)
    return Blob(hue=hue, lab=((lab[1] - 128) / 128, (lab[2] - 128) / 128),
                bbox=(x0 * scale, y0 * scale, (x1 - x0) * scale, (y1 - y0) * scale),
                area=total * scale * scale, centroid=(float(cx * scale), float(cy * scale)),
                base_width=base, base_centre=mid, mover=mover, crcb=crcb)


def _coverage(sat: np.ndarray, ys: np.ndarray, xs: np.ndarray, beyond: np.ndarray, typical: float) -> np.ndarray:
    """How much of each pixel (ys, xs) is block: its saturation between the background's (at ``beyond``)
    and the block's typical one, 0..1 (0 outside the image)."""
    inside = (xs >= 0) & (xs < sat.shape[1])
    xs = np.minimum(np.maximum(xs, 0), sat.shape[1] - 1)  # (np.clip, without its overhead: per blob per frame)
    edge = sat[ys, xs].astype(np.float32)
    bg = sat[ys, beyond].astype(np.float32)
    span = np.maximum(typical - bg, 1.0)
    return np.where(inside, np.minimum(np.maximum((edge - bg) / span, 0.0), 1.0), 0.0)


def _touching(parts: list[int], stats: list[list[int]], gap: int) -> list[list[int]]:
    """The regions grouped by their boxes touching (within ``gap`` pixels), largest group first (``stats``:
    OpenCV's region statistics as lists)."""
    groups: list[tuple[list[int], list[int]]] = []  # (members, box x0 y0 x1 y1)
    for j in sorted(parts, key=lambda j: -stats[j][cv2.CC_STAT_AREA]):
        x, y, w, h = stats[j][:4]
        for members, box in groups:
            if x <= box[2] + gap and x + w >= box[0] - gap and y <= box[3] + gap and y + h >= box[1] - gap:
                members.append(j)
                box[:] = [min(box[0], x), min(box[1], y), max(box[2], x + w), max(box[3], y + h)]
                break
        else:
            groups.append(([j], [x, y, x + w, y + h]))
    return [members for members, _ in groups]


def _median(a: np.ndarray) -> float:
    a = a.ravel()
    return float(np.partition(a, len(a) // 2)[len(a) // 2]) if len(a) else 0.0


def _median_rows(a: np.ndarray) -> np.ndarray:
    """np.median(a, axis=0) of a small array, without np.median's overhead (it is called per block per frame)."""
    s = np.sort(a, axis=0)
    n = len(s)
    return s[n // 2] if n % 2 else (s[n // 2 - 1] + s[n // 2]) / 2


@functools.lru_cache(maxsize=4096)
def _colour(b: int, g: int, r: int) -> tuple[np.ndarray, tuple[float, float]]:
    """A colour's Lab (as floats, 0..255 as OpenCV's 8-bit Lab is) and its YCrCb chroma (Cr, Cb)."""
    # (a row of eight copies: OpenCV converts a 1x1 image to Lab by a path 13 times slower, to the same values)
    px = np.repeat(np.uint8([[(b, g, r)]]), 8, axis=1)
    lab = cv2.cvtColor(px, cv2.COLOR_BGR2LAB)[0, 0].astype(float)
    lab.flags.writeable = False  # (shared by every blob of this colour)
    return lab, tuple(float(v) for v in cv2.cvtColor(px, cv2.COLOR_BGR2YCrCb)[0, 0, 1:])


def _median_offset(c: np.ndarray, mode: float) -> float:
    """The median of the hues' offsets from ``mode`` (-90..90, on the hue circle), from the hues' histogram
    ``c`` (180 bins)."""
    # (the hues' histogram turned so that the mode sits at 90: the offsets' histogram, 0..179)
    k = (90 - int(round(mode))) % 180
    counts = np.cumsum(np.concatenate([c[180 - k:], c[:180 - k]]))  # (np.roll(c, k), without its overhead)
    return float(np.searchsorted(counts, counts[-1] / 2.0)) - 90.0 + (mode - round(mode))


def _like_background(blob: Blob, tiny: np.ndarray, width: float, c_min: float) -> bool:
    """Is the blob's colour one of the background's around it? Where the table's far edge meets the wall
    the tiny model cannot place the edge to the pixel, and a strip of wall read against the table's colour
    stands out; a block's colour differs from every surface near it."""
    k = tiny.shape[1] / width
    x, y, w, h = blob.bbox
    x0, y0 = max(0, int(x * k) - 2), max(0, int(y * k) - 2)
    x1, y1 = int((x + w) * k) + 3, int((y + h) * k) + 3
    near = tiny[y0:y1, x0:x1, 1:].reshape(-1, 2).astype(np.float32)
    if not len(near):
        return False
    d = np.hypot(near[:, 0] - blob.crcb[0], near[:, 1] - blob.crcb[1]).min()
    return bool(d < 0.6 * c_min)  # the strip is the other surface to a few units; a block stands apart


def _rejected(fg: np.ndarray, cc: np.ndarray, stats: np.ndarray, movers: np.ndarray, colourful: np.ndarray,
              min_area: float, scale: int) -> list[Rejected]:
    """The regions that stand out from the background and are no block, with why."""
    out = []
    n = len(stats)
    col = np.bincount(cc[colourful].ravel(), minlength=n)
    for j in range(1, n):
        box = tuple(float(v) * scale for v in stats[j][:4])
        area = stats[j, cv2.CC_STAT_AREA]
        if movers[j]:
            out.append(Rejected(box, "demonstrator"))
        elif area < min_area:
            if area >= min_area * 0.25:
                out.append(Rejected(box, "too small"))
        elif col[j] < 0.25 * area:
            out.append(Rejected(box, "too grey"))
    return out


def _merge_faces(blobs: list[Blob], gap: float, hues: float = 10.0) -> list[Blob]:
    """One block whose faces are lit differently (a top face brighter and warmer than the front, seen
    from a raised camera) can fall into two neighbouring hue modes: regions of hues within ``hues``
    whose boxes touch are one block. Its bottom edge is the lower region's; its hue the area-weighted
    mean."""
    out = list(blobs)
    merged = True
    while merged:
        merged = False
        for i in range(len(out)):
            for j in range(i + 1, len(out)):
                a, b = out[i], out[j]
                # never the demonstrator's: a hand of a red block's hue is not the block's other face
                if abs(((a.hue - b.hue + 90) % 180) - 90) > hues or a.mover > 0.5 or b.mover > 0.5:
                    continue
                ax, ay, aw, ah = a.bbox
                bx, by, bw, bh = b.bbox
                if ax > bx + bw + gap or bx > ax + aw + gap or ay > by + bh + gap or by > ay + ah + gap:
                    continue
                low = a if a.bottom >= b.bottom else b
                x0, y0 = min(ax, bx), min(ay, by)
                x1, y1 = max(ax + aw, bx + bw), max(ay + ah, by + bh)
                if y1 - y0 > 1.5 * (x1 - x0):
                    continue  # two blocks of close colours, one on the other (a red under an orange), not two faces
                area = a.area + b.area
                ang = np.deg2rad(np.array([a.hue, b.hue]) * 2)
                wts = np.array([a.area, b.area])
                hue = float(np.rad2deg(np.arctan2((np.sin(ang) * wts).sum(), (np.cos(ang) * wts).sum())) / 2) % 180
                out[i] = Blob(hue=hue, lab=tuple((np.array(a.lab) * a.area + np.array(b.lab) * b.area) / area),
                              bbox=(x0, y0, x1 - x0, y1 - y0), area=area,
                              centroid=tuple((np.array(a.centroid) * a.area + np.array(b.centroid) * b.area) / area),
                              base_width=low.base_width, base_centre=low.base_centre,
                              mover=(a.mover * a.area + b.mover * b.area) / area, crcb=low.crcb)
                del out[j]
                merged = True
                break
            if merged:
                break
    return out


def _hue_modes_hist(hist: np.ndarray, weights_min: float) -> list[float]:
    k = np.array([1, 2, 3, 2, 1], float)
    smooth = np.convolve(np.concatenate([hist[-2:], hist, hist[:2]]), k / k.sum(), mode="valid")
    modes: list[float] = []
    free = np.ones(180, bool)  # not within 7 of a mode taken already
    order = np.argsort(-smooth)
    for h in order[: int(np.count_nonzero(smooth >= weights_min))]:
        if not free[h]:
            continue
        modes.append(float(h))
        free[(np.arange(h - 6, h + 7)) % 180] = False
    return sorted(modes)


HUE_NAMES = [(8, "red"), (21, "orange"), (34, "yellow"), (80, "green"), (98, "cyan"), (128, "blue"),
             (147, "purple"), (168, "magenta"), (181, "red")]


def hue_name(hue: float) -> str:
    for limit, name in HUE_NAMES:
        if hue < limit:
            return name
    return "red"
