"""The vision stage on the simulator's demonstration videos, against the simulator's ground truth."""

import json

import numpy as np
import pytest

from demonet.plugins import manager
from demonet.sources import SourceError, VideoSource

IMPLS = ["som", "grid"]


def run(impl, video, **options):
    vis = manager().create("vision", impl, options)
    frames = []
    for fr in VideoSource({"path": str(video)}).frames():
        frames.append(vis.process(fr))
    return vis, frames


def segments(obs):
    return [o.segment for o in obs if o.segment is not None]


@pytest.mark.parametrize("impl", IMPLS)
def test_resting_blocks_are_tracked_within_a_tenth_of_a_block(paper_videos, impl):
    d = paper_videos["3block-exact"]
    truth = json.loads((d / "3block-exact.truth.json").read_text())
    vis, obs = run(impl, d / "3block-exact.mp4")
    block_px = vis.tracker.block_px
    errors = []
    ids = {}
    for o, ft in zip(obs, truth["frames"]):
        moving = {m["block"] for m in truth["moves"] if m["first_frame"] <= ft["frame"] <= m["last_frame"]}
        for t in o.objects:
            ids.setdefault(t.colour, set()).add(t.id)
            if t.colour in moving or t.colour not in ft["pixels"]:
                continue
            errors.append(np.linalg.norm(np.array(t.centroid) - ft["pixels"][t.colour]) / block_px)
    assert len(errors) > 300
    assert np.percentile(errors, 95) < 0.1, np.percentile(errors, 95)
    assert all(len(v) == 1 for v in ids.values())  # each block keeps one id throughout


@pytest.mark.parametrize("impl", IMPLS)
def test_the_papers_motions_and_state_changes_come_out_of_each_video(paper_videos, impl):
    for name in ("2block-exact", "2block-tap", "3block-exact", "3block-other"):
        truth = json.loads((paper_videos[name] / f"{name}.truth.json").read_text())
        _, obs = run(impl, paper_videos[name] / f"{name}.mp4")
        segs = segments(obs)
        # one segment per move, the tap included, and nothing from a hand passing over a block
        assert [s.object for s in segs] == [m["block"] for m in truth["moves"]], name
        for s, mv in zip(segs, truth["moves"]):
            moved = next(c for c in s.changes if c.object == s.object)
            if mv["tap"]:
                assert moved.before == moved.after  # a tap leaves the block in its state
            else:
                assert moved.before != moved.after
            if mv["onto"]:
                assert moved.after.relation == "below"
                for b in mv["onto"]:
                    assert next(c for c in s.changes if c.object == b).after.relation == "above"
        assert sum(o.initial is not None for o in obs) == 1 and obs[-1].eos


def test_the_tap_is_a_small_motion_of_its_own(paper_videos):
    _, obs = run("som", paper_videos["2block-tap"] / "2block-tap.mp4")
    tap = segments(obs)[1]
    xs = [p.x for p in tap.trajectory]
    assert 0.08 < abs(xs[-1] - xs[0]) < 0.3


def test_states_are_the_same_places_across_videos_and_pictures(paper_videos, paper_models):
    vis = manager().create("vision", "som", {"model_dir": str(paper_models["2block+tap"]), "learn": False})
    start = vis.states_in_image(paper_videos["2block-greenblue"] / "initial.png")
    goal = vis.states_in_image(paper_videos["2block-greenblue"] / "final.png")
    assert sorted(s.key for _, s in start) == ["L|none", "R|none"]
    assert sorted(s.key for _, s in goal) == ["C|above", "C|below"]


def test_every_frame_size_the_camera_offers(tmp_path):
    sim = manager().create("robot", "dmcontrol", {})
    for size in ("320x240", "640x480"):
        paths = sim.demonstrate("2block-exact", tmp_path / size, size=size)
        _, obs = run("som", paths["video"])
        assert [s.object for s in segments(obs)] == ["red", "blue"], size


def test_bad_input_is_a_clear_error(tmp_path):
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(b"\x00\x01 not a video at all" * 50)
    with pytest.raises(SourceError, match="cannot open|no frames"):
        list(VideoSource({"path": str(bad)}).frames())
    blank = tmp_path / "blank.png"
    import cv2

    cv2.imwrite(str(blank), np.full((240, 320, 3), 128, np.uint8))
    vis = manager().create("vision", "som", {})
    with pytest.raises(ValueError, match="no blocks"):
        vis.states_in_image(blank)


@pytest.mark.parametrize("impl", IMPLS)
def test_on_a_recorded_stream_through_demonet_testing(run_stage, impl):
    from pathlib import Path

    data = Path(__file__).resolve().parents[3] / "tests" / "data" / "3block-exact.mcap"
    out = run_stage("vision", impl, data)
    segs = [o.segment.object for o in out["observations"] if o.segment]
    assert segs == ["red", "blue", "green"] and out["dropped"] == out["errors"] == 0
    assert out["observations"][-1].eos


def drawn_video(path, seed=0):
    """A video that is not the simulator's: OpenCV-drawn blocks on an unevenly lit grey table, a
    skin-toned hand that carries the yellow block and hides it completely for a moment, sensor noise
    and JPEG compression on every frame."""
    import cv2

    rng = np.random.default_rng(seed)
    w, h, s = 320, 240, 30
    yy, xx = np.mgrid[0:h, 0:w]
    base = (90 + 60 * xx / w + 20 * (yy > 120)).astype(np.float32)  # uneven light, a table
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30, (w, h))
    for f in range(110):
        img = np.repeat(base[:, :, None], 3, axis=2)
        t = np.clip((f - 30) / 30, 0, 1)
        ease = 10 * t ** 3 - 15 * t ** 4 + 6 * t ** 5
        yx = 60 + 90 * ease
        ybot = 180 - 40 * np.sin(np.pi * ease)
        cv2.rectangle(img, (240, 180 - s), (240 + s, 180), (200, 60, 20), -1)            # blue, resting
        cv2.rectangle(img, (int(yx), int(ybot - s)), (int(yx + s), int(ybot)), (20, 200, 230), -1)  # yellow
        if 20 <= f < 75:  # the hand: down over the yellow block, along with it, then away
            hx = int(yx) - 4
            top = -10 if f < 25 or f > 68 else int(ybot - s) - 60
            bottom = int(ybot - s * 0.55) if not 42 <= f < 47 else int(ybot) + 3  # hides it all, for a moment
            cv2.rectangle(img, (hx, top), (hx + s + 8, bottom), (140, 170, 220), -1)
        img = np.clip(img + rng.normal(0, 4, img.shape), 0, 255).astype(np.uint8)
        img = cv2.imdecode(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 60])[1], cv2.IMREAD_COLOR)
        writer.write(img)
    writer.release()


@pytest.mark.parametrize("impl", IMPLS)
def test_a_video_not_from_the_simulator_drawn_noisy_and_compressed(tmp_path, impl):
    drawn_video(tmp_path / "drawn.mp4")
    _, obs = run(impl, tmp_path / "drawn.mp4")
    segs = segments(obs)
    assert [s.object for s in segs] == ["yellow"]
    moved = next(c for c in segs[0].changes if c.object == "yellow")
    still = next(c for c in segs[0].changes if c.object == "blue")
    assert moved.before != moved.after and still.before == still.after
    ids = {(t.colour, t.id) for o in obs for t in o.objects}
    assert ids == {("yellow", 1), ("blue", 2)}  # the hidden block kept its id
    xs = [p.x for p in segs[0].trajectory]
    assert 2.5 < xs[-1] - xs[0] < 3.5  # 90 px = 3 block widths


def test_a_picture_with_an_unknown_colour_is_refused_even_beside_a_known_one():
    """strict_colours: a block of a colour never learned is an error, also when the nearest learned colour is
    already in the picture (it used to be dropped as a second block of that colour, silently)."""
    import numpy as np
    import pytest

    from demonet.vision import Blob, UnknownColour
    from demonet.vision.tracker import tracks_of_image
    from demonet_vision_som.backend import SomLabeller

    img = np.full((240, 320, 3), 120, np.uint8)
    img[150:180, 60:90] = (20, 20, 200)    # red (BGR)
    img[150:180, 200:230] = (0, 140, 255)  # orange, to its right
    lab = SomLabeller()
    lab.colour(Blob(hue=2.0, lab=(0.5, 0.3), bbox=(0, 0, 1, 1), area=1, centroid=(0, 0), base_width=1,
                    base_centre=0), True)  # the model knows red only
    # not strict: orange is a block of its own hue's name (it used to be read as a second red, and dropped)
    assert sorted(t.colour for t in tracks_of_image(lab, img)) == ["orange", "red"]
    with pytest.raises(UnknownColour, match="never seen"):
        tracks_of_image(lab, img, strict=True)


def _table_scene(thing=None):
    """A grey table with a red and a green block; ``thing``: a bluish region (x, y, w, h) of something else."""
    import numpy as np

    img = np.full((240, 320, 3), (150, 160, 165), np.uint8)
    img[60:240] = (120, 135, 150)
    img[120:150, 60:90] = (30, 30, 200)
    img[120:150, 220:250] = (40, 170, 40)
    if thing is not None:
        x, y, w, h = thing
        img[y:y + h, x:x + w] = (170, 110, 60)
    return img


def _colours_seen(things):
    from demonet.vision.tracker import Tracker
    from demonet_vision_som.backend import SomLabeller

    tr = Tracker(SomLabeller(), learn=True)
    seen = set()
    for i, thing in enumerate(things):
        objs, _initial, _seg = tr.update(_table_scene(thing), i / 30)
        seen |= {o.colour for o in objs}
    return seen


def test_a_coloured_thing_of_the_scene_never_becomes_a_block_later_where_a_block_uncovered_does():
    """A bluish mug behind a stack: above the table line and not block-shaped as the first states go out,
    block-sized and down on a block later as its region comes and goes (the simulator's clutter, 320x240:
    som grew a colour for it and read it on the stack). What was the scene's own then is never a new block;
    a block where nothing was is found, and so is one on the table line cut out in part at first."""
    grows = [(70, 60, 10, 26)] * 40 + [(60, 90, 30, 30)] * 40
    assert _colours_seen(grows) == {"red", "green"}
    uncovered = [None] * 40 + [(60, 90, 30, 30)] * 40
    assert _colours_seen(uncovered) == {"red", "green", "blue"}
    in_part = [(140, 140, 10, 10)] * 40 + [(130, 120, 30, 30)] * 40  # on the table line: a block, in part
    assert _colours_seen(in_part) == {"red", "green", "blue"}


def test_a_speck_of_a_blocks_colour_in_a_picture_is_no_block_and_look_says_so():
    from demonet.vision.look import look_image
    from demonet.vision.tracker import tracks_of_image
    from demonet_vision_som.backend import SomLabeller

    img = _table_scene((100, 80, 6, 8))  # 48 px beside blocks of 900: a mug's rim at the table's edge
    assert sorted(t.colour for t in tracks_of_image(SomLabeller(), img)) == ["green", "red"]
    look = look_image(img)
    assert [r.reason for r in look.rejected if r.reason == "too small"] == ["too small"]
    assert "2 blocks" in look.summary()


def test_a_block_whose_hue_reads_across_a_colour_edge_stays_one_block():
    """grid names colours by fixed hue bins: a wood-grain yellow at rest read now and then as orange (the
    drawn renderer's wood under a red glove's light) was a second block on the first one's place, never still
    once hidden, so the last carry of the film never ended. A region at a block's place, of a hue within 12
    of it, is that block whatever its colour reads."""
    import cv2
    import numpy as np

    from demonet.vision.tracker import Tracker
    from demonet_vision_som.backend import GridLabeller

    def frame(hue):
        img = _table_scene()
        img[120:150, 220:250] = cv2.cvtColor(np.uint8([[[hue, 200, 210]]]), cv2.COLOR_HSV2BGR)[0, 0]
        return img

    tr = Tracker(GridLabeller(), learn=True)
    seen = set()
    for i in range(120):  # read as 23 (yellow), every third frame after the first states as 19 (orange)
        objs, _initial, _seg = tr.update(frame(20 if i < 40 or i % 3 else 17), i / 30)
        seen |= {(o.colour, o.id) for o in objs}
    assert {c for c, _ in seen} == {"red", "yellow"} and len(seen) == 2  # (the green block painted over)


def test_a_block_half_hidden_by_an_arm_in_front_stays_where_its_other_side_says():
    """A grey arm reaching down from the top hides the green block's right third, and withdraws a little
    and comes back (the NAO-style arm leaving the stack it built: the block's box flickered between two
    widths, its middle 0.12 block apart, and a tap came of it). The block's left side stays where it was,
    so the block is where that side says: it never moves, and no motion is seen."""
    from demonet.vision.tracker import Tracker
    from demonet_vision_som.backend import SomLabeller

    tr = Tracker(SomLabeller(), learn=True)
    segments, xs = [], []
    for i in range(150):
        img = _table_scene()
        if i >= 40:
            edge = 240 if (i // 3) % 2 else 245  # the arm's side over the block (it spans 220-250)
            img[0:152, edge:edge + 50] = (70, 70, 75)
        _objs, _initial, seg = tr.update(img, i / 30)
        segments += [seg] if seg else []
        if i >= 40:
            xs.append(float(tr.tracks["green"].pos[0]))
    assert not segments and not tr.tracks["green"].moving
    assert max(xs) - min(xs) < 0.05, (min(xs), max(xs))


def _put_down_and_tap(i: int, tap_at: int = 160):
    """A grey arm from the top carries the red block from x 60 to 140 (frames 60-89) and stays on its right
    quarter as it lets go (to frame 110), then withdraws to the right; from ``tap_at`` something pushes the
    block 5 px (a sixth of a block) to the left from beside its right side and goes: at 160 a hand that comes
    down for it, two seconds after the motion ended; before 130 the arm itself, straight on from withdrawing,
    while the block still shows more of itself than it came to rest with."""
    import numpy as np

    img = np.full((240, 320, 3), (150, 160, 165), np.uint8)
    img[60:240] = (120, 135, 150)
    img[120:150, 220:250] = (40, 170, 40)
    arm = None
    x: int | None = 60
    if 40 <= i < 60:
        arm = (65, 85, 0, min(120, 63 + 3 * (i - 40)))
    elif 60 <= i < 90:
        f = (i - 60) / 29
        cx, lift = int(round(60 + 80 * f)), int(round(30 * np.sin(np.pi * f)))
        img[120 - lift:150 - lift, cx:cx + 30] = (30, 30, 200)
        arm, x = (cx + 5, cx + 25, 0, 120 - lift), None
    elif i >= 90:
        x = 140 if i < tap_at else 140 - min(5, (i - tap_at) // 2)
    if x is not None:
        img[120:150, x:x + 30] = (30, 30, 200)
    early = tap_at < 130
    if 90 <= i < (tap_at if early else 130):
        a0 = 162 + (0 if i < 110 else 2 * (i - 110))
        arm = (a0, a0 + 18, 0, 150)
    if early and tap_at <= i < tap_at + 30:
        arm = (x + 30, x + 48, 0, 150 if i < tap_at + 20 else max(0, 150 - 15 * (i - tap_at - 20)))
    if not early and 150 <= i < 185:
        side = 170 if i < 160 else x + 30
        arm = (side, side + 18, 0, min(150, 60 + 12 * (i - 150)) if i < 175 else max(0, 150 - 15 * (i - 175)))
    if arm is not None:
        x0, x1, y0, y1 = arm
        img[y0:y1, x0:x1] = (70, 70, 75)
    return img


@pytest.mark.parametrize("tap_at", [160, 114])
def test_a_block_the_arm_still_hid_as_it_let_go_is_no_tap_as_the_arm_withdraws_and_a_tap_later_is(tap_at):
    """The NAO-style arm leaving the block it put down (the simulator under every webcam condition, the
    two-stacks film): the block came to rest with the gripper over a quarter of it, and as the arm withdrew
    its box's middle moved a seventh of a block with the side that showed: a tap was seen that nobody made.
    The block shows more of itself than when it came to rest, shortly after the motion, in its widest
    reading: it stands where it now shows. A tap is still a motion: a hand's two seconds later, and the
    arm's own straight on from withdrawing, within that time (the pushed block moves both its sides)."""
    from demonet.vision.tracker import Tracker
    from demonet_vision_som.backend import SomLabeller

    tr = Tracker(SomLabeller(), learn=True)
    segments = []
    for i in range(240):
        _objs, _initial, seg = tr.update(_put_down_and_tap(i, tap_at), i / 30)
        if seg is not None:
            segments.append((i, seg.object, {c.object: (c.before.location, c.after.location) for c in seg.changes
                                             if c.before != c.after}))
    assert [s[1] for s in segments] == ["red", "red"], segments
    (put_at, _, put), (tapped_at, _, tap) = segments
    assert put["red"][0] != put["red"][1] and put_at < 110  # carried from one place to another
    assert tap_at <= tapped_at and not tap  # the tap: the block where it was, a motion all the same


def test_a_pause_in_a_path_is_dropped_and_a_slow_push_is_not_a_pause():
    """A block held still in mid-air for half a second (its readings scattering by a few hundredths) is a
    pause: the path keeps one frame of it. A block pushed 0.14 block along over half a second, its readings
    within 0.1 block of their median all the way, would be all pause: its path is all of it."""
    import numpy as np

    from demonet.contract import messages as m
    from demonet.vision.tracker import Tracker
    from demonet_vision_som.backend import SomLabeller

    tr = Tracker(SomLabeller(), learn=True)
    tr.dt = 1 / 30
    rng = np.random.default_rng(3)
    lift = [(0.0, 0.5 + 0.1 * k) for k in range(6)]
    held = [(0.02 * rng.standard_normal(), 1.1 + 0.02 * rng.standard_normal()) for _ in range(15)]
    put = [(0.3 * k, 1.1) for k in range(1, 6)]
    path = [m.TrajectoryPoint(i / 30, x, y) for i, (x, y) in enumerate(lift + held + put)]
    assert len(tr._without_pauses(path)) == len(lift) + 1 + len(put)
    push = [m.TrajectoryPoint(i / 30, 0.03 + 0.14 * i / 16 + 0.02 * rng.standard_normal(), 0.5) for i in range(17)]
    assert len(tr._motion_path(push)) == len(push)


@pytest.mark.parametrize("size,scale", [((320, 240), 1), ((640, 480), 2), ((1280, 720), 4)])
def test_what_the_hand_left_behind_is_released_and_a_hand_holding_a_block_is_not(size, scale):
    """The demonstrator's region carried over apart from the border: a hand's worth of it around a tracked
    block is the demonstrator still (at every frame size: the mask is the segmented image's, ``scale``
    times smaller than the frame); a region that is the block and no more is what the hand left behind."""
    import numpy as np

    from demonet.vision.segment import Blob, Scene
    from demonet.vision.tracker import Track, Tracker

    class One:
        def match(self, b):
            return "red"

    def left(region):  # region: frame pixels (x, y, w, h) of the carried mask
        tr = Tracker(One())
        tr.block_px = 40.0
        tr.tracks = {"red": Track(id=1, colour="red", bbox=(144.0, 152.0, 40.0, 40.0))}
        k = 2 * scale
        half = np.zeros((size[1] // k, size[0] // k), np.uint8)
        x, y, w, h = (v // k for v in region)
        half[y:y + h, x:x + w] = 255
        mover = np.repeat(np.repeat(half, 2, 0), 2, 1)
        tr.segmenter.scene = Scene(mover=mover, mover_half=half, ycc=np.zeros((*mover.shape, 3), np.uint8),
                                   scale=scale)
        held = Blob(hue=0.0, lab=(0, 0), bbox=(144.0, 152.0, 40.0, 40.0), area=1600.0, centroid=(164.0, 172.0),
                    mover=1.0)
        tr._left_behind([held])
        return held.mover == 0.0, bool(tr.segmenter.scene.mover_boxes())

    assert left((104, 104, 120, 120)) == (False, True)  # a hand around the block
    assert left((144, 152, 40, 40)) == (True, False)  # the block alone (its box on the mask's grid)
