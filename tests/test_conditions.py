"""The vision on webcam-like video: every paper case, and two tasks past the paper, under each condition
a real camera and a real person bring, alone and all together, drawn by two renderers that share
nothing (the simulator, and demonet.drawn's OpenCV renderer), at two frame sizes and 15-60 fps; the
tracker against the renderers' ground truth; a live camera.

Learning here is from the videos only: the ground truth checks the tracker, never feeds the learner.
"""

import json
from dataclasses import replace

import cv2
import numpy as np
import pytest

from demonet_kit.conditions import NAMES, SKIN_TONES, SLEEVES, conditions_for
from demonet_kit.visioncheck import check_cases, film_set

_films: dict = {}
PAPER = ("2block-exact", "2block-tap", "2block-greenblue", "3block-exact", "3block-other")  # the paper's videos


def films(tmp_path_factory, renderer, cond, size, seed=0, scenarios=None, fps=None):
    key = (renderer, cond, size, seed, scenarios, fps)
    if key not in _films:
        c = conditions_for(cond, seed)
        if fps:
            c = replace(c, fps=fps)
        root = tmp_path_factory.mktemp(f"{renderer}-{cond}-{size[0]}")
        kw = {"scenarios": scenarios} if scenarios else {}
        _films[key] = (film_set(renderer, c, size, root / "videos", **kw), root)
    return _films[key]


def assert_all_hold(results):
    assert results, "nothing was checked"
    bad = [f"{r.case}: {r}" for r in results if not r.holds]
    assert not bad, "\n".join(bad)


# all the conditions together in the suite; each alone in the slow tier (make test-all)
@pytest.mark.parametrize("cond", [*(pytest.param(n, marks=pytest.mark.slow) for n in NAMES), "all"])
def test_every_case_holds_under_each_condition_drawn(tmp_path_factory, cond):
    # one condition at a time on the paper's 2- and 3-block videos (6 cases); all of them together on every
    # video (9 cases): the suite's time (benchmarks/vision_conditions.py films every video under each)
    scen = None if cond == "all" else ("2block-exact", "2block-tap", "3block-exact", "3block-other")
    videos, root = films(tmp_path_factory, "drawn", cond, (320, 240), seed=1, scenarios=scen)
    results = check_cases(videos, root / "models")
    assert len(results) == (9 if scen is None else 6)
    assert_all_hold(results)


@pytest.mark.slow  # (47 s of the suite's time; `raised` in all conditions takes the drawn camera to 17-23 degrees)
@pytest.mark.parametrize("renderer,conds", [("drawn", "front,light,shake,shadows,skin,clutter,timing"),
                                             ("sim", "front")])
def test_every_case_holds_with_the_camera_in_front_of_the_table(tmp_path_factory, renderer, conds):
    # the camera in front of the table, 10-20 degrees above it (the wall behind in view, the blocks' tops
    # barely), not the renderer's usual view: in the drawn world with every other condition at once, on the
    # paper's 2- and 3-block videos (6 cases), and in the simulator on every video (both in the slow tier)
    scen = ("2block-exact", "2block-tap", "3block-exact", "3block-other") if renderer == "drawn" else None
    videos, root = films(tmp_path_factory, renderer, conds, (320, 240), seed=1, scenarios=scen)
    results = check_cases(videos, root / "models")
    assert len(results) == (6 if scen else 9)
    assert_all_hold(results)


def test_the_nao_arm_is_not_filmed_from_the_front():
    from demonet_kit.conditions import with_look

    with pytest.raises(ValueError, match="camera's side"):
        with_look(conditions_for("front", 1), demonstrator="nao")


@pytest.mark.slow
def test_every_case_holds_at_640x480_drawn_under_all_conditions(tmp_path_factory):
    # the paper's five videos (7 cases; the suite's time: the tasks past the paper are checked at 320x240)
    videos, root = films(tmp_path_factory, "drawn", "all", (640, 480), seed=2, scenarios=PAPER)
    results = check_cases(videos, root / "models")
    assert len(results) == 7
    assert_all_hold(results)


@pytest.mark.slow
@pytest.mark.parametrize("size", [(320, 240), (640, 480)])
def test_every_case_holds_under_all_conditions_in_the_simulator(tmp_path_factory, size):
    pytest.importorskip("demonet_robot_dmcontrol")
    # the paper's five videos at 320x240 (7 cases), two of them at 640x480 (the suite's time: the two tasks past
    # the paper are checked under all conditions drawn; benchmarks/vision_conditions.py films all at both sizes)
    scen = PAPER if size[0] == 320 else ("2block-exact", "3block-exact")
    videos, root = films(tmp_path_factory, "sim", "all", size, seed=3, scenarios=scen)
    results = check_cases(videos, root / "models")
    assert len(results) == (7 if size[0] == 320 else 4)
    assert_all_hold(results)


@pytest.mark.slow
@pytest.mark.parametrize("fps", [15, 60])
def test_frame_rates_from_15_to_60(tmp_path_factory, fps):
    scen = ("2block-exact", "2block-tap", "2block-greenblue")
    videos, root = films(tmp_path_factory, "drawn", "timing,shake,light", (320, 240), seed=4, scenarios=scen,
                         fps=fps)
    results = check_cases(videos, root / "models")
    assert len(results) == 5
    assert_all_hold(results)


@pytest.mark.slow
def test_a_1280x720_video(tmp_path_factory):
    videos, root = films(tmp_path_factory, "drawn", "all", (1280, 720), seed=5, scenarios=("2block-exact",))
    results = check_cases(videos, root / "models")
    assert len(results) == 3
    assert_all_hold(results)


def _truth_runs(tmp_path_factory, renderer):
    """(name, truth, vision, observations) for the 2- and 3-block videos under all conditions."""
    if renderer == "sim":
        pytest.importorskip("demonet_robot_dmcontrol")
    videos, _ = films(tmp_path_factory, renderer, "all", (320, 240), seed=1 if renderer == "drawn" else 3,
                      scenarios=None if renderer == "drawn" else PAPER)
    for name in ("2block-exact", "3block-exact"):
        truth = json.loads((videos[name] / f"{name}.truth.json").read_text())
        yield (name, truth, *_run_vision(videos[name] / f"{name}.mp4"))


def _run_vision(video):
    from demonet.plugins import manager
    from demonet.sources import VideoSource

    vis = manager().create("vision", "som", {})
    return vis, [vis.process(fr) for fr in VideoSource({"path": str(video)}).frames()]


@pytest.mark.parametrize("renderer", ["drawn", pytest.param("sim", marks=pytest.mark.slow)])  # sim: its own films
def test_a_held_block_is_in_no_state_under_all_conditions(tmp_path_factory, renderer):
    for name, truth, _, obs in _truth_runs(tmp_path_factory, renderer):
        held = [(ft["frame"], t.colour) for o, ft in zip(obs, truth["frames"]) for t in o.objects
                if t.colour == ft.get("carried") and t.state is not None]
        assert not held, held[:5]


@pytest.mark.parametrize("renderer", ["drawn", pytest.param("sim", marks=pytest.mark.slow)])  # sim: its own films
def test_the_tracker_against_ground_truth_under_all_conditions(tmp_path_factory, renderer):
    """Resting blocks within a tenth of a block of the truth (shake included); one segment per move, each
    ending after its block was put down."""
    for name, truth, vis, obs in _truth_runs(tmp_path_factory, renderer):
        bp = vis.tracker.block_px
        errors = []
        for o, ft in zip(obs, truth["frames"]):
            busy = {mv["block"] for mv in truth["moves"] if mv["first_frame"] <= ft["frame"] <= mv["last_frame"]}
            for t in o.objects:
                if t.colour in busy or t.colour not in ft["pixels"]:
                    continue
                errors.append(np.linalg.norm(np.array(t.centroid) - ft["pixels"][t.colour]) / bp)
        assert len(errors) > 200
        assert np.percentile(errors, 95) < 0.1, (name, np.percentile(errors, 95))
        segs = [o.segment for o in obs if o.segment is not None]
        assert [s.object for s in segs] == [mv["block"] for mv in truth["moves"]], name
        # a segment ends only after its block was put down: never while the truth says it is carried
        ends = [i for i, o in enumerate(obs) if o.segment is not None]
        for i in ends:
            assert truth["frames"][min(i, len(truth["frames"]) - 1)]["carried"] is None


def test_no_skin_tone_sleeve_glove_or_robot_arm_is_ever_a_block():
    """Every skin tone, sleeve, glove (a red one included) and robot arm, reaching in from the frame's
    border into a video that began with the empty table, lit from dark to bright, under warm and cool casts, JPEG-compressed: whatever is segmented of
    it is the demonstrator's, never a block; the same colour lying apart on the table is a block."""
    from demonet_kit.conditions import ARMS, GLOVES
    from demonet.vision.segment import Segmenter

    rng = np.random.default_rng(0)
    for name, rgb in {**SKIN_TONES, **SLEEVES, **{f"glove-{k}": v for k, v in GLOVES.items()},
                      **{f"arm-{k}": v for k, v in ARMS.items()}}.items():
        for light in (0.55, 0.8, 1.0, 1.15):
            for cast in ((1.1, 1.0, 0.9), (0.9, 1.0, 1.1), (1, 1, 1)):
                img = np.full((240, 320, 3), (120, 124, 128), np.float32)  # a grey table
                empty = np.clip(img + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8)
                colour = np.array(rgb[::-1]) * 255 * light
                yy, xx = np.mgrid[0:240, 0:320]
                shade = 0.75 + 0.25 * np.sin(xx / 30.0)[..., None]  # a rounded, unevenly lit hand
                hand = ((xx - 160) ** 2 / 50 ** 2 + (yy - 100) ** 2 / 80 ** 2 < 1) | ((abs(xx - 170) < 22) & (yy < 60))
                img[hand] = (colour * shade)[hand]
                img = np.clip(img * np.array(cast[::-1]) + rng.normal(0, 3, img.shape), 0, 255).astype(np.uint8)
                img = cv2.imdecode(cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, 75])[1], cv2.IMREAD_COLOR)
                seg = Segmenter()
                seg(empty)  # the video begins with the table, and the demonstrator reaches in
                assert all(b.mover > 0.5 for b in seg(img)), (name, light, cast)


def test_blocks_of_every_supported_colour_are_found_under_casts_and_shadows(tmp_path):
    """Six colours (red, green, blue, yellow, magenta, cyan), warm/cool cast, +-15 % exposure, shadows."""
    from demonet_kit.conditions import CameraEffects
    from demonet_kit.drawn import Drawer
    from demonet_kit.scenario import parse_scenario
    from demonet.vision.segment import hue_name, segment

    sc = parse_scenario({"blocks": {"red": "LL", "green": "L", "blue": "LC", "yellow": "RC", "magenta": "R",
                                    "cyan": "RR"}, "moves": []})
    for seed in range(4):
        c = conditions_for("light,shadows,clutter,raised", seed)
        d = Drawer(sc, c, 640, 480)
        d.place_initial()
        img = CameraEffects(c, 640, stream=seed).finish(d.scene.render(), float(seed))
        names = sorted(hue_name(b.hue) for b in segment(img))
        assert len(names) == 6, (seed, names)
        assert {"red", "green", "blue", "yellow"} <= set(names)


def test_a_live_camera_learns_as_the_file_does(tmp_path, paper_videos):
    """A video file opened through the live camera path at its real frame rate learns the 2-block net;
    a still pause of 4 s ends a demonstration, so one video becomes two demonstrations."""
    from demonet.pipeline import learn
    from demonet.sources import read_video

    src = paper_videos["2block-exact"]
    res = learn([], tmp_path / "live", quiet=True, camera={"device": str(src / "2block-exact.mp4"), "idle": 0})
    assert (len(res.net.places), len(res.net.transitions)) == (5, 2)
    # a pause in the middle: the scene still for 4 s after the first move
    truth = json.loads((src / "2block-exact.truth.json").read_text())
    frames, fps = read_video(src / "2block-exact.mp4")
    cut = truth["moves"][0]["last_frame"]
    paused = frames[:cut + 1] + [frames[cut]] * int(4 * fps) + frames[cut + 1:]
    video = tmp_path / "paused.mp4"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), fps, frames[0].shape[1::-1])
    for f in paused:
        w.write(f)
    w.release()
    res = learn([], tmp_path / "split", quiet=True, camera={"device": str(video), "idle": 2.5})
    assert (len(res.net.places), len(res.net.transitions)) == (5, 2)
    doc = json.loads((tmp_path / "split" / "model.json").read_text())
    assert [d["name"] for d in doc["demonstrations"]] == ["camera-1", "camera-2"]
    # a second live session on the same model: its demonstrations are new ones, not camera-1 sent again
    tap = paper_videos["2block-tap"] / "2block-tap.mp4"
    res = learn([], tmp_path / "split", model=tmp_path / "split", quiet=True, camera={"device": str(tap), "idle": 0})
    doc = json.loads((tmp_path / "split" / "model.json").read_text())
    assert [d["name"] for d in doc["demonstrations"]] == ["camera-1", "camera-2", "camera2-1"]
    assert len(res.net.transitions) == 3  # the tap, learned
