"""The JACO imitates through the core (demonet.usecases.imitate, `demonet imitate --robot jaco`): the paper's
2-block and 3-block tasks from their pictures, a drop recovered, a block that slips taken again, a step out of
reach refused before the arm moves. Models are learned from the NAO-style world's films (the shared session
fixtures); every outcome is judged by the simulator's ground truth, which the learner never sees."""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from demonet import PlanStep
from demonet.runtime.plugins import manager
from demonet.usecases.imitate import imitate


def jaco(model):
    return manager().create("robot", "jaco", {"model_dir": str(model)})


def test_the_2block_task_through_demonet_imitate(demonet_cmd, paper_models, paper_videos, tmp_path):
    v = paper_videos["2block-exact"]
    res = subprocess.run([*demonet_cmd, "imitate", str(paper_models["2block"]), "--initial", str(v / "initial.png"),
                          "--final", str(v / "final.png"), "--robot", "jaco", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    doc = json.loads((tmp_path / "result.json").read_text())
    assert doc["plan"] == ["t1", "t2"] and doc["success"] and doc["truth_success"], doc["truth"]
    assert doc["replans"] == 0 and (tmp_path / "imitation.mp4").stat().st_size > 0


def test_the_3block_task_the_green_block_across_two(paper_models, paper_videos, tmp_path):
    v = paper_videos["3block-exact"]
    res = imitate(jaco(paper_models["3block"]), paper_models["3block"], v / "initial.png", v / "final.png", tmp_path,
                  name="jaco")
    assert res["plan"] in (["t1", "t2", "t3"], ["t2", "t1", "t3"])
    assert res["success"] and res["truth_success"], res["truth"]


def recover(demonet_cmd, model, video, out, *extra, fault="drop@1"):
    res = subprocess.run([*demonet_cmd, "imitate", str(model), "--initial", str(video / "initial.png"), "--final",
                          str(video / "final.png"), "--robot", "jaco", "--fault", fault, "--out", str(out), *extra],
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-2000:]
    return json.loads((out / "result.json").read_text())


def test_a_drop_mid_carry_is_put_back_by_the_schemas_and_again_elsewhere(demonet_cmd, paper_models, paper_videos,
                                                                          tmp_path):
    """drop@1: the fingers open half way and the red block lands between L and C, where no demonstration left
    one. The moves the net shows (shift, stack) are grounded for the blocks where the camera sees them, and the
    JACO carries it to the goal by the truth, asking nobody. The same fault again, the fingers opening at 0.7
    of the carry, lands the block elsewhere (0.9 block short of C): recovered the same way, no correction asked."""
    import shutil

    model = tmp_path / "model"
    shutil.copytree(paper_models["2block"], model)
    where = []
    for out, fault in (("a", "drop@1"), ("b", "drop@1:0.7")):
        doc = recover(demonet_cmd, model, paper_videos["2block-exact"], tmp_path / out, "--corrections", "auto",
                      fault=fault)
        assert [(f["kind"], f["step"]) for f in doc["faults"]] == [("drop", 1)], doc["faults"]
        assert doc["success"] and doc["truth_success"] and doc["corrections"] == 0, (doc["truth"], doc.get("problem"))
        assert doc["regrounded"] >= 1 and "no demonstration" in doc["off_places"], doc
        where.append(doc["off_places"])
    assert where[0] != where[1], where  # it landed somewhere else the second time


@pytest.mark.slow  # (the NAO-style arm's is in the suite: test_simulation)
def test_a_block_dropped_onto_its_supports_edge_is_taken_again_and_set_down_square(demonet_cmd, paper_models,
                                                                                     paper_videos, tmp_path):
    """drop@2:0.75: the fingers open above red's edge and blue rests on red off centre; the look after the step
    sees it off its aim, and the hand takes it again and sets it down square, by the truth."""
    doc = recover(demonet_cmd, paper_models["2block"], paper_videos["2block-exact"], tmp_path, fault="drop@2:0.75")
    assert "taken again and set down square" in doc["steps"][-1]["message"], doc["steps"]
    assert doc["success"] and doc["truth_success"] and doc["corrections"] == 0, doc["truth"]


@pytest.mark.slow
def test_a_drop_corrected_by_a_person_is_recovered_without_asking_again(demonet_cmd, paper_models, paper_videos,
                                                                         tmp_path):
    """`--recover ask`: the person is asked at once (the paper's way); `--corrections auto` films the way out,
    learns it into the model, and the JACO goes on to the goal; the same fault again asks nobody."""
    import shutil

    model = tmp_path / "model"
    shutil.copytree(paper_models["2block"], model)
    doc = recover(demonet_cmd, model, paper_videos["2block-exact"], tmp_path / "a", "--corrections", "auto",
                  "--recover", "ask")
    assert doc["success"] and doc["truth_success"] and doc["corrections"] == 1, doc["truth"]
    doc = recover(demonet_cmd, model, paper_videos["2block-exact"], tmp_path / "b", "--recover", "ask")
    assert doc["success"] and doc["truth_success"] and doc["corrections"] == 0 and doc["replans"] >= 1


def test_a_block_that_slips_from_the_fingers_is_taken_again(paper_models, paper_videos, monkeypatch):
    """The first grasp of the step is on a wet block (its friction and the fingers' nearly nil): the check sees it
    did not rise with the hand, the camera finds it again, the second grasp holds, and the step is done."""
    v = paper_videos["2block-exact"]
    robot = jaco(paper_models["2block"])
    robot.set_up(v / "initial.png", v / "final.png")
    arm, world = robot.arm, robot.world
    wet = world.physics.bind([world.blocks["red"].geom, *world.hand.finger_geoms])
    dry = np.array(wet.friction)
    wet.friction[:, 0] = 0.02
    real_release = arm.release_and_rise

    def dry_off():  # between the grasps: dry again
        wet.friction[:] = dry
        real_release()

    monkeypatch.setattr(arm, "release_and_rise", dry_off)
    res = robot.execute_step(PlanStep(transition="t1", inputs={}, outputs={}))
    assert res.ok, res.message
    assert robot.regrasps == 1
    assert res.observed_marking == {"p2": 1, "p3": 1}
    assert abs(world.block_pos("red")[0]) < 0.25 * 0.05  # at C, by the truth


def test_a_step_out_of_reach_is_refused_before_the_arm_moves(paper_models, paper_videos, monkeypatch):
    import demonet_robot_jaco.arm as jaco_arm

    v = paper_videos["2block-exact"]
    robot = jaco(paper_models["2block"])
    robot.set_up(v / "initial.png", v / "final.png")
    monkeypatch.setattr(jaco_arm, "REACH_X", 0.1)  # an arm that reaches 2 blocks either side: L is out of reach
    joints, blocks = np.array(robot.arm.joints.qpos), robot.world.block_positions()
    res = robot.execute_step(PlanStep(transition="t1", inputs={}, outputs={}))
    assert not res.ok and "refused before moving" in res.message and "workspace" in res.message, res.message
    assert res.observed_marking == {"p1": 1, "p2": 1}
    assert np.allclose(robot.arm.joints.qpos, joints, atol=1e-6)
    assert all(np.allclose(robot.world.block_pos(c), p, atol=1e-6) for c, p in blocks.items())


def test_a_plan_with_a_step_out_of_reach_is_refused_whole_before_its_first_step(paper_models, paper_videos,
                                                                                 monkeypatch):
    """ChecksReach, asked by the core's executor before the arm stirs: every step's way solved with the blocks
    where the steps before leave them. (Provoked: the arm is made to miss any set-down higher than the table,
    so only the step that stacks, the second, is out of reach.)"""
    import demonet_robot_jaco.arm as jaco_arm
    from demonet.runtime.executor import Executor

    v = paper_videos["2block-exact"]
    robot = jaco(paper_models["2block"])
    robot.set_up(v / "initial.png", v / "final.png")
    table = float(jaco_arm.grasp_point(np.array([0.0, 0.0, 0.025]))[2])
    plan_path = jaco_arm.JacoArmDriver.plan_path

    def no_stacking(self, points, record=True):
        if float(np.asarray(points)[-1][2]) > table + 0.075:  # the way up from a set-down a block high or more
            raise jaco_arm.Unreachable(f"{np.round(points[-1], 3).tolist()} (provoked)")
        return plan_path(self, points, record=record)

    monkeypatch.setattr(jaco_arm.JacoArmDriver, "plan_path", no_stacking)
    joints, blocks = np.array(robot.arm.joints.qpos), robot.world.block_positions()
    out = Executor(robot, robot._net).run(["t1", "t2"])
    assert not out.success and out.problem.startswith("refused before moving: step 2 of the plan, t2 refused "
                                                      "before moving"), out.problem
    assert robot.steps_done == 0 and not out.steps
    assert np.allclose(robot.arm.joints.qpos, joints, atol=1e-6)
    assert all(np.allclose(robot.world.block_pos(c), p, atol=1e-6) for c, p in blocks.items())


def test_a_lifted_model_puts_a_stack_where_no_demonstration_built_one(demonet_cmd, paper_videos, tmp_path):
    """Generalization, the suite's one for the JACO: the 2-block film learned with the lifted learner (through
    the vision: no ground truth feeds the learner), imitated on a scene it never showed (seed 11: two blocks
    elsewhere on the table, the stack wanted on a spot where neither stood), grounded for the JACO (Scenes) and
    judged by the truth. The tower of six at the table's end is the slow tier's."""
    from demonet.usecases.learn import learn

    learn([paper_videos["2block-exact"] / "2block-exact.mp4"], tmp_path / "model", learner="lifted", quiet=True)
    s = tmp_path / "scene"
    subprocess.run([*demonet_cmd, "demonstrate", "--blocks", "2", "--seed", "11", "--goal", "tower:2@free", "--out",
                    str(s)], check=True, capture_output=True, timeout=300)
    p = subprocess.run([*demonet_cmd, "imitate", str(tmp_path / "model"), "--initial", str(s / "initial.png"),
                        "--final", str(s / "final.png"), "--robot", "jaco", "--out", str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=600)
    doc = json.loads((tmp_path / "out" / "result.json").read_text())
    assert p.returncode == 0, (p.stderr[-1500:], doc.get("problem"))
    scene = json.loads((s / "scene.json").read_text())
    assert sum(scene["start"][b] != scene["goal"][b] for b in scene["blocks"]) == 2  # neither block was in place
    assert doc["success"] and doc["truth_success"] and len(doc["plan"]) == 2, doc["truth"]


@pytest.mark.slow
def test_a_lifted_model_builds_a_tower_of_six_at_the_end_of_the_table(demonet_cmd, tmp_path):
    """Generalization: the tower of three learned with the lifted learner, imitated on a scene of six blocks
    (seed 117 builds the tower at the table's right end, the highest the JACO reaches), the scene grounded for
    the JACO (Scenes) and judged by the truth."""
    from demonet.usecases.learn import learn

    run = lambda *a: subprocess.run([*demonet_cmd, *a], check=True, capture_output=True, timeout=600)  # noqa: E731
    run("demonstrate", "tower-of-three", "--out", str(tmp_path / "v"))
    learn([tmp_path / "v" / "tower-of-three.mp4"], tmp_path / "model", learner="lifted", quiet=True)
    run("demonstrate", "--blocks", "6", "--seed", "117", "--goal", "tower:6", "--out", str(tmp_path / "scene"))
    s = tmp_path / "scene"
    p = subprocess.run([*demonet_cmd, "imitate", str(tmp_path / "model"), "--initial", str(s / "initial.png"),
                        "--final", str(s / "final.png"), "--robot", "jaco", "--out", str(tmp_path / "out")],
                       capture_output=True, text=True, timeout=900)
    doc = json.loads((tmp_path / "out" / "result.json").read_text())
    assert p.returncode == 0, (p.stderr[-1500:], doc.get("problem"))
    assert doc["success"] and doc["truth_success"] and len(doc["plan"]) == 5, doc["truth"]
