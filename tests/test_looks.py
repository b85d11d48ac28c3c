"""Blocks as they really look (issue #26): muted and textured paint, a red next to skin in hue, any
demonstrator (a glove of the block's colour, a robot arm), the tap given from beside the block, a picture
with a block where no demonstration put one, and ``demonet look``. Every paper case is learned from the
films alone (the renderers' ground truth never feeds the learner) and planned from their pictures.

The material is made two ways that share nothing: the OpenCV renderer (demonet.drawn: textures mapped
in perspective, a glove, a robot arm with a gripper) and the simulator (MuJoCo's own texture, the
muted palette, a glove-coloured hand).
"""

import subprocess
import sys

import cv2
import numpy as np
import pytest

from demonet_kit.conditions import conditions_for, with_look
from demonet_kit.visioncheck import check_cases, film_set


def _check(tmp_path, renderer, look, who, conds="", size=(320, 240), vision=None):
    c = with_look(conditions_for(conds, seed=1), look, who)
    results = check_cases(film_set(renderer, c, size, tmp_path / "films"), tmp_path / "models", vision)
    bad = [f"{r.case}: {r}" for r in results if not r.holds]
    assert results and not bad, "\n".join(bad)


@pytest.mark.parametrize("look,who", [("wood", "glove:red"),  # the others in the slow tier (make test-all)
                                      pytest.param("muted", "arm:white", marks=pytest.mark.slow),
                                      pytest.param("printed", "arm:black", marks=pytest.mark.slow)])
def test_every_case_holds_for_real_looking_blocks_and_any_demonstrator(tmp_path, look, who):
    """Wood grain on muted paint with a red glove (the red block's own colour) carrying the blocks; muted
    paint (a pinkish red next to skin, a green of saturation ~0.3) carried by a white robot arm; printed
    letters and a gloss, a black arm: all nine paper cases and tasks, with the som vision."""
    _check(tmp_path, "drawn", look, who)


def test_the_demonstrator_is_never_a_block_and_the_same_colour_apart_is(tmp_path):
    """A red glove reaching in from the top, and a red block resting apart: one block, and the glove is
    the demonstrator's region."""
    from demonet.vision.segment import Segmenter

    img = np.full((240, 320, 3), (118, 122, 126), np.uint8)
    img[150:, :] = (112, 130, 150)  # a wooden table's tint
    cv2.rectangle(img, (60, 120), (92, 152), (40, 45, 190), -1)  # a red block on the table
    cv2.rectangle(img, (250, 110), (300, 150), (120, 126, 134), -1)  # grey clutter at the border, still
    seg = Segmenter()
    seg(img.copy())  # the first frame: no demonstrator yet
    cv2.rectangle(img, (150, 0), (190, 120), (30, 40, 200), -1)  # the glove reaches in, BGR red
    blobs = seg(img)
    blocks = [b for b in blobs if b.mover <= 0.5]
    assert len(blocks) == 1 and 55 <= blocks[0].bbox[0] <= 65
    boxes = seg.scene.mover_boxes()
    assert len(boxes) == 1 and 140 <= boxes[0][0] <= 160, boxes  # the glove's, not the clutter's


def test_a_block_far_from_every_learned_location_is_an_error_naming_it(tmp_path):
    """A picture of the 2-block task with the blue block two block widths past where any demonstration
    put a block: plan refuses it in one line naming the block and where it stands (som snapped it to the
    nearest location before); the same picture with the block where it was plans."""
    from demonet_kit.conditions import Conditions
    from demonet_kit.drawn import Drawer, film
    from demonet.pipeline import learn
    from demonet_kit.scenario import load_scenario

    sc = load_scenario("2block-exact")
    paths = film(sc, tmp_path / "f", Conditions(), 320, 240)
    learn([paths["video"]], tmp_path / "m", quiet=True)
    d = Drawer(sc, Conditions(), 320, 240)
    d.place_initial()
    d.scene.hand[2] = 14.0  # out of view
    d.scene.blocks["blue"][0] += 2.0  # still in view
    far = tmp_path / "far.png"
    cv2.imwrite(str(far), np.clip(d.scene.render(), 0, 255).astype(np.uint8))
    run = subprocess.run([sys.executable, "-m", "demonet.cli", "plan", str(tmp_path / "m"), "--initial", str(far),
                          "--final", str(paths["final"])], capture_output=True, text=True)
    assert run.returncode != 0
    err = run.stderr.strip().splitlines()
    assert len(err) == 1 and "blue block stands at" in err[0] and "from every location" in err[0], run.stderr
    ok = subprocess.run([sys.executable, "-m", "demonet.cli", "plan", str(tmp_path / "m"), "--initial",
                         str(paths["initial"]), "--final", str(paths["final"])], capture_output=True, text=True)
    assert ok.returncode == 0, ok.stderr


def test_demonet_look_shows_blocks_the_demonstrator_and_what_was_rejected(tmp_path):
    from demonet_kit.drawn import film
    from demonet_kit.scenario import load_scenario

    c = with_look(conditions_for("clutter", seed=2), "wood", "glove:red")
    paths = film(load_scenario("3block-exact"), tmp_path / "f", c, 320, 240)
    run = subprocess.run([sys.executable, "-m", "demonet.cli", "look", str(paths["initial"]), "--out",
                          str(tmp_path / "o")], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines()[0].startswith("3 blocks: ")
    assert set(run.stdout.splitlines()[0].split(";")[0].split(": ")[1].split(", ")) == {"red", "green", "blue"}
    assert (tmp_path / "o" / "initial-look.png").exists()
    run = subprocess.run([sys.executable, "-m", "demonet.cli", "look", str(paths["video"]), "--frames", "0,60",
                          "--out", str(tmp_path / "v")], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert lines[0].startswith("frame 0: 3 blocks") and "demonstrator: 1 region" in lines[1], lines
    assert len(list((tmp_path / "v").glob("*.png"))) == 2
    bad = subprocess.run([sys.executable, "-m", "demonet.cli", "look", str(tmp_path / "none.png")],
                         capture_output=True, text=True)
    assert bad.returncode == 1 and len(bad.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_every_case_holds_in_the_simulator_with_textured_blocks_and_a_glove(tmp_path):
    """The simulator's own rendering: MuJoCo's speckle texture on the blocks and a red glove."""
    _check(tmp_path, "sim", "printed", "glove:red")


def test_a_robot_arm_demonstrating_in_the_simulator_gives_the_paper_nets(tmp_path):
    """The NAO-style arm itself carries the 2-block task, its tap, the tower of three and the two stacks out
    under physics (``--demonstrator nao``, wooden-looking blocks), as a teleoperated robot demonstrates: from
    behind its shoulder the camera sees the arm cross in front of blocks it does not take, lift a block slowly
    (the only one at rest then), set blocks down from a centimetre above and let go slowly (the block it set
    down half hidden by the gripper as it comes to rest). The paper's nets come out of the films alone, and
    every case they serve plans from its pictures."""
    c = with_look(conditions_for("", seed=1), "wood", "nao")
    videos = film_set("sim", c, (320, 240), tmp_path / "films",
                      scenarios=("2block-exact", "2block-tap", "tower-of-three", "4block-two-stacks"))
    results = check_cases(videos, tmp_path / "models")
    bad = [f"{r.case}: {r}" for r in results if not r.holds]
    assert len(results) == 6 and not bad, "\n".join(bad)


@pytest.mark.parametrize("vision", ["som", pytest.param("grid", marks=pytest.mark.slow)])
def test_the_last_block_set_down_rests_once_the_hand_has_gone_under_every_condition(tmp_path, vision):
    """Wood grain carried by a hand under every webcam condition at once (light drift, shake, shadows,
    clutter, pauses): the last block of the 3-block task and of the two stacks is set down and the hand
    withdraws. What the hand's region leaves behind is the blocks alone, and the block rests there although
    its grain shows less of it than at its first rest, so each film's last motion ends before the film does."""
    c = with_look(conditions_for("all", seed=11), "wood", "hand")
    videos = film_set("drawn", c, (320, 240), tmp_path / "films", scenarios=("3block-exact", "4block-two-stacks"))
    results = check_cases(videos, tmp_path / "models", vision)
    bad = [f"{r.case}: {r}" for r in results if not r.holds]
    assert len(results) == 2 and not bad, "\n".join(bad)


def test_a_tower_a_red_glove_built_holds_when_its_top_reads_as_another_colour(tmp_path):
    """Muted paint, a red glove, every webcam condition at once, `grid`: the tower's top block, set down
    inside the region the glove is carried over by, reads as yellow more often than as its own orange under
    the drifted light. It is still that block (its box where the block was seen), so it rests and the
    tower's last carry ends."""
    c = with_look(conditions_for("all", seed=11), "muted", "glove:red")
    videos = film_set("drawn", c, (320, 240), tmp_path / "films", scenarios=("tower-of-three",))
    results = check_cases(videos, tmp_path / "models", "grid")
    bad = [f"{r.case}: {r}" for r in results if not r.holds]
    assert len(results) == 1 and not bad, "\n".join(bad)


def test_a_slow_tap_and_a_hand_whose_skin_reads_as_a_blocks_colour_under_every_condition(tmp_path):
    """Muted paint carried by a hand under every webcam condition at once, `grid`: the tap pushes the block
    0.13 block along over half a second, its readings never farther than 0.1 block from their median (it
    was taken for a pause in the hand's path and the motion lost); and the hand's skin reads as the orange
    block's colour while the block itself reads as yellow (the block was lost to the hand and a yellow
    block grew in its place). Both demonstrations of the 2-block task with its tap, and the tower."""
    c = with_look(conditions_for("all", seed=11), "muted", "hand")
    videos = film_set("drawn", c, (320, 240), tmp_path / "films",
                      scenarios=("2block-exact", "2block-tap", "tower-of-three"))
    results = check_cases(videos, tmp_path / "models", "grid")
    bad = [f"{r.case}: {r}" for r in results if not r.holds]
    assert len(results) == 5 and not bad, "\n".join(bad)
