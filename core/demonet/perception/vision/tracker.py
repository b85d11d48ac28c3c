"""Tracking blocks across frames, deciding what moves, and cutting the video into motions.

Positions are in block widths with the table as origin: ``x`` from the image's
vertical centre line, ``y`` up from the table line (the bottom of the blocks that
stand on the table). A block's position is its horizontal centre (the middle of the
front face's bottom edge: the box's centre leans toward the side face that shows off the
camera's axis) and its bottom edge raised by half a block: a hand covers a carried block from above and
in front, and a block on top covers one's top face, but neither hides the bottom
edge, so the position holds under occlusion and does not jump when a hand leaves.

What a webcam and a person bring, and the rules that meet it:

- **A shaking, drifting camera.** Every frame's camera offset is found from the blocks
  themselves: the displacement from its rest that most resting blocks share (a
  consensus; a carried block, or one a hand covers, counts less, and the offset may
  not leave the slow drift by more than a shake can). Positions are measured with the
  offset taken out, so a shake never moves a block and a carried block still does.
- **Objects are blocks, never the hand.** A new coloured region is only a *candidate*
  until it has rested, supported, block-sized and still; then it becomes an object and
  its colour is learned. A hand, whatever its colour, is never still on a support.
- **States need support and release.** A block is at rest only when it is still,
  *supported* (its bottom on the table line, or on a block below it) and, if it was
  moving, *released* (no hand covering it). A block held still in mid-air, or held
  down on its new support, is in no state; a motion ends when every block has rested
  so for ``rest_time``.
- **Human timing.** Rest and stillness are measured in seconds from the frames'
  time stamps (15-60 fps), not in frames.

A block is *moving* once it is displaced by more than ``move_threshold`` (0.1 block)
from where it last rested, for two frames running; a reading taken while most of
the block is hidden counts only for displacements over half a block, so a hand
passing over a resting block does not move it. The moved object is the one
displaced most, and every object's state before and after goes with the segment.
"""

from __future__ import annotations

import logging
import statistics
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from demonet.contract import messages as m

from .segment import Blob, Segmenter, _median_rows, grid_box, segment

log = logging.getLogger("demonet.vision")


class Labeller(Protocol):
    """What a vision built on this toolkit supplies: names for colours and for locations.

    ``match(blob)``: the colour label of a blob near a colour already learned, else None (no learning).
    ``colour(blob, learn)``: its colour label, learning a new colour when ``learn``.
    ``location(x, learn)``: the label of a resting position ``x`` (block widths from the image's centre
    line), learning a new location when ``learn``.
    ``location_x(label)``: where a location label is (block widths), None when unknown.
    ``location_prototypes()``: where every learned location is (for registering a bumped camera's
    pictures on them; an empty list turns registration off).
    ``to_json()`` / ``from_json(doc)``: the labeller's maps, saved in vision.json."""

    def match(self, blob: Blob) -> str | None: ...

    def colour(self, blob: Blob, learn: bool) -> str: ...

    def location(self, x: float, learn: bool) -> str: ...

    def location_x(self, label: str) -> float | None: ...

    def location_prototypes(self) -> list[float]: ...

    def to_json(self) -> dict: ...

    def from_json(self, doc: dict) -> None: ...


HISTORY = 64  # positions kept per track (a few seconds at the highest frame rate)
LEFT_BEHIND = 0.25  # of a block's width squared: a region of the demonstrator's with less beyond its blocks is
# what it left behind (a shadow's sliver beside the blocks is about a tenth; a hand, two blocks and more)
UNVEIL_SECONDS = 1.5  # after a motion ends, a block that shows itself more is read again this long
UNVEIL_AREA = 1.2  # ... when it shows this much more of itself than when it came to rest


@dataclass
class Track:
    id: int
    colour: str
    hue: float = 0.0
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
    history: deque = field(default_factory=lambda: deque(maxlen=HISTORY))
    state: m.State | None = None
    seen: int = 0  # frames in which it was seen
    readings: int = 0  # frames in which it was seen as an object (not as a candidate)
    last_seen: int = 0  # the frame it was last seen in
    blob: Blob | None = None
    rest_anchor: np.ndarray | None = None  # where it settled (rest_pos may follow compression noise, not creep)
    full_height: float = 0.0  # its image height with nothing on it (the top face in view), pixels
    wide: tuple[float, float] | None = None  # its widest reading's sides since it last moved (image x, no offset)
    wide_pos: np.ndarray | None = None  # where that reading put it (block widths)
    top: float = 1.0  # the height of the block's visible top above the table line (block widths)
    anchor: np.ndarray | None = None  # a candidate's first image position (centre x, bottom), stabilised
    unit: float = 0.0  # a candidate's first width: its positions' unit until the block size is known


def _norm(v) -> np.floating:
    """np.linalg.norm(v) (no axis, the 2-norm), to the same bits, without its overhead (called ~35 times a
    frame)."""
    x = np.asarray(v)
    if not issubclass(x.dtype.type, np.inexact):
        x = x.astype(float)
    x = x.ravel(order="K")
    return np.sqrt(x.dot(x))


def _overlaps(a: tuple, b: tuple, margin: float) -> bool:
    """Do boxes (x, y, w, h) overlap, ``b`` grown by ``margin`` on every side?"""
    return (a[0] < b[0] + b[2] + margin and b[0] - margin < a[0] + a[2]
            and a[1] < b[1] + b[3] + margin and b[1] - margin < a[1] + a[3])


def _same_box(a: tuple, b: tuple, margin: float) -> bool:
    """Are boxes ``a`` and ``b`` (x, y, w, h) the same within ``margin`` on every side?"""
    return (abs(a[0] - b[0]) <= margin and abs(a[1] - b[1]) <= margin
            and abs(a[0] + a[2] - b[0] - b[2]) <= margin and abs(a[1] + a[3] - b[1] - b[3]) <= margin)


def _hue_dist(a: float, b: float) -> float:
    return abs(((a - b + 90) % 180) - 90)


class Tracker:
    def __init__(self, labeller: Labeller, move_threshold: float = 0.1, rest_frames: int = 6,
                 learn: bool = True, block_scale: float | None = None):
        self.labeller = labeller
        self.block_scale = block_scale  # a block's width / the image's width, from the model (if known)
        self.move_threshold = move_threshold
        self.rest_time = rest_frames / 30.0  # seconds a block must rest (``rest_frames`` at 30 fps)
        self.learn = learn
        self.reset("")

    def reset(self, demo: str) -> None:
        self.demo = demo
        self.tracks: dict[str, Track] = {}
        self.candidates: list[Track] = []
        self.next_id = 0
        self.block_px: float | None = None
        self.table_v: float | None = None
        self.width = 0
        self.in_motion = False
        self.ended_at = -np.inf  # the stamp at which the last motion ended
        self.motion_start: dict[str, np.ndarray] = {}
        self.before: dict[str, m.State] = {}
        self.trajectory: dict[str, list[m.TrajectoryPoint]] = {}
        self.initial_sent = False
        # coloured regions at rest when the first states were sent that were not blocks, far from the demonstrator
        # (a bluish mug behind a stack): (box less the camera's offset, hue). Nothing comes into being where
        # nothing changed, so a region there later is that thing again, never a new block
        self.scenery: list[tuple[tuple, float]] = []
        self.frames = 0
        self.offset = np.zeros(2)  # the camera's offset (pixels) from where it was when the objects were found
        self.drift = np.zeros(2)  # its slow part
        self.stamps: deque = deque(maxlen=16)
        self.dt = 1.0 / 30
        if getattr(self, "segmenter", None) is not None:
            self.segmenter.forget()
        self.segmenter = Segmenter()  # the demonstrator's region and the background's shift, frame to frame
        self.regions: list[m.Region] = []  # the last frame's demonstrator and rejected regions (frame pixels)
        self.shift0: np.ndarray | None = None  # the background's shift less the blocks' offset, when they agreed
        self.unsteady = 0.0  # the camera's largest recent jump, frame to frame (pixels; decays)

    # ---------------------------------------------------------------- time
    def _clock(self, stamp: float) -> None:
        self.stamps.append(stamp)
        if len(self.stamps) >= 3:
            d = np.diff(np.asarray(self.stamps))
            d = d[(d > 1e-4) & (d < 1.0)]
            if len(d):
                self.dt = float(np.clip(statistics.median(d.tolist()), 1 / 120, 1 / 5))

    @property
    def rest_frames(self) -> int:
        return max(3, int(round(self.rest_time / self.dt)))

    @property
    def still_lag(self) -> int:
        return max(2, int(round(0.12 / self.dt)))  # stillness: compared with ~0.12 s ago

    # ---------------------------------------------------------------- geometry
    def _centre_x(self, blob: Blob) -> float:
        """The middle of the front face's bottom edge, unless a hand hides part of that edge (then the box's)."""
        if self.block_px and blob.base_width > 0.8 * self.block_px:
            return blob.base_centre
        return blob.bbox[0] + blob.bbox[2] / 2

    def to_blocks(self, px: float, py: float) -> np.ndarray:
        return np.array([(px - self.width / 2) / self.block_px, (self.table_v - py) / self.block_px])

    def _pixel(self, pos: np.ndarray) -> np.ndarray:
        """Where a position (block widths: centre x, bottom + 0.5) is in the image, without the camera's offset."""
        return np.array([pos[0] * self.block_px + self.width / 2, self.table_v - (pos[1] - 0.5) * self.block_px])

    def rest_pixel(self, t: Track) -> np.ndarray:
        """Where a track's rest position is in the image, without the camera's offset: (centre x, bottom)."""
        return self._pixel(t.rest_pos)

    @staticmethod
    def _on(upper_x: float, upper_y: float, lower: Track, lower_y: float, tol: float = 0.25) -> bool:
        """Does a block (centre x, position y) stand on ``lower``? Its bottom edge lies on the lower
        block's top as the image shows it: above the lower block's front face (at least 0.4 block high
        from any camera height up to ~65 degrees) and not above the top of its top face. A camera that
        looks down shows less of a front face and more of a top, so no fixed height difference would do."""
        bottom, lower_bottom = upper_y - 0.5, lower_y - 0.5
        return (abs(lower.rest_pos[0] - upper_x) < 0.85 and bottom > lower_bottom + 0.4
                and bottom < max(lower.top, lower_bottom + 1.0) + tol)

    def _supported(self, t: Track, pos: np.ndarray | None = None, below: frozenset = frozenset()) -> bool:
        """On the table line, or on a resting block below it: one that has not moved, or one in this
        motion that is at rest again (a block the demonstrator's arm brushed in passing still bears the
        block put on it)."""
        x, y = t.pos if pos is None else pos
        if abs(y - 0.5) < 0.25:
            return True
        below = below | {id(t)}
        for o in self.tracks.values():
            if o is t or id(o) in below or o.rest_pos is None:
                continue
            if not o.moving:
                if self._on(x, y, o, o.rest_pos[1]):
                    return True
            elif (o.still >= self.rest_frames and o.visible and self._on(x, y, o, o.pos[1])
                  and self._supported(o, below=below)):  # (less of it shows: what stands on it hides its top)
                return True
        return False

    # ------------------------------------------------------------------ frames
    def update(self, img: np.ndarray, stamp: float) -> tuple[list[m.TrackedObject], list[m.ObjectChange] | None,
                                                            m.MotionSegment | None]:
        self.frames += 1
        self._clock(stamp)
        self.width = img.shape[1]
        if self.block_px is None and self.block_scale:
            self.block_px = self.block_scale * self.width
        blobs = sorted(self.segmenter(img, debug=True), key=lambda b: -b.area)  # (debug: the rejected regions
        # too, for the overlay: a few per cent of the segmentation's time)
        self._left_behind(blobs)
        scene = self.segmenter.scene
        self.regions = [m.Region("demonstrator", box) for box in scene.mover_boxes()] + \
            [m.Region("rejected", r.bbox, r.reason) for r in scene.rejected if r.reason != "demonstrator"]
        matched: list[tuple[Track, Blob]] = []
        rest: list[Blob] = []
        mine: dict[str, list[Blob]] = {}
        for blob in blobs:
            label = self.labeller.match(blob) if self.tracks else None
            if label is not None and label in self.tracks:
                mine.setdefault(label, []).append(blob)
            else:
                rest.append(blob)
        for blob in list(rest):  # a block whose hue reads across a colour's edge where it stands is that block
            tr = self._drifted(blob, mine)
            if tr is not None:
                rest.remove(blob)
                rest.extend(mine.get(tr.colour, ()))  # (the demonstrator's regions of its colour, away from it)
                mine[tr.colour] = [blob]
        for label, options in mine.items():
            # a colour may show twice (the block, and a glove of its colour): the block is the region
            # nearest where it was
            tr = self.tracks[label]
            here = np.array([tr.px[0], tr.bbox[1] + tr.bbox[3]])

            def far(b: Blob) -> float:
                return float(np.hypot(self._centre_x(b) - here[0], b.bottom - here[1]))

            best = min(options, key=far)
            # a block at rest does not leap into the demonstrator's hand: a region of the demonstrator's
            # far from where it was seen a moment ago and not over it (a hand of its colour elsewhere) is not
            # it, and the block is hidden this frame. A hand that has just lifted it overlaps where it was;
            # a block hidden for more than a few frames may have been carried off
            if (not tr.moving and best.mover > 0.5 and self.block_px and tr.rest_pos is not None
                    and far(best) > 0.5 * self.block_px and self.frames - tr.last_seen <= 3
                    and not _overlaps(best.bbox, tr.bbox, 0.5 * self.block_px)):
                rest.extend(options)
                continue
            matched.append((tr, best))
            rest.extend(b for b in options if b is not best)
        if self.block_px and self.table_v is not None:
            self._stabilise(matched)
        seen = set()
        for tr, blob in matched:
            seen.add(tr.colour)
            self._observe(tr, blob)
        self._candidates(rest)
        for colour, tr in self.tracks.items():
            if colour not in seen:
                tr.visible = False
                tr.occluded = True
                if tr.moving:
                    tr.still = 0  # a block hidden at rest is taken to stay where it was; one in motion is not
        out = self._segment_motion(stamp)
        if out[1] is not None:
            self._warn_unseen(rest)
        return out

    def _drifted(self, blob: Blob, mine: dict[str, list[Blob]]) -> Track | None:
        """The block that ``blob`` is though its colour reads as another's: a block with no region of its own
        colour this frame (but the demonstrator's, away from it: a hand whose skin reads as the block's
        colour), of a hue within 12 of the blob's, whose box the blob's overlaps (within a quarter block) — a
        wood-grain yellow under a light that turns it orange, read by fixed hue bins. In the
        demonstrator's region (a hand of a block's hue over the block it hides), only a region that is the
        block's box where it was seen (each side within a quarter block): a tower just built, still inside
        the region the hand is carried over by."""
        if not self.block_px:
            return None
        q = 0.25 * self.block_px

        def unseen(t: Track) -> bool:  # (a block in motion: no region of its colour at all)
            own = mine.get(t.colour, ())
            return not own if t.moving else not any(b.mover <= 0.5 or _overlaps(b.bbox, t.bbox, q) for b in own)

        near = [t for t in self.tracks.values() if unseen(t) and t.bbox[2] > 0
                and _hue_dist(t.hue, blob.hue) <= 12 and _overlaps(blob.bbox, t.bbox, q)
                and (blob.mover <= 0.5 or _same_box(blob.bbox, t.bbox, q))]
        return min(near, key=lambda t: _hue_dist(t.hue, blob.hue)) if near else None

    def _left_behind(self, blobs: list[Blob]) -> None:
        """A region of the demonstrator's apart from the frame's border (carried over from where it was) that
        is nothing but blocks — of its pixels, fewer than ``LEFT_BEHIND`` of a block's width squared lie
        outside the tracked blocks' regions in it (a shadow's sliver) — is what the demonstrator left behind,
        not the demonstrator: a hand that put a block down and withdrew (nothing else of the demonstrator's
        within half a block). Its blocks are no longer the demonstrator's, and it is not carried on. (A hand
        resting on a block, a glove of its colour beside it, an arm: more of it lies beyond the blocks.) A
        region inside counts as a block only where its track was (within half a block) and at most a block
        and a half in area: a glove of a block's colour is none."""
        if not self.tracks or not self.block_px:
            return
        scene = self.segmenter.scene
        if scene.ycc is None or scene.mover is None:
            return
        k = scene.scale  # the mask is the segmented image's: frame pixels / k
        h, w = scene.mover.shape
        edge = 2  # (the half-size mask's pixels, in the mask's)
        bp = self.block_px
        boxes = scene.mover_boxes()  # frame pixels
        for box in list(boxes):
            x0, y0, x1, y1 = grid_box(box, k)
            if x0 <= edge or y0 <= edge or x1 >= w - edge or y1 >= h - edge:
                continue  # reaching in from the border
            if any(other != box and _overlaps(other, box, 0.5 * bp) for other in boxes):
                continue  # the rest of the demonstrator is beside it (an arm that the table's edge cuts in two)
            inside = [b for b in blobs if b.mover > 0.5 and _overlaps(b.bbox, box, 0.0)]
            if not inside:
                continue
            if not all(self._its_block(b) for b in inside):
                continue
            rest = scene.mover[y0:y1, x0:x1] > 0
            for b in inside:
                bx0, by0, bx1, by1 = grid_box(b.bbox, k)
                rows = slice(max(0, by0 - y0 - edge), max(0, by1 - y0 + edge))
                rest[rows, max(0, bx0 - x0 - edge):max(0, bx1 - x0 + edge)] = False
            if int(rest.sum()) * k * k < LEFT_BEHIND * bp ** 2:
                for b in inside:
                    b.mover = 0.0
                self.segmenter.release(box)

    def _its_block(self, blob: Blob) -> bool:
        """Is ``blob`` a tracked block as it stands: its colour's, where that block was seen (within half a
        block), no larger than a block and a half?"""
        t = self.tracks.get(self.labeller.match(blob) or "")
        bp = self.block_px or 0.0
        return (t is not None and t.bbox[2] > 0 and blob.area <= 1.5 * bp * bp
                and _overlaps(blob.bbox, t.bbox, 0.5 * bp))

    def _warn_unseen(self, rest: list[Blob]) -> None:
        """When the first states go out: the compact coloured regions of that frame that are no object
        (a block the vision did not take), named, so that a user sees why a net comes out short."""
        from .segment import hue_name

        unseen = [b for b in rest if b.mover <= 0.5 and self._block_like(b)]
        if unseen:
            names = ", ".join(f"a {hue_name(b.hue)} region at pixel ({b.base_centre:.0f}, {b.bottom:.0f})"
                              for b in unseen)
            log.warning("%s: the first rest shows %d block(s) but %d compact coloured region(s): %s never "
                        "became a block (not at rest on the table or a block, or a colour already taken); "
                        "`demonet look` shows what the vision sees", self.demo or "the video", len(self.tracks),
                        len(self.tracks) + len(unseen), names)

    def _stabilise(self, matched: list[tuple[Track, Blob]]) -> None:
        """The camera's offset this frame: the displacement most resting blocks share."""
        bp = self.block_px
        disp = []
        for tr, blob in matched:
            if tr.rest_pos is None:
                continue
            raw = np.array([self._centre_x(blob), blob.bottom])
            occluded = bool(tr.rest_area and blob.area < 0.6 * tr.rest_area)
            # a block the demonstrator touches (or is beside: their regions meet) may be being pushed
            touched = blob.mover > 0.5
            # a block in this motion that is still again (where it was put, or where an arm passing in front
            # of it left it: it never moved) rests as the others do
            moving = tr.moving and tr.still < self.rest_frames
            here = self.rest_pixel(tr) if not tr.moving else self._pixel(
                _median_rows(np.array(list(tr.history)[-self.rest_frames:])))  # where it has been still since
            disp.append((raw - here,
                         0.3 if moving or touched else 0.6 if occluded else 1.0, moving))
        still = [(d, w) for d, w, moving in disp if not moving]
        if not still:  # every block in motion (the only block lifted): never camera motion; the background says
            self._background_offset()
            return
        # the blocks that rest agree on the offset; with fewer than two of them, moving ones have no say
        few = sum(w for _, w in still) < 1.5
        disp = still if few else [(d, w) for d, w, _ in disp]
        limit = max(0.02 * self.width, 0.3 * bp)  # how far a shake takes the camera from its drift
        tol = 0.05 * bp
        # a steady camera (on a tripod: it has not been seen to jump while blocks agreed) is not moved by blocks
        # the demonstrator touches alone: one of them may be being lifted slowly (a robot arm's lift), and an
        # offset that follows it puts every block after off by as much; a shaken camera is followed, for they
        # are then all there is to follow
        if few and max(w for _, w in disp) < 0.6 and self.unsteady < tol:
            return
        if len(disp) >= 2 and self.shift0 is not None:
            # the blocks disagree (one is being pushed, by a hand not touching it in the picture): the
            # background has a say, one vote, as a block at rest would (its registration against the first frame)
            apart = any(_norm(e - d) >= tol for e, _ in disp for d, _ in disp)
            if apart and self.segmenter.shift is not None:
                bgo = np.array(self.segmenter.shift) - self.shift0
                if _norm(bgo - self.drift) <= limit:
                    disp = disp + [(bgo, 1.0)]
        best, key = None, None
        for d, _ in disp + [(self.offset, 0.0)]:
            if _norm(d - self.drift) > limit:
                continue
            support = sum(w for e, w in disp if _norm(e - d) < tol)
            k = (round(support, 3), -float(_norm(d - self.offset)))
            if key is None or k > key:
                best, key = d, k
        if best is None:
            return
        near = [(e, w) for e, w in disp if _norm(e - best) < tol]
        if near:
            ws = np.array([w for _, w in near])
            best = (np.array([e for e, _ in near]) * ws[:, None]).sum(axis=0) / ws.sum()
        if not few:  # how far the camera has been seen to jump frame to frame, while blocks agreed on it
            self.unsteady = max(0.995 * self.unsteady, float(_norm(np.asarray(best, float) - self.offset)))
        self.offset = np.asarray(best, float)
        self.drift = 0.9 * self.drift + 0.1 * self.offset
        if self.frames % 10 == 0 and self.segmenter.shift is not None:  # how the background's registration
            s0 = np.array(self.segmenter.shift) - self.offset  # relates to the blocks' (now and then: it costs)
            if self.shift0 is None or _norm(s0 - self.shift0) < limit:  # a wild match teaches nothing
                self.shift0 = s0 if self.shift0 is None else 0.9 * self.shift0 + 0.1 * s0

    def _background_offset(self) -> None:
        """The camera's offset from the background's registration (the frame against the first), for when
        too few blocks rest to agree on it (one block of a scene, or none, or all in hand)."""
        shift = self.segmenter.shift
        if shift is None:
            return
        if self.shift0 is None:
            self.shift0 = np.array(shift) - self.offset
        offset = np.array(shift) - self.shift0
        if _norm(offset - self.drift) > max(0.02 * self.width, 0.3 * (self.block_px or 0.0)):
            return  # no camera is shaken that far in a frame: a poor match (a scene with little texture)
        self.offset = offset
        self.drift = 0.9 * self.drift + 0.1 * self.offset

    def _candidates(self, blobs: list[Blob]) -> None:
        """Coloured regions that are not (yet) objects: each becomes one once it rests like a block."""
        blobs = [b for b in blobs if b.mover <= 0.5]  # the demonstrator, whatever its colour, is never a block
        if not self.tracks and len(blobs) >= 2:
            self._bootstrap_offset(blobs)
        for blob in blobs:
            best = None
            for c in self.candidates:
                if c.last_seen == self.frames or _hue_dist(c.hue, blob.hue) > 10:
                    continue
                best = c
                break
            if best is None:
                best = Track(id=0, colour="", hue=blob.hue)
                best.anchor = np.array([self._centre_x(blob), blob.bottom]) - self.offset
                self.candidates.append(best)
            best.hue = blob.hue
            self._observe(best, blob, candidate=True)
        self.candidates = [c for c in self.candidates if self.frames - c.last_seen <= self.rest_frames]
        ready = [c for c in self.candidates if c.seen >= self.rest_frames and c.still >= self.rest_frames
                 and c.last_seen == self.frames and self._block_like(c.blob)]
        if not ready:
            return
        if self.block_px is None or self.table_v is None:  # the first objects set the scale and the table line
            here = [c for c in self.candidates if c.last_seen == self.frames and self._block_like(c.blob)]
            self.block_px = self.block_px or float(np.median([c.blob.base_width for c in ready]))
            self.table_v = max(c.blob.bottom - self.offset[1] for c in here)
            # a later demonstration is filmed from wherever the camera is now: register its first
            # blocks on the locations learned so far (as pictures are)
            xs = [(self._centre_x(c.blob) - self.offset[0] - self.width / 2) / self.block_px for c in here]
            dx = register_to_locations(self.labeller, xs)
            self.offset[0] -= dx * self.block_px
            self.drift[0] -= dx * self.block_px
            for c in self.candidates:  # from now on in block widths
                if c.blob is not None:
                    self._observe_pos(c, c.blob)
                    c.history.clear()
                    c.history.extend([c.pos.copy()] * self.still_lag)
            ready = [c for c in ready if self._block_like(c.blob)]
        # lowest first, so that a block on top of a new block finds its support; then left to right
        for c in sorted(ready, key=lambda c: (round(float(c.pos[1])), float(c.pos[0]))):
            if not self._supported(c) or self._is_scenery(c.blob):
                continue
            colour = self.labeller.colour(c.blob, self.learn)
            self.candidates.remove(c)
            if colour in self.tracks:
                continue  # one colour, one block
            self.next_id += 1
            tr = Track(id=self.next_id, colour=colour, hue=c.hue)
            self.tracks[colour] = tr
            self._observe(tr, c.blob)
            tr.history.extend([c.pos.copy()] * self.rest_frames)
            tr.still = c.still
            tr.seen = c.seen
            tr.rest_pos, tr.rest_area, tr.rest_height = c.pos.copy(), c.blob.area, c.blob.bbox[3]
            tr.rest_anchor = None  # settles freely on the mean of its readings until the first state is sent
            if self.in_motion:
                self.motion_start[colour] = tr.rest_pos.copy()

    def _note_scenery(self) -> None:
        """The coloured regions in view as the first states go out that are not blocks, and stand on
        neither the table line nor a block (a thing farther back: the table's blocks stand on its line at
        the start), with no demonstrator within a block of them: the scene's own. (A region on the table
        line may be a block cut out in part for now; what the demonstrator hides may be one, found when it
        leaves.)"""
        reach = self.block_px or 0.0
        movers = self.segmenter.scene.mover_boxes()
        for c in self.candidates:
            if c.last_seen != self.frames or c.blob is None or c.blob.mover > 0 or self._supported(c):
                continue
            if not any(_overlaps(c.blob.bbox, b, reach) for b in movers):
                x, y, w, h = c.blob.bbox
                self.scenery.append(((x - self.offset[0], y - self.offset[1], w, h), c.hue))

    def _is_scenery(self, blob: Blob) -> bool:
        """A region over one that was the scene's own at the first states, of its hue (within a quarter
        block: the camera shakes, the region's edges come and go)."""
        if not self.initial_sent or blob is None:
            return False
        x, y, w, h = blob.bbox
        box = (x - self.offset[0], y - self.offset[1], w, h)
        return any(_hue_dist(hue, blob.hue) <= 10 and _overlaps(box, old, 0.25 * (self.block_px or 0.0))
                   for old, hue in self.scenery)

    def _bootstrap_offset(self, blobs: list[Blob]) -> None:
        """Before there are objects to register on: the camera's offset is the median displacement of
        the candidates from where each was first seen (at the start of a demonstration they all rest)."""
        moves = []
        for blob in blobs:
            for c in self.candidates:
                if c.last_seen == self.frames - 1 and c.anchor is not None and _hue_dist(c.hue, blob.hue) <= 10:
                    moves.append(np.array([self._centre_x(blob), blob.bottom]) - c.anchor)
                    break
        if len(moves) >= 2:
            self.offset = np.median(np.array(moves), axis=0)
            self.drift = self.offset.copy()

    def _block_like(self, blob: Blob | None) -> bool:
        if blob is None:
            return False
        x, y, w, h = blob.bbox
        if not 0.45 < w / max(h, 1.0) < 2.2:
            return False
        bp = self.block_px
        return bp is None or (0.6 * bp < w < 1.9 * bp and 0.5 * bp < h < 2.4 * bp and blob.area > 0.4 * bp * bp)

    def _observe_pos(self, tr: Track, blob: Blob) -> np.ndarray | None:
        if not self.block_px or self.table_v is None:
            return None
        x, y, w, h = blob.bbox
        cx = self._centre_x(blob) - self.offset[0]
        kept = self._kept_side(tr, blob)
        if kept is not None:
            cx = kept
        tr.pos = self.to_blocks(cx, y + h - self.offset[1]) + np.array([0.0, 0.5])
        if not (tr.rest_area and blob.area < 0.6 * tr.rest_area):  # what a hand hides is not its top
            tr.top = float((self.table_v - (y - self.offset[1])) / self.block_px)
        return tr.pos

    def _kept_side(self, tr: Track, blob: Blob) -> float | None:
        """The centre x (no offset) of a block at rest that shows narrower than its widest reading since it
        last moved, with one side where that reading had it: something in front hides the other side (an arm
        withdrawing past it), and the block is where that side says (half that reading's width from it), not
        where its narrowed box's middle is. A block pushed moves both its sides; one that shows whole is placed
        as it shows. (Not as far from the side as its centre was then: that centre may be its front face's
        bottom edge's, which a hand in front hides in part, and the block's place then flickered by a fifth
        of a block under an arm withdrawing past it.)"""
        if tr.moving or not self.block_px:
            return None
        if tr.wide is None:
            return None
        x, w = blob.bbox[0] - self.offset[0], blob.bbox[2]
        full = tr.wide[1] - tr.wide[0]
        if not 0.5 * full <= w < 0.85 * full:
            return None
        at_left, at_right = self._at_sides(tr, blob)
        if at_left == at_right:
            return None
        return x + full / 2 if at_left else x + w - full / 2

    def _at_sides(self, tr: Track, blob: Blob) -> tuple[bool, bool]:
        """Are a reading's left and right sides where the block's widest reading since it last moved has them
        (within a tenth of a block, the camera's offset taken off)? ``tr.wide`` must be known."""
        x, w = blob.bbox[0] - self.offset[0], blob.bbox[2]
        tol = 0.1 * self.block_px
        return abs(x - tr.wide[0]) <= tol, abs(x + w - tr.wide[1]) <= tol

    def _note_width(self, tr: Track, blob: Blob) -> None:
        """Keep a block's widest reading while it is not moving (a block and a third wide at most: a block
        seen a little from the side, never a region of its colour merged with it)."""
        if tr.moving or not self.block_px:
            return
        x, w = blob.bbox[0] - self.offset[0], blob.bbox[2]
        if w <= 1.3 * self.block_px and (tr.wide is None or w > tr.wide[1] - tr.wide[0]):
            tr.wide, tr.wide_pos = (x, x + w), tr.pos.copy()

    def _observe(self, tr: Track, blob: Blob, candidate: bool = False) -> None:
        x, y, w, h = blob.bbox
        tr.visible = True
        tr.seen += 1
        tr.readings += 0 if candidate else 1
        tr.last_seen = self.frames
        tr.area = blob.area
        tr.bbox = blob.bbox
        tr.blob = blob
        # the block's centre in the image: its silhouette's centre when all of it shows; else from the
        # bottom edge, with the height it has when nothing hides it (a hand, or a block on its top face)
        whole = not tr.rest_area or blob.area >= 0.85 * tr.rest_area
        covered = tr.state is not None and tr.state.relation in ("above", "both") and not tr.moving
        full = tr.full_height or max((t.full_height for t in self.tracks.values()), default=0.0)  # equal blocks
        height = (full or h) if covered else h if whole else (tr.rest_height or h)
        tr.px = (x + w / 2 if whole and not covered else self._centre_x(blob), y + h - height / 2)
        if self.block_px and self.table_v is not None:
            pos = self._observe_pos(tr, blob)
        else:  # no scale yet: a candidate's stillness in pixels, as a fraction of its size
            tr.unit = tr.unit or max(w, 1.0)
            pos = (np.array([tr.px[0], y + h]) - self.offset) / tr.unit
            tr.pos = pos
        tr.occluded = bool(tr.rest_area and blob.area < 0.6 * tr.rest_area)
        if not candidate:
            self._note_width(tr, blob)
        hist = tr.history
        lag = self.still_lag
        if len(hist) >= lag + 2:
            # the median of three readings against the median of three ~0.12 s before, so that an edge that
            # flickers by a few pixels in one frame (a textured block's grain under drifted light, a shaken
            # camera's residue) never keeps a block from resting: a block moved is displaced in every one
            now3 = _median_rows(np.array([pos, hist[-1], hist[-2]]))
            ref3 = _median_rows(np.array([hist[-lag], hist[-lag - 1], hist[-lag - 2]]))
            change = float(_norm(now3 - ref3))
        else:
            ref = hist[-lag] if len(hist) >= lag else (hist[0] if hist else pos)
            change = float(_norm(pos - ref))
        tr.still = tr.still + 1 if change < 0.07 else 0
        hist.append(pos.copy())
        if candidate or tr.rest_pos is None or (tr.rest_anchor is None and not tr.occluded and not self.in_motion
                                                and not self.initial_sent):
            return  # a block just found is settling, not moving
        # displaced: the median of the last few readings, so that an edge flickering by a pixel or two
        # (a block's bottom against the block it stands on, under compression) never starts a motion
        k = max(3, int(round(0.1 / self.dt)))
        recent = _median_rows(np.array(list(hist)[-k:])) if len(hist) >= k else pos
        disp = float(_norm(recent - tr.rest_pos))
        # a block standing on another has a noisier bottom edge (where the two meet, compression mixes
        # their colours), so it must be displaced further before it counts as moving
        stacked = tr.state is not None and tr.state.relation in ("below", "both")
        limit = 0.5 if tr.occluded else self.move_threshold * (1.6 if stacked else 1.0)
        if tr.rest_area and blob.area < 0.35 * tr.rest_area and not tr.moving:
            return  # a sliver beside what hides it (an arm passing in front) says little of where it is
        if (not tr.moving and tr.rest_area and blob.area >= UNVEIL_AREA * tr.rest_area
                and 0.0 <= self.stamps[-1] - self.ended_at <= UNVEIL_SECONDS and self._complete(tr, blob)):
            # shortly after a motion, a block that shows more of itself than when it came to rest (what hid
            # it, the demonstrator's arm or gripper, withdrawing), in its widest reading since it last moved
            # and as tall as it rested, stands where it now shows: its rest place is read again, never a
            # motion (its box's middle moves as the rest of it comes into view; a block pushed moves both its
            # sides, and its reading is then not its widest). Its rest area stays what it was (the release of
            # a block put down later is judged against it, as before)
            now = tr.wide_pos.copy()  # (noted with ``wide``: a block pushed slowly keeps its sides within a
            # tenth of a block for a few frames, and its rest stays where they were read)
            tr.rest_pos, tr.over = now, 0
            if tr.rest_anchor is not None:
                tr.rest_anchor = now.copy()
            if self.in_motion and tr.colour in self.motion_start:
                self.motion_start[tr.colour] = now.copy()
            return
        tr.over = tr.over + 1 if disp > limit else 0
        if tr.over >= 2:
            tr.moving = True
            tr.wide = None

    def _complete(self, tr: Track, blob: Blob) -> bool:
        """Is this reading of a block at rest its widest since it last moved (both its sides where that reading
        has them, within a tenth of a block; a block and a third wide at most) and as tall as it came to rest?
        More of it shows then, where it stood: not another part of it (an arm in front of its lower half leaves
        its top, which can be larger than the part it rested as), and not the block pushed (both its sides
        move, while the widest reading keeps them)."""
        if tr.wide is None or not self.block_px or blob.bbox[2] > 1.3 * self.block_px:
            return False
        return all(self._at_sides(tr, blob)) and (not tr.rest_height
                                                  or blob.bbox[3] >= tr.rest_height - 0.1 * self.block_px)

    def _at_rest(self, t: Track) -> bool:
        """Still for the rest time, and if it moved: supported and released (all of it in view again:
        no hand on it)."""
        if t.still < self.rest_frames:
            return False
        return not t.moving or ((self._released(t) or self._bearing(t)) and self._supported(t))

    def _bearing(self, t: Track) -> bool:
        """Does a block still in view stand on ``t`` now? Then less of ``t`` shows than at its rest (its
        top face is hidden), and that is no hand on it."""
        return t.visible and any(o is not t and o.visible and o.still >= self.rest_frames
                                 and self._on(o.pos[0], o.pos[1], t, t.pos[1]) for o in self.tracks.values())

    def _released(self, t: Track) -> bool:
        """In view with at least 70 % of its area at rest: no hand on it (side faces show or hide as a
        block moves across the view, so not more); or in view with no region of the demonstrator's within a
        quarter block of it (a textured block's grain passes less of its paint under a light drifted since
        it rested: what hides it then is no hand)."""
        if not t.visible:
            return False
        if not t.rest_area or t.area >= 0.7 * t.rest_area:
            return True
        q = 0.25 * (self.block_px or 0.0)
        return not any(_overlaps(t.bbox, box, q) for box in self.segmenter.scene.mover_boxes())

    def _segment_motion(self, stamp: float):
        tracks = list(self.tracks.values())
        settled = all(self._at_rest(t) for t in tracks) if tracks else False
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
                seg = self._end_motion(stamp)
        elif settled and not any(t.moving for t in tracks):
            n = self.rest_frames
            for t in tracks:  # at rest: refresh rest positions (against compression noise, never creeping)
                now = np.mean(list(t.history)[-n:], axis=0)
                # never while a hand is on it (it may be being pushed), never creeping from where it settled
                if t.rest_anchor is None:
                    t.rest_pos = now
                elif self._unveiled(t, now, stamp):
                    t.rest_pos, t.rest_anchor, t.rest_area = now, now.copy(), t.area
                elif (t.visible and not t.occluded and (t.blob is None or t.blob.mover <= 0.5)
                      and _norm(now - t.rest_anchor) < 0.03):
                    t.rest_pos = now
                if not t.occluded and t.visible and (t.blob is None or t.blob.mover <= 0.5):
                    # (never while the demonstrator touches it: a hand of its colour would swell it)
                    # its full area shrinks only when a block stands on it (its top face hidden for good);
                    # a hand resting on it must not make the covered area its new normal
                    covered = t.state is not None and t.state.relation in ("above", "both")
                    t.rest_area = (max(t.rest_area * 0.9, t.area) if covered else max(t.rest_area, t.area)) \
                        if t.rest_area else t.area
                    t.rest_height = t.bbox[3]
                    if (self.learn and t.blob is not None and t.blob.mover <= 0.5
                            and self.labeller.match(t.blob) == t.colour):
                        self.labeller.colour(t.blob, True)  # the colour map learns from blocks at rest only
            self._label_states()
            for t in tracks:
                if t.visible and not t.occluded and t.state is not None and t.state.relation in ("none", "below"):
                    t.full_height = t.bbox[3]
            pending = any(c.seen >= 2 and self._block_like(c.blob) and (self.table_v is None or self._supported(c))
                          for c in self.candidates)
            # the first states wait until every object has been read as an object for the rest time:
            # its rest position is then the mean of its own readings, not of the one it was found in
            measured = all(t.readings >= n for t in tracks)
            if not self.initial_sent and tracks and not pending and measured:
                self.initial_sent = True
                self._note_scenery()
                self._number(tracks)
                for t in tracks:
                    t.rest_anchor = t.rest_pos.copy()
                initial = [m.ObjectChange(t.colour, t.state, t.state) for t in sorted(tracks, key=lambda t: t.id)]
        # objects are reported once numbered (with the first states), so an object's id never changes;
        # a block is reported in a state only while nothing moves and it shows as released (no hand on
        # it: a hand grasping it covers part of it before the block itself stirs, and a hand of its own
        # colour swells it instead: so not while it is in the demonstrator's region either)
        objects = [m.TrackedObject(id=t.id, colour=t.colour, centroid=(float(t.px[0]), float(t.px[1])),
                                   bbox=tuple(float(v) for v in t.bbox), moving=t.moving,
                                   state=None if t.moving or self.in_motion or not self._released(t)
                                   or (t.blob is not None and t.blob.mover > 0.5 and t.visible) else t.state)
                   for t in sorted(tracks, key=lambda t: t.id)] if self.initial_sent else []
        return objects, initial, seg

    @staticmethod
    def _number(tracks: list[Track]) -> None:
        """The objects' ids, from left to right (a stack from the top down), as the paper numbers them."""
        from functools import cmp_to_key

        def cmp(a: Track, b: Track) -> int:
            dx = a.rest_pos[0] - b.rest_pos[0]
            if abs(dx) < 0.5:
                return -1 if a.rest_pos[1] > b.rest_pos[1] else 1
            return -1 if dx < 0 else 1

        for i, t in enumerate(sorted(tracks, key=cmp_to_key(cmp))):
            t.id = i + 1

    def _backfill(self, t: Track, stamp: float) -> list[m.TrajectoryPoint]:
        """The path since the block first left its rest (it is flagged moving only two frames later)."""
        dt = self.dt
        back = []
        hist = list(t.history)
        for k, pos in enumerate(reversed(hist[:-1])):
            if _norm(pos - t.rest_pos) <= 0.02 or k > 15:
                break
            back.append(pos)
        pts = [m.TrajectoryPoint(stamp - (len(back) + 1) * dt, float(t.rest_pos[0]), float(t.rest_pos[1]))]
        for i, pos in enumerate(reversed(back)):
            pts.append(m.TrajectoryPoint(stamp - (len(back) - i) * dt, float(pos[0]), float(pos[1])))
        return pts

    def _unveiled(self, t: Track, now: np.ndarray, stamp: float) -> bool:
        """A block that came to rest partly hidden — a robot's gripper still on it as the motion ended, slow to
        let go — and that shows itself more now (``UNVEIL_AREA`` of the area it rested with), still, near
        where it settled: its rest is read again from what shows, shortly after the motion only (so that a
        slow push later is still a push). Else the gripper's last millimetres read as the block's place, and
        the difference as a motion the next time something moves."""
        if stamp - self.ended_at > UNVEIL_SECONDS or not (t.visible and not t.occluded and t.rest_area):
            return False
        recent = np.asarray(list(t.history)[-self.rest_frames:])
        return (t.area >= UNVEIL_AREA * t.rest_area and float(_norm(now - t.rest_anchor)) < 0.3
                and float(np.abs(recent - now).max()) < 0.03)

    def _end_motion(self, stamp: float) -> m.MotionSegment | None:
        tracks = list(self.tracks.values())
        n = self.rest_frames
        self.ended_at = stamp
        for t in tracks:
            t.rest_pos = np.mean(list(t.history)[-n:], axis=0)
            t.rest_anchor = t.rest_pos.copy()
            t.moving = False
            t.over = 0
            t.rest_area = t.area
            t.rest_height = t.bbox[3]
        self.in_motion = False
        self._label_states()

        def displaced(t: Track) -> float:
            """How far it moved; a block that stands as it stood (on the table, or on a block, as before) can
            only have moved along it: a rise or fall of its bottom edge is a set-down from just above (a
            slow hand's last centimetre) or an edge something in front of it hid, never a motion."""
            d = t.rest_pos - self.motion_start.get(t.colour, t.rest_pos)
            was = self.before.get(t.colour)
            if was is not None and t.state is not None and was.relation == t.state.relation:
                return float(abs(d[0]))
            return float(_norm(d))

        disp = {t.colour: displaced(t) for t in tracks}
        moved = max(disp, key=disp.get)
        if disp[moved] < self.move_threshold * 0.8 or not self.before:
            return None  # it settled back where it was: jitter, not a motion
        traj = self._motion_path(self.trajectory.get(moved, []))
        if len(traj) < 3:
            return None
        changes = [m.ObjectChange(t.colour, self.before.get(t.colour, t.state), t.state)
                   for t in sorted(tracks, key=lambda t: t.id) if t.state is not None]
        return m.MotionSegment(object=moved, trajectory=traj, changes=changes)

    def _without_pauses(self, traj: list[m.TrajectoryPoint], still: float = 0.1,
                        pause: float = 0.25) -> list[m.TrajectoryPoint]:
        """The path without the stretches where the block was held still for more than ``pause``
        seconds (a person pausing in mid-air): a motion's kind is its path, not how long someone
        hesitated along it. A pause becomes one frame interval; slow stretches of the path stay.
        "Still" is every reading within ``still`` blocks of the stretch's median (a held block's
        readings scatter by a few hundredths of a block as the hand covers it; the threshold is
        the one a resting block must move by to count as moved)."""
        if len(traj) < 3:
            return traj
        out: list[m.TrajectoryPoint] = []
        shift = 0.0
        i = 0
        while i < len(traj):
            j = i
            while j + 1 < len(traj):
                xs = [p.x for p in traj[i:j + 2]]
                ys = [p.y for p in traj[i:j + 2]]
                cx, cy = float(np.median(xs)), float(np.median(ys))
                if max(np.hypot(x - cx, y - cy) for x, y in zip(xs, ys)) >= still:
                    break
                j += 1
            if j > i and traj[j].t - traj[i].t > pause and j < len(traj) - 1:
                out.append(m.TrajectoryPoint(traj[i].t - shift, traj[i].x, traj[i].y))
                shift += traj[j + 1].t - traj[i].t - self.dt  # the next point comes one interval later
                i = j + 1
                continue
            for k in range(i, j + 1):
                out.append(m.TrajectoryPoint(traj[k].t - shift, traj[k].x, traj[k].y))
            i = j + 1
        return out

    def _motion_path(self, traj: list[m.TrajectoryPoint]) -> list[m.TrajectoryPoint]:
        """A motion's path without its pauses; or all of it where that would leave fewer than three readings: a
        block pushed slowly along (a tap of 0.13 block over half a second) has every reading within the pause
        threshold of their median, and is a push, not a pause."""
        short = self._without_pauses(traj)
        return short if len(short) >= 3 else traj

    def _label_states(self) -> None:
        """A state is (location, relation). A block standing on one block is where that block is (its
        location label), so a stack's top never drifts into a location of its own as it is put down a
        little off-centre; a block on the table, or bridging two blocks, is located by its own position."""
        tracks = sorted((t for t in self.tracks.values() if t.rest_pos is not None), key=lambda t: t.rest_pos[1])
        labels: dict[int, str] = {}
        for t in tracks:
            above = below = False
            supports = []
            for o in tracks:
                if o is t:
                    continue
                if self._on(o.rest_pos[0], o.rest_pos[1], t, t.rest_pos[1], tol=0.3):
                    above = True  # something stands on it
                if self._on(t.rest_pos[0], t.rest_pos[1], o, o.rest_pos[1], tol=0.3):
                    below = True  # it stands on something
                    supports.append(o)
            relation = "both" if above and below else "above" if above else "below" if below else "none"
            if len(supports) == 1 and id(supports[0]) in labels:
                loc = labels[id(supports[0])]
            else:
                loc = self.labeller.location(float(t.rest_pos[0]), self.learn)
            labels[id(t)] = loc
            t.state = m.State(loc, relation)


def states_of_image(labeller: Labeller, img: np.ndarray, block_scale: float | None = None
                    ) -> list[tuple[str, m.State]]:
    """Every block's (colour, state) in one still picture, with the labeller's maps (no learning)."""
    return [(t.colour, t.state) for t in tracks_of_image(labeller, img, block_scale)]


class UnknownColour(ValueError):
    """A picture shows a block of a colour the model has never seen (with ``strict``)."""


SPECK = 0.2  # of a block's width squared: a region smaller is a speck of some other thing's colour, not a block


def picture_regions(blobs: list[Blob]) -> tuple[list[Blob], list[Blob], float]:
    """A still picture's regions that may be blocks, the specks among them that may not, and the block
    width in pixels (the median base width of the block-shaped ones). A speck covers less than ``SPECK``
    of a block's width squared (a block is about 1.4 of it, its top in view): the rim of a bluish mug at
    the table's edge, say (4 % of a block at 320x240 beside the simulator's blocks). A block that anything
    hides that much of could not be placed; a stacked block's strip in a camera's view is larger."""
    shaped = [b for b in blobs if 0.45 < b.bbox[2] / max(b.bbox[3], 1.0) < 2.2] or blobs
    bp = float(np.median([b.base_width for b in shaped])) if shaped else 0.0
    kept = [b for b in blobs if b.area >= SPECK * bp * bp]
    return kept, [b for b in blobs if b.area < SPECK * bp * bp], bp


def tracks_of_image(labeller: Labeller, img: np.ndarray, block_scale: float | None = None,
                    strict: bool = False, register: bool = True) -> list[Track]:
    """Every block of one still picture as a resting track: pixel centre, position, state. The block
    size is the model's (``block_scale``, so that positions are in the units the maps learned), or
    else measured in the picture; ``register``: shift the positions onto the learned locations (a camera
    bumped since), not for a picture taken by another camera, whose blocks lie anywhere."""
    tr = Tracker(labeller, learn=False, block_scale=block_scale)
    tr.width = img.shape[1]
    blobs, _specks, bp = picture_regions(segment(img))
    if not blobs:
        raise ValueError("the picture shows no blocks (nothing saturated and block-sized)")
    # a region of a colour the model never saw that is not of a block's shape and size (a bluish mug under a
    # cool cast) is no block; one of a known colour is kept whatever shows of it (a stacked block's strip)
    # beyond a speck

    def blocklike(b: Blob) -> tuple[bool, float]:
        return (0.45 < b.bbox[2] / max(b.bbox[3], 1.0) < 2.2 and 0.5 * bp < b.bbox[2] < 2.0 * bp
                and b.area > 0.3 * bp * bp, b.area)

    if strict:  # (only where an unknown colour is an error: elsewhere every region is read as before)
        blobs = [b for b in blobs if labeller.match(b) is not None or blocklike(b)[0]]
    if not blobs:
        raise ValueError("the picture shows no blocks (nothing saturated and block-sized)")
    # one block per colour: of a colour's regions, the one of a block's shape and size (then the largest) is
    # the block, whatever lies left of it (a bluish mug beside the blue block)
    best: dict[str, Blob] = {}
    for blob in blobs:
        if strict and labeller.match(blob) is None:  # before duplicates are dropped: an unknown colour never hides
            from .segment import hue_name

            raise UnknownColour(f"a {hue_name(blob.hue)} block (hue {blob.hue:.0f}) whose colour the model has "
                                "never seen")
        colour = labeller.colour(blob, False)
        if colour not in best or blocklike(blob) > blocklike(best[colour]):
            best[colour] = blob
    chosen = list(best.values())
    tr.block_px = block_scale * tr.width if block_scale else float(np.median([b.base_width for b in chosen]))
    tr.table_v = max(b.bottom for b in chosen)
    height = max(b.bbox[3] for b in chosen)  # a block's full height (one that nothing hides)
    for colour, blob in sorted(best.items(), key=lambda cb: (cb[1].centroid[0], cb[1].centroid[1])):
        t = Track(id=len(tr.tracks) + 1, colour=colour)
        x, y, w, h = blob.bbox
        cx = tr._centre_x(blob)
        t.px = (cx, y + h - height / 2)
        t.bbox, t.area, t.blob = blob.bbox, blob.area, blob
        t.rest_pos = tr.to_blocks(cx, y + h) + np.array([0.0, 0.5])
        t.top = float((tr.table_v - y) / tr.block_px)
        tr.tracks[colour] = t
    dx = register_to_locations(labeller, [float(t.rest_pos[0]) for t in tr.tracks.values()]) if register else 0.0
    for t in tr.tracks.values():
        t.rest_pos[0] += dx
    tr._label_states()
    return sorted(tr.tracks.values(), key=lambda t: t.id)


def register_to_locations(labeller: Labeller, xs: list[float], reach: float = 0.3) -> float:
    """A picture is taken from wherever the (hand-held, bumped) camera is then, not from where it was when
    the maps learned: the horizontal shift, within ``reach`` block, that brings the picture's blocks
    nearest the learned locations (a 1-D registration on the labeller's location prototypes). 0 when the
    labeller has none."""
    protos = labeller.location_prototypes()
    if not protos or not xs:
        return 0.0
    p = np.asarray(protos, float)
    x = np.asarray(xs, float)
    best, cost = 0.0, None
    for dx in np.linspace(-reach, reach, 25):
        d = np.abs((x + dx)[:, None] - p[None, :]).min(axis=1)
        c = float(np.minimum(d, 0.5) ** 2 @ np.ones(len(d))) + 1e-3 * abs(dx)
        if cost is None or c < cost - 1e-9:
            best, cost = float(dx), c
    return best
