"""Segmenting saturated, primary-coloured blocks from a frame (the paper's "simple vision techniques").

First the frame's colour is made constant: a webcam's white balance and exposure drift,
so every frame is white-balanced on its own background (grey-world on the median of
each channel; the blocks are a small part of the picture) and brightness thresholds are
relative to the background's median. Pixels of high saturation and enough brightness
are then the blocks (the table, the background, clutter and sleeves are of low
saturation). Skin is not: every skin tone, light to dark and reddish, has a red-orange
hue and a saturation of at most ~0.6, so in the red-orange hues a pixel must be more
saturated than any skin to count. The hue
histogram of those pixels is split into its modes; each pixel joins the nearest
mode, and the connected regions of each mode are the blobs. One colour = one
block, so the regions of one mode are one block (a hand across its middle splits
it in two; the pieces are merged when they lie within a block of each other).
Large frames are segmented at 240-480 pixels wide and the results scaled back.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass

import cv2
import numpy as np

SAT_MIN = 120
VAL_MIN = 0.3  # of the background's median brightness
SKIN_HUES = (22, 168)  # OpenCV hues below the first or above the second are where skin lies
SKIN_SAT_MAX = 172  # no skin tone is more saturated than this (0.67), white-balanced


@dataclass
class Blob:
    hue: float  # OpenCV hue, 0..180
    lab: tuple[float, float]  # mean chroma (a, b) in Lab, -1..1
    bbox: tuple[float, float, float, float]  # x, y, w, h in pixels
    area: float
    centroid: tuple[float, float]
    base_width: float = 0.0  # width of the blob's lowest rows: the front face's bottom edge, no side face
    base_centre: float = 0.0  # the middle of that edge: a block's horizontal centre without the side face's bias

    @property
    def bottom(self) -> float:
        return self.bbox[1] + self.bbox[3]


def white_balance(bgr: np.ndarray) -> tuple[np.ndarray, float]:
    """The frame white-balanced on its background (grey world on per-channel medians), and the
    background's median brightness."""
    sample = bgr[::6, ::6].reshape(-1, 3)
    med = np.median(sample, axis=0).astype(np.float64) + 1.0
    gains = np.clip(med.mean() / med, 0.6, 1.7)
    if np.all(np.abs(gains - 1.0) < 0.02):
        return bgr, float(med.max())
    lut = np.clip(np.arange(256)[:, None] * gains[None, :], 0, 255).astype(np.uint8).reshape(256, 1, 3)
    return cv2.LUT(bgr, lut), float(med.mean())  # one pass: a per-channel table


def segment(bgr: np.ndarray, min_area_frac: float = 0.0006) -> list[Blob]:
    h, w = bgr.shape[:2]
    scale = 1 if w <= 400 else 2 if w <= 960 else 4  # blocks are a few % of the width: ~320 px wide is plenty
    small = cv2.resize(bgr, (w // scale, h // scale), interpolation=cv2.INTER_AREA) if scale > 1 else bgr
    small, background = white_balance(small)
    hsv = cv2.cvtColor(small, cv2.COLOR_BGR2HSV)
    vmin = max(20, int(VAL_MIN * background))
    mask = cv2.inRange(hsv, (0, SAT_MIN, vmin), (180, 255, 255))
    # red-orange hues: only what is more saturated than skin
    skin = cv2.inRange(hsv, (0, 0, 0), (SKIN_HUES[0], SKIN_SAT_MAX, 255))
    skin |= cv2.inRange(hsv, (SKIN_HUES[1], 0, 0), (180, SKIN_SAT_MAX, 255))
    mask &= ~skin
    sh, sw = mask.shape
    min_area = min_area_frac * sh * sw
    hue = hsv[:, :, 0]
    hist = cv2.calcHist([hue], [0], mask, [180], [0, 180]).ravel()
    if hist.sum() < min_area:
        return []
    modes = _hue_modes_hist(hist, weights_min=max(4.0, min_area / 6))
    if not modes:
        return []
    # every hue value -> the index of its mode (+1), 0 when no mode is within 8 (the pixels where two
    # blocks meet, their colours mixed by compression, belong to neither)
    lut = np.zeros(256, np.uint8)
    hs = np.arange(180, dtype=float)
    dist = np.abs(((hs[:, None] - np.array(modes)[None, :] + 90) % 180) - 90)
    near = dist.argmin(axis=1)
    lut[:180] = np.where(dist[np.arange(180), near] <= 8, near + 1, 0)
    labels = cv2.LUT(hue, lut)
    labels = cv2.bitwise_and(labels, mask)  # mask is 0/255: keeps labels where saturated
    blobs: list[Blob] = []
    kernel = np.ones((3, 3), np.uint8)
    for i, mode in enumerate(modes):
        m = cv2.compare(labels, i + 1, cv2.CMP_EQ)
        rx, ry, rw, rh = cv2.boundingRect(m)  # work on the mode's own region only
        if rw * rh == 0:
            continue
        rx0, ry0 = max(0, rx - 1), max(0, ry - 1)
        m = cv2.morphologyEx(m[ry0:ry + rh + 1, rx0:rx + rw + 1], cv2.MORPH_OPEN, kernel)
        n, cc, stats, cents = cv2.connectedComponentsWithStats(m, connectivity=8)
        if n <= 1:
            continue
        stats[:, 0] += rx0
        stats[:, 1] += ry0
        cents = cents + np.array([rx0, ry0])
        parts = [j for j in range(1, n) if stats[j, cv2.CC_STAT_AREA] >= min_area * 0.25]
        if not parts:
            continue
        parts.sort(key=lambda j: -stats[j, cv2.CC_STAT_AREA])
        main = parts[0]
        x0, y0, bw, bh, area = (int(v) for v in stats[main][:5])
        if area < min_area:
            continue
        x1, y1 = x0 + bw, y0 + bh
        keep = [main]
        size = max(bw, bh)
        for j in parts[1:]:  # pieces of the same block split by an occluder
            px, py, pw, ph, pa = (int(v) for v in stats[j][:5])
            if px < x1 + size * 0.5 and px + pw > x0 - size * 0.5 and py < y1 + size * 0.5 and py + ph > y0 - size * 0.5:
                keep.append(j)
                x0, y0, x1, y1 = min(x0, px), min(y0, py), max(x1, px + pw), max(y1, py + ph)
        areas = stats[keep, cv2.CC_STAT_AREA].astype(float)
        total = float(areas.sum())
        cx, cy = (cents[keep] * areas[:, None]).sum(axis=0) / total
        sub = (slice(y0, y1), slice(x0, x1))
        loc = (slice(y0 - ry0, y1 - ry0), slice(x0 - rx0, x1 - rx0))
        piece = m[loc] if len(keep) == 1 else cv2.compare(cc[loc].astype(np.int32), main, cv2.CMP_EQ)
        mean = cv2.mean(small[sub], mask=piece)[:3]
        lab = cv2.cvtColor(np.uint8([[mean]]), cv2.COLOR_BGR2LAB)[0, 0].astype(float)
        # the front face's bottom edge: the extent of the lowest rows (a seventh of the height, at least
        # two, the very last left out), each row's ends taken by the median, so that one row of noise
        # at the mask's edge does not move it
        hh = piece.shape[0]
        rows = piece[max(0, hh - 1 - max(2, hh // 7)):hh - 1] > 0
        filled = rows.any(axis=1)
        if filled.any():
            rows = rows[filled]
            firsts = rows.argmax(axis=1).tolist()
            lasts = (rows.shape[1] - 1 - rows[:, ::-1].argmax(axis=1)).tolist()
            lo, hi = float(statistics.median(firsts)), float(statistics.median(lasts))
            base, mid = (hi - lo + 1) * scale, (x0 + (lo + hi + 1) / 2) * scale
        else:
            base, mid = float((x1 - x0) * scale), float((x0 + x1) / 2 * scale)
        blobs.append(Blob(hue=mode, lab=((lab[1] - 128) / 128, (lab[2] - 128) / 128),
                          bbox=(x0 * scale, y0 * scale, (x1 - x0) * scale, (y1 - y0) * scale),
                          area=total * scale * scale, centroid=(float(cx * scale), float(cy * scale)),
                          base_width=base, base_centre=mid))
    return _merge_faces(blobs, gap=2 * scale)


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
                if abs(((a.hue - b.hue + 90) % 180) - 90) > hues:
                    continue
                ax, ay, aw, ah = a.bbox
                bx, by, bw, bh = b.bbox
                if ax > bx + bw + gap or bx > ax + aw + gap or ay > by + bh + gap or by > ay + ah + gap:
                    continue
                low = a if a.bottom >= b.bottom else b
                x0, y0 = min(ax, bx), min(ay, by)
                x1, y1 = max(ax + aw, bx + bw), max(ay + ah, by + bh)
                area = a.area + b.area
                ang = np.deg2rad(np.array([a.hue, b.hue]) * 2)
                wts = np.array([a.area, b.area])
                hue = float(np.rad2deg(np.arctan2((np.sin(ang) * wts).sum(), (np.cos(ang) * wts).sum())) / 2) % 180
                out[i] = Blob(hue=hue, lab=tuple((np.array(a.lab) * a.area + np.array(b.lab) * b.area) / area),
                              bbox=(x0, y0, x1 - x0, y1 - y0), area=area,
                              centroid=tuple((np.array(a.centroid) * a.area + np.array(b.centroid) * b.area) / area),
                              base_width=low.base_width, base_centre=low.base_centre)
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
