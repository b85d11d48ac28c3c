"""Faults are one class a kind (demonet_kit.faults): a kind defined here, in one class, is taken
by ``--fault``'s parser and acts in an imitation through the core's use case."""

from __future__ import annotations

import numpy as np
import pytest

from demonet.plugins import manager
from demonet.usecases.imitate import imitate
from demonet_kit.faults import KINDS, Fault, parse_faults
from demonet_robot_dmcontrol.parts import BLOCK


@pytest.fixture
def nudge():
    class Nudge(Fault):
        """After its step, a hand nudges the block just placed a tenth of a block to the right (it stays in
        its place: the plan goes on as it was)."""

        kind = "nudge"

        def after(self, sim, t):
            moved = sim.last_moved
            if moved is None:
                return None
            sim.world.set_block(moved, sim.world.block_pos(moved) + np.array([0.1 * BLOCK, 0.0, 0.0005]))
            return f"the {moved} block nudged a tenth of a block right"

    yield Nudge
    KINDS.pop("nudge", None)


def test_a_new_fault_kind_is_one_class(nudge, paper_models, paper_videos, tmp_path):
    assert KINDS["nudge"] is nudge and [str(f) for f in parse_faults(["nudge@2"])] == ["nudge@2"]
    with pytest.raises(ValueError, match="drop, knock, undo, swap, nudge"):
        parse_faults(["melt@1"])
    model, video = paper_models["2block"], paper_videos["2block-exact"]
    robot = manager().create("robot", "dmcontrol", {"model_dir": str(model)})
    res = imitate(robot, model, video / "initial.png", video / "final.png", tmp_path, faults=["nudge@1"],
                  name="dmcontrol")
    assert res["faults_asked"] == ["nudge@1"]
    assert [(f["kind"], f["step"], f["transition"]) for f in res["faults"]] == [("nudge", 1, "t1")], res["faults"]
    assert res["success"] and res["truth_success"] and res["replans"] == 0, res
    moved = res["faults"][0]["what"].split()[1]
    assert res["truth"][moved]["error_blocks"] >= 0.06, res["truth"]  # it did move the block: the tower stands
    # a tenth of a block off the goal picture's, within the truth's quarter block
