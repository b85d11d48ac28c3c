"""Tracking blocks across frames, deciding what moves, and cutting the video into motions.

Positions are in block widths with the table as origin: ``x`` from the image's
vertical centre line, ``y`` up from the table line (the bottom of the blocks that
stand on the table). A block's position is its horizontal centre (the middle of the
front face's bottom edge: the box's centre leans toward the side face that shows off the
camera's axis) and its bottom edge raised by half a block: a hand covers a carried block from above and
in front, and a block on top covers one's top face, but neither hides the bottom
edge, so the position holds under occlusion and does not jump when a hand leaves.

A block is *moving* once it is displaced by more than ``move_threshold`` (0.1 block)
from where it last rested, for two frames running; a reading taken while most of
the block is hidden counts only for displacements over half a block, so a hand
passing over a resting block does not move it. A motion starts when the first block
moves and ends when every block has rested for ``rest_frames`` frames; the moved
object is the one displaced most, and every object's state before and after goes
with the segment.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from demonet import messages as m

from .segment import Blob, segment


class Labeller(Protocol):
    def colour(self, blob: Blob, learn: bool) -> str: ...

    def location(self, x: float, learn: bool) -> str: ...


@dataclass
class Track:
    id: int
    colour: str
    px: tuple[float, float] = (0.0, 0.0)
    bbox: tuple[float, float, float, float] = (0, 0, 0, 0)
    pos: np.ndarray = field(default_factory=lambda: np.zeros(2))
    rest_pos: np.ndarray | None = None
    rest_area: float = 0.0
    rest_height: float = 0.0
    area: float = 0.0
    visible: bool = True
    occluded: bool = False
    moving: bool = False
    over: int = 0  # frames in a row displaced over the threshold
    still: int = 0  # frames in a row without change
    history: list[np.ndarray] = field(default_factory=list)
    state: m.State | None = None
    seen: int = 0  # frames in which it was seen
    last_seen: int = 0  # the frame it was last seen in


class Tracker:
    def __init__(self, labeller: Labeller, move_threshold: float = 0.1, rest_frames: int = 6,
                 learn: bool = True, block_scale: float | None = None):
        self.labeller = labeller
        self.block_scale = block_scale  # a block's width / the image's width, from the model (if known)
        self.move_threshold = move_threshold
        self.rest_frames = rest_frames
        self.learn = learn
        self.reset("")

    def reset(self, demo: str) -> None:
        self.demo = demo
        self.tracks: dict[str, Track] = {}
        self.next_id = 0
        self.block_px: float | None = None
        self.table_v: float | None = None
        self.width = 0
        self.in_motion = False
        self.motion_start: dict[str, np.ndarray] = {}
        self.before: dict[str, m.State] = {}
        self.trajectory: dict[str, list[m.TrajectoryPoint]] = {}
        self.initial_sent = False
        self.all_rest = 0
        self.frames = 0

    # ---------------------------------------------------------------- geometry
    def _calibrate(self, blobs: list[Blob]) -> None:
        # a block's bounding box includes the side face seen off the camera's axis; the bottom edge of
        # its front face does not: that edge is one block width
        widths = [b.base_width for b in blobs]
        if self.block_px is None and self.block_scale:
            self.block_px = self.block_scale * self.width
        if widths and self.block_px is None:
            self.block_px = float(np.median(widths))
        if blobs and self.table_v is None:
            self.table_v = max(b.bottom for b in blobs)

    def _centre_x(self, blob: Blob) -> float:
        """The middle of the front face's bottom edge, unless a hand hides part of that edge (then the box's)."""
        if self.block_px and blob.base_width > 0.8 * self.block_px:
            return blob.base_centre
        return blob.bbox[0] + blob.bbox[2] / 2

    def to_blocks(self, px: float, py: float) -> np.ndarray:
        return np.array([(px - self.width / 2) / self.block_px, (self.table_v - py) / self.block_px])

    # ------------------------------------------------------------------ frames
    def update(self, img: np.ndarray, stamp: float) -> tuple[list[m.TrackedObject], list[m.ObjectChange] | None,
                                                            m.MotionSegment | None]:
        self.frames += 1
        self.width = img.shape[1]
        blobs = segment(img)
        self._calibrate(blobs)
        seen = set()
        new = []
        for blob in blobs:
            colour = self.labeller.colour(blob, self.learn)
            if colour in seen:  # two blobs of one colour: keep the larger (already first)
                continue
            seen.add(colour)
            tr = self.tracks.get(colour)
            if tr is None:
                new.append((blob, colour))
                continue
            self._observe(tr, blob)
        for blob, colour in sorted(new, key=lambda bc: (bc[0].centroid[0], bc[0].centroid[1])):
            if self.block_px and blob.area < 0.25 * self.block_px ** 2:
                continue  # too small to be a block coming into view: a fleck (compression, an edge)
            self.next_id += 1
            tr = Track(id=self.next_id, colour=colour)
            self.tracks[colour] = tr
            self._observe(tr, blob)
        for colour, tr in list(self.tracks.items()):
            if colour not in seen:
                tr.visible = False
                tr.occluded = True
                if tr.moving:
                    tr.still = 0  # a block hidden at rest is taken to stay where it was; one in motion is not
                if tr.seen < self.rest_frames and self.frames - tr.last_seen > 2 * self.rest_frames:
                    del self.tracks[colour]  # seen for a moment only, then gone: it was never a block
        return self._segment_motion(stamp)

    def _observe(self, tr: Track, blob: Blob) -> None:
        x, y, w, h = blob.bbox
        tr.visible = True
        tr.seen += 1
        tr.last_seen = self.frames
        tr.area = blob.area
        tr.bbox = blob.bbox
        height = tr.rest_height or h
        cx = self._centre_x(blob)
        px = (cx, y + h - height / 2)
        pos = self.to_blocks(cx, y + h) + np.array([0.0, 0.5])  # from the bottom edge: see the docstring
        tr.occluded = bool(tr.rest_area and blob.area < 0.6 * tr.rest_area)
        # still: within 0.04 block of where it was three frames ago (a slow nudge is not still)
        ref = tr.history[-3] if len(tr.history) >= 3 else (tr.history[0] if tr.history else pos)
        change = float(np.linalg.norm(pos - ref))
        tr.still = tr.still + 1 if change < 0.04 else 0
        tr.px, tr.pos = px, pos
        tr.history.append(pos)
        if tr.rest_pos is None:
            if tr.still >= 2 or len(tr.history) == 1:
                tr.rest_pos = pos.copy()
                tr.rest_area = blob.area
                tr.rest_height = h
            return
        disp = float(np.linalg.norm(pos - tr.rest_pos))
        limit = 0.5 if tr.occluded else self.move_threshold
        tr.over = tr.over + 1 if disp > limit else 0
        if tr.over >= 2:
            tr.moving = True

    def _segment_motion(self, stamp: float):
        tracks = [t for t in self.tracks.values() if t.seen >= min(self.rest_frames, self.frames)]
        settled = all(t.still >= self.rest_frames for t in tracks) if tracks else False
        initial = None
        seg = None
        if not self.in_motion and any(t.moving for t in tracks):
            self.in_motion = True
            self.before = {t.colour: t.state for t in tracks if t.state is not None}
            self.motion_start = {t.colour: t.rest_pos.copy() for t in tracks if t.rest_pos is not None}
            self.trajectory = {t.colour: self._backfill(t, stamp) for t in tracks if t.rest_pos is not None}
        if self.in_motion:
            for t in tracks:
                if t.visible and not (t.occluded and not t.moving):
                    self.trajectory.setdefault(t.colour, []).append(m.TrajectoryPoint(stamp, float(t.pos[0]),
                                                                                     float(t.pos[1])))
            if settled:
                seg = self._end_motion()
        elif settled and not any(t.moving for t in tracks):
            for t in tracks:  # at rest: refresh rest positions (against compression noise, never creeping)
                now = np.mean(t.history[-self.rest_frames:], axis=0)
                if np.linalg.norm(now - t.rest_pos) < 0.03:
                    t.rest_pos = now
                if not t.occluded:
                    t.rest_area = max(t.rest_area * 0.9, t.area) if t.rest_area else t.area
                    t.rest_height = t.bbox[3]
            self._label_states()
            if not self.initial_sent and tracks:
                self.initial_sent = True
                initial = [m.ObjectChange(t.colour, t.state, t.state) for t in sorted(tracks, key=lambda t: t.id)]
        objects = [m.TrackedObject(id=t.id, colour=t.colour, centroid=(float(t.px[0]), float(t.px[1])),
                                   bbox=tuple(float(v) for v in t.bbox), moving=t.moving,
                                   state=t.state if not (t.moving or self.in_motion) else None)
                   for t in sorted(tracks, key=lambda t: t.id)]
        return objects, initial, seg

    def _backfill(self, t: Track, stamp: float) -> list[m.TrajectoryPoint]:
        """The path since the block first left its rest (it is flagged moving only two frames later)."""
        dt = 1.0 / 30
        back = []
        for k, pos in enumerate(reversed(t.history[:-1])):
            if np.linalg.norm(pos - t.rest_pos) <= 0.02 or k > 15:
                break
            back.append(pos)
        pts = [m.TrajectoryPoint(stamp - (len(back) + 1) * dt, float(t.rest_pos[0]), float(t.rest_pos[1]))]
        for i, pos in enumerate(reversed(back)):
            pts.append(m.TrajectoryPoint(stamp - (len(back) - i) * dt, float(pos[0]), float(pos[1])))
        return pts

    def _end_motion(self) -> m.MotionSegment | None:
        tracks = list(self.tracks.values())
        for t in tracks:
            t.rest_pos = np.mean(t.history[-self.rest_frames:], axis=0)
            t.moving = False
            t.over = 0
            t.rest_area = t.area
            t.rest_height = t.bbox[3]
        self.in_motion = False
        self._label_states()
        disp = {t.colour: float(np.linalg.norm(t.rest_pos - self.motion_start.get(t.colour, t.rest_pos)))
                for t in tracks}
        moved = max(disp, key=disp.get)
        if disp[moved] < self.move_threshold * 0.8 or not self.before:
            return None  # it settled back where it was: jitter, not a motion
        traj = self.trajectory.get(moved, [])
        if len(traj) < 3:
            return None
        changes = [m.ObjectChange(t.colour, self.before.get(t.colour, t.state), t.state)
                   for t in sorted(tracks, key=lambda t: t.id) if t.state is not None]
        return m.MotionSegment(object=moved, trajectory=traj, changes=changes)

    def _label_states(self) -> None:
        tracks = [t for t in self.tracks.values() if t.rest_pos is not None]
        for t in tracks:
            above = below = False
            for o in tracks:
                if o is t:
                    continue
                dx = abs(o.rest_pos[0] - t.rest_pos[0])
                dy = o.rest_pos[1] - t.rest_pos[1]
                if dx < 0.85 and 0.6 < dy < 1.4:
                    above = True
                if dx < 0.85 and -1.4 < dy < -0.6:
                    below = True
            relation = "both" if above and below else "above" if above else "below" if below else "none"
            t.state = m.State(self.labeller.location(float(t.rest_pos[0]), self.learn), relation)


def states_of_image(labeller: Labeller, img: np.ndarray, block_scale: float | None = None
                    ) -> list[tuple[str, m.State]]:
    """Every block's (colour, state) in one still picture, with the labeller's maps (no learning)."""
    return [(t.colour, t.state) for t in tracks_of_image(labeller, img, block_scale)]


def tracks_of_image(labeller: Labeller, img: np.ndarray, block_scale: float | None = None) -> list[Track]:
    """Every block of one still picture as a resting track: pixel centre, position, state. The block
    size is the model's (``block_scale``, so that positions are in the units the maps learned), or
    else measured in the picture."""
    tr = Tracker(labeller, learn=False, block_scale=block_scale)
    tr.width = img.shape[1]
    blobs = segment(img)
    if not blobs:
        raise ValueError("the picture shows no blocks (nothing saturated and block-sized)")
    tr._calibrate(blobs)
    height = max(b.bbox[3] for b in blobs)  # a block's full height (one that nothing hides)
    for blob in sorted(blobs, key=lambda b: (b.centroid[0], b.centroid[1])):
        colour = labeller.colour(blob, False)
        if colour in tr.tracks:
            continue
        t = Track(id=len(tr.tracks) + 1, colour=colour)
        x, y, w, h = blob.bbox
        cx = tr._centre_x(blob)
        t.px = (cx, y + h - height / 2)
        t.bbox, t.area = blob.bbox, blob.area
        t.rest_pos = tr.to_blocks(cx, y + h) + np.array([0.0, 0.5])
        tr.tracks[colour] = t
    tr._label_states()
    return sorted(tr.tracks.values(), key=lambda t: t.id)
