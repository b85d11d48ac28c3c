"""The segmentation's shortcuts give the library's values to the bit (demonet.perception.vision.segment and
.tracker: each is called per block per frame, where numpy's and OpenCV's general entry points cost more than
the arithmetic), a video's demonstrator boxes are the regions of its mask, and a hand as light as the wall it
reaches in over is the demonstrator."""

from __future__ import annotations

import importlib

import cv2
import numpy as np

from demonet.perception.vision.tracker import _norm

seg = importlib.import_module("demonet.perception.vision.segment")  # (the package's `segment` is the function)


def test_the_small_medians_and_norms_are_numpys_to_the_bit():
    rng = np.random.default_rng(5)
    for n in range(1, 40):
        a = rng.normal(size=n) * 10
        assert float(seg._median_rows(a)) == float(np.median(a))
        ints = rng.integers(-50, 50, size=n)
        assert float(seg._median_rows(ints)) == float(np.median(ints))
        rows = rng.normal(size=(n, 2))
        assert (seg._median_rows(rows) == np.median(rows, axis=0)).all()
    for v in (rng.normal(size=2), rng.normal(size=2).astype(np.float32), np.array([3, 4]), [1.5, -2.0],
              rng.normal(size=(2, 2))):
        got, want = _norm(v), np.linalg.norm(v)
        assert got == want and np.asarray(got).dtype == np.asarray(want).dtype


def test_a_hue_median_by_the_turned_histogram_is_the_offsets_median():
    rng = np.random.default_rng(6)
    for _ in range(300):
        mode = float(rng.uniform(0, 180))
        hues = ((rng.normal(mode, rng.uniform(1, 30), size=int(rng.integers(1, 400)))) % 180).astype(np.uint8)
        off = (hues.astype(np.int16) - int(round(mode)) + 90) % 180  # (the direct way)
        counts = np.cumsum(np.bincount(off, minlength=180))
        want = float(np.searchsorted(counts, counts[-1] / 2.0)) - 90.0 + (mode - round(mode))
        # (the histogram as the blob takes it: OpenCV's, of the hues under a mask, among others not counted)
        img = np.concatenate([hues, rng.integers(0, 180, len(hues), dtype=np.uint8)]).reshape(1, -1)
        mask = np.concatenate([np.full(len(hues), 255, np.uint8), np.zeros(len(hues), np.uint8)]).reshape(1, -1)
        hist = cv2.calcHist([img], [0], mask, [180], [0, 180]).ravel()
        assert (hist == np.bincount(hues, minlength=180)).all()
        assert seg._median_offset(hist, mode) == want


def test_a_pixels_lab_colour_is_the_same_alone_or_in_a_row():
    """OpenCV converts a 1x1 image to Lab by another path (13 times slower): a row of copies gives its values."""
    rng = np.random.default_rng(7)
    for p in rng.integers(0, 256, (3000, 3), dtype=np.uint8):
        alone = cv2.cvtColor(p.reshape(1, 1, 3), cv2.COLOR_BGR2LAB)[0, 0]
        assert (cv2.cvtColor(np.repeat(p.reshape(1, 1, 3), 8, axis=1), cv2.COLOR_BGR2LAB)[0, 0] == alone).all()


def test_the_demonstrators_boxes_are_the_regions_of_its_mask():
    """A hand reaching in from the border over two frames: the boxes the segmentation keeps from its own
    regions are those of the demonstrator's mask, at even and at odd frame sizes."""
    for w, h in ((320, 240), (321, 241), (640, 480)):
        frame = np.full((h, w, 3), (150, 160, 170), np.uint8)
        for x in (40, 120, 200):
            cv2.rectangle(frame, (x * w // 320, 150 * h // 240), (x * w // 320 + 24 * w // 320, 174 * h // 240),
                          (40, 40, 200), -1)
        s = seg.Segmenter()
        s(frame)
        hand = frame.copy()
        cv2.rectangle(hand, (0, 60 * h // 240), (90 * w // 320, 110 * h // 240), (120, 170, 230), -1)
        cv2.rectangle(hand, (w - 60 * w // 320, 0), (w - 1, 70 * h // 240), (90, 90, 90), -1)
        s(hand)
        kept = s.scene.boxes
        s.scene.boxes = None
        boxes = s.scene.mover_boxes()  # from the mask itself
        assert len(boxes) == 2 and sorted(boxes) == sorted(kept if kept is not None else boxes)


def test_a_hand_as_light_as_the_wall_it_reaches_in_over_is_the_demonstrator():
    """Skin over a grey wall of its own lightness (the OpenCV renderer's hand, under shake): it has come in
    by its colour, not by its luma, and is the demonstrator, not a coloured region of the scene."""
    wall, table, skin = (150, 160, 165), (120, 135, 150), (112, 157, 205)  # BGR
    ycc = cv2.cvtColor(np.uint8([[wall, skin]]), cv2.COLOR_BGR2YCrCb)[0]
    assert abs(int(ycc[0, 0]) - int(ycc[1, 0])) < 10  # as light as the wall

    def frame(reach):
        img = np.full((240, 320, 3), wall, np.uint8)
        img[100:] = table
        img[130:160, 60:90] = (30, 30, 200)
        img[130:160, 220:250] = (40, 170, 40)
        if reach:
            img[:reach, 120:150] = skin
        return img

    s = seg.Segmenter()
    for i in range(12):
        s(frame(0))
    for reach in range(10, 120, 5):
        blobs = s(frame(reach))
    hand = [b for b in blobs if b.bbox[1] == 0]
    assert hand and all(b.mover > 0.5 for b in hand), [(b.bbox, b.mover) for b in blobs]
    assert any(x <= 125 and x + w >= 145 and y == 0 for x, y, w, h in s.scene.mover_boxes())
