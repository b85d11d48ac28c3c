"""Generalization in the simulator (issue #17): models learned with `--impl-learner lifted` from filmed
demonstrations, imitated on scenes they never showed — random layouts, more blocks, goals given as
pictures — and judged by the simulator's ground truth. One imitation per acceptance task;
benchmarks/generalize.py runs 20 layouts of each."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from demonet.pipeline import learn

DEMONET = [str(Path(sys.executable).parent / "demonet")]


@pytest.fixture(scope="module")
def lifted(tmp_path_factory):
    """Lifted models learned from the simulator's films: the 2-block demonstration, the tower of three, the
    two stacks (learned from the video through the vision: no ground truth feeds the learner)."""
    root = tmp_path_factory.mktemp("lifted")
    out = {}
    for name in ("2block-exact", "tower-of-three", "4block-two-stacks"):
        subprocess.run([*DEMONET, "demonstrate", name, "--out", str(root / "v" / name)], check=True,
                       capture_output=True)
        learn([root / "v" / name / f"{name}.mp4"], root / name, learner="lifted", quiet=True)
        out[name] = root / name
    return out


def imitate(demonet_cmd, model, tmp, blocks: int, seed: int, goal: str, *extra: str) -> tuple[dict, dict]:
    scene = tmp / "scene"
    subprocess.run([*demonet_cmd, "demonstrate", "--blocks", str(blocks), "--seed", str(seed), "--goal", goal,
                    *extra, "--out", str(scene)], check=True, capture_output=True)
    p = subprocess.run([*demonet_cmd, "imitate", str(model), "--initial", str(scene / "initial.png"),
                        "--final", str(scene / "final.png"), "--out", str(tmp / "out")],
                       capture_output=True, text=True)
    result = json.loads((tmp / "out" / "result.json").read_text())
    assert p.returncode == 0, (p.stderr[-1500:], result.get("problem"))
    return json.loads((scene / "scene.json").read_text()), result


def moved(sc: dict) -> int:
    return sum(sc["start"][b] != sc["goal"][b] for b in sc["blocks"])


def test_the_lifted_models_hold_the_moves_their_demonstrations_show(lifted):
    names = {k: [s["name"] for s in json.loads((v / "lifted.json").read_text())["schemas"]] for k, v in lifted.items()}
    assert names == {"2block-exact": ["shift", "stack"], "tower-of-three": ["stack"],
                     "4block-two-stacks": ["stack"]}


def test_from_the_two_block_demonstration_a_stack_anywhere_free(lifted, demonet_cmd, tmp_path):
    sc, res = imitate(demonet_cmd, lifted["2block-exact"], tmp_path, 2, 11, "tower:2@free")
    assert res["success"] and res["truth_success"], res["truth"]
    assert len(res["plan"]) == moved(sc) == 2  # the base to the free spot, the other on it


@pytest.mark.slow  # (the tower of six, below, is in the suite)
def test_from_the_tower_of_three_a_tower_of_five_from_a_random_layout(lifted, demonet_cmd, tmp_path):
    sc, res = imitate(demonet_cmd, lifted["tower-of-three"], tmp_path, 5, 12, "tower:5")
    assert res["success"] and res["truth_success"], res["truth"]
    assert len(res["plan"]) == moved(sc) == 4


@pytest.mark.slow  # (make test-all) a minute; the suite keeps the stack anywhere free and the lifted recoveries
def test_from_the_tower_of_three_a_tower_of_six_at_the_end_of_the_table(lifted, demonet_cmd, tmp_path):
    """Seed 117 builds the tower at the table's right end: a carry from the other end stretches the learned
    motion's arc above the arm's reach unless the path is capped at its ceiling (it failed before 37bb2df)."""
    sc, res = imitate(demonet_cmd, lifted["tower-of-three"], tmp_path, 6, 117, "tower:6")
    assert res["success"] and res["truth_success"], res["truth"]
    assert len(res["plan"]) == moved(sc) == 5
    assert res["ik_max_error_m"] < 0.02


def test_a_tower_of_six_at_the_tables_middle_from_blocks_at_both_its_ends(lifted, tmp_path_factory, demonet_cmd,
                                                                           tmp_path):
    """Issue #28 item 3: the blocks spread over the whole table the wide lens sees (`--spread table`: two at
    its edges, ±6.6 block widths), built into a tower of six at its middle; the arm's torso follows it along
    its rail. Learned from the tower of three and the 2-block film (the move to a free spot)."""
    model = tmp_path_factory.mktemp("both") / "model"
    learn([lifted[n].parent / "v" / n / f"{n}.mp4" for n in ("tower-of-three", "2block-exact")], model,
          learner="lifted", quiet=True)
    sc, res = imitate(demonet_cmd, model, tmp_path, 6, 101, "tower:6@0", "--spread", "table")
    assert sorted(x for x, _ in sc["start"].values())[::5] == [-6.6, 6.6]
    assert res["success"] and res["truth_success"], (res["truth"], res.get("problem"))
    assert len(res["plan"]) == moved(sc) == 6 and res["ik_max_error_m"] < 0.008


@pytest.mark.slow  # (make test-all)
def test_from_the_two_stacks_two_stacks_of_three(lifted, demonet_cmd, tmp_path):
    sc, res = imitate(demonet_cmd, lifted["4block-two-stacks"], tmp_path, 6, 13, "stacks:3,3")
    assert res["success"] and res["truth_success"], res["truth"]
    assert len(res["plan"]) == moved(sc) == 4


@pytest.mark.slow  # (make test-all)
def test_from_the_three_block_demonstration_a_bridge_where_it_never_stood(paper_videos, demonet_cmd, tmp_path):
    """The 3-block task's bridge, grounded (a block across two side by side) for a layout it never showed:
    the three blocks start elsewhere, the bridge stands around a spot no block starts on; learned with the
    lifted learner from the session's film of the 3-block demonstration (through the vision)."""
    film = paper_videos["3block-exact"]
    model = tmp_path / "model"
    learn([film / "3block-exact.mp4"], model, learner="lifted", quiet=True)
    assert [s["name"] for s in json.loads((model / "lifted.json").read_text())["schemas"]] == \
        ["shift", "unstack", "bridge"]
    sc, res = imitate(demonet_cmd, model, tmp_path, 3, 14, "bridge")
    top = sc["order"][0]
    assert sc["goal"][top][1] == 1 and sc["start"][top][1] == 0
    assert res["success"] and res["truth_success"], (res["truth"], res.get("problem"))
    assert len(res["plan"]) == moved(sc) == 3 and "_across_" in res["plan"][-1], res["plan"]


@pytest.mark.slow  # (make test-all)
def test_a_bridge_at_the_middle_from_blocks_at_both_ends_of_the_table(paper_videos, demonet_cmd, tmp_path):
    """Issue #28: a bridge over the whole table (`--spread table`, seed 111: red and blue at the table's ends).
    Red, carried from its end to beside green, turned some 44 degrees with the hand and its corner shoved green
    two blocks away; the stance the rail gives turns it a few degrees (SimArm.stances)."""
    film = paper_videos["3block-exact"]
    model = tmp_path / "model"
    learn([film / "3block-exact.mp4"], model, learner="lifted", quiet=True)
    sc, res = imitate(demonet_cmd, model, tmp_path, 3, 111, "bridge", "--spread", "table")
    assert sorted(abs(x) for x, _ in sc["start"].values())[-2:] == [6.6, 6.6]
    assert res["success"] and res["truth_success"], (res["truth"], res.get("problem"))
    assert len(res["plan"]) == moved(sc) == 3 and "_across_" in res["plan"][-1], res["plan"]


def test_the_papers_learner_refuses_the_same_scene(lifted, demonet_cmd, tmp_path):
    """The contrast: the same films learned by the paper's learner; a layout never shown is refused with
    a one-line error."""
    paper = tmp_path / "paper"
    learn([lifted["2block-exact"].parent / "v" / "2block-exact" / "2block-exact.mp4"], paper, quiet=True)
    scene = tmp_path / "scene"
    subprocess.run([*demonet_cmd, "demonstrate", "--blocks", "2", "--seed", "11", "--goal", "tower:2@free",
                    "--colours", "red,blue", "--out", str(scene)], check=True, capture_output=True)
    p = subprocess.run([*demonet_cmd, "plan", str(paper), "--initial", str(scene / "initial.png"),
                        "--final", str(scene / "final.png")], capture_output=True, text=True)
    assert p.returncode != 0 and "never showed" in p.stderr and "Traceback" not in p.stderr


@pytest.mark.parametrize("fault", ["swap@2", pytest.param("knock@2", marks=pytest.mark.slow)])
def test_a_lifted_model_recovers_without_asking(lifted, demonet_cmd, tmp_path, fault):
    """swap: a grounded net's tokens are blocks, so the swap is a marking of its own (a paper model sees it
    by colour and grounds its moves then: test_simulation): the robot, looking
    before it reaches, sees that the step no longer fires (the blocks exchanged after the first move),
    begins nothing, and re-plans (three moves: the stack built where it belongs). knock: the block pushed to where no demonstration left one is a new spot of the scene, not a
    state never shown: the robot grounds the scene again from what it sees and goes on, asking nobody."""
    film = lifted["2block-exact"].parent / "v" / "2block-exact"
    p = subprocess.run([*demonet_cmd, "imitate", str(lifted["2block-exact"]), "--initial", str(film / "initial.png"),
                        "--final", str(film / "final.png"), "--out", str(tmp_path / "out"), "--fault", fault],
                       capture_output=True, text=True)
    res = json.loads((tmp_path / "out" / "result.json").read_text())
    assert p.returncode == 0, (p.stderr[-1500:], res.get("problem"))
    assert res["faults"] and res["success"] and res["truth_success"], res["truth"]
    assert res["replans"] >= 1 and res["corrections"] == 0
    if fault.startswith("knock"):
        assert res["regrounded"] == 1
