"""The correction a person is asked to demonstrate from a situation (demonet.recovery), on situations the
simulator wrote when a fault left a block where no demonstration shows a way on."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from demonet_kit.recovery import correction_scenario

DATA = Path(__file__).parent / "data" / "situations"


def test_a_bridge_dropped_mid_carry_is_put_back_onto_both_its_supports():
    """3-block task, drop@3 (benchmarks/recovery.py, seed 4): the green block that bridges the other two
    slipped and lies beside them. The correction is the one move that leaves every block where the plan
    needed it — green onto both blue and red (each then has a block above it), not green to a location."""
    situation = json.loads((DATA / "3block-drop3-bridge.json").read_text())
    doc = correction_scenario(situation)
    assert doc["moves"] == [{"move": "green", "onto": ["blue", "red"]}], doc
    assert doc["positions"]["green"] == situation["blocks"][2]["truth_m"]  # from where it lies


def test_the_robots_own_judgement_of_in_place_decides_which_block_is_out():
    """A dropped block the vision labels C lies 0.87 block from C by the camera (the robot: not there) and
    0.83 by the simulator's truth (within 0.85): the robot's ``in_place`` decides, so the correction puts it
    back to C instead of finding "every place the plan needed" filled and asking for nothing."""
    situation = {
        "problem": "the red block lies 0.9 blocks from C, where no demonstration left one",
        "blocks": [
            {"colour": "blue", "state": "L", "place": "p1", "world_m": [-0.157, 0.0, 0.025],
             "truth_m": [-0.157, 0.0, 0.025], "x_blocks": -3.14, "in_place": True},
            {"colour": "red", "state": "C", "place": "p4", "world_m": [0.0703, 0.0, 0.025],
             "truth_m": [0.0684, 0.0, 0.025], "x_blocks": 1.368, "in_place": False},
            {"colour": "green", "state": "R", "place": "p5", "world_m": [0.143, 0.0, 0.025],
             "truth_m": [0.143, 0.0, 0.025], "x_blocks": 2.86, "in_place": True}],
        "expected_marking": {"p1": 1, "p4": 1, "p5": 1},
        "places": {"p1": {"location": "L", "relation": "none", "x": -2.77},
                   "p4": {"location": "C", "relation": "none", "x": 0.538},
                   "p5": {"location": "R", "relation": "none", "x": 2.80}}}
    doc = correction_scenario(situation)
    assert doc["moves"] == [{"move": "red", "to_x": 0.538}], doc
    del situation["blocks"][1]["in_place"]  # a situation without the robot's word: the truth's x decides
    with pytest.raises(ValueError, match="every place the plan needed"):
        correction_scenario(situation)
