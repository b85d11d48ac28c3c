"""The dm_control world, the arm, the demonstrator and the executor."""

import json

import cv2
import numpy as np
import pytest

from demonet_kit import arm as nao
from demonet import messages as m
from demonet.plugins import manager
from demonet.sources import read_video
from demonet_kit.arm import READY
from demonet_robot_dmcontrol.arm import REACH_TOL, OutOfReach, SimArm, grasp_point
from demonet_robot_dmcontrol.parts import BLOCK, COLOURS
from demonet_kit.scenario import LOCATIONS, ScenarioError, load_scenario, parse_scenario, scenario_names
from demonet_robot_dmcontrol.world import World, WorldOptions, place_xy


def test_the_world_builds_with_six_blocks_and_renders_both_sizes():
    six = list(COLOURS)[:6]
    w = World(WorldOptions(blocks=six))
    for i, c in enumerate(six):
        w.set_block(c, place_xy(-4 + 1.6 * i))
    w.physics.forward()
    assert w.render(320, 240).shape == (240, 320, 3)
    img = w.render(640, 480)
    assert img.shape == (480, 640, 3) and img.std() > 10
    with pytest.raises(ValueError, match="up to six"):
        World(WorldOptions(blocks=six + ["magenta"]))


def test_the_core_arm_model_is_the_simulated_arm():
    w = World(WorldOptions(blocks=["red"], with_hand=False))
    arm = SimArm(w)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = rng.uniform(nao.LO, nao.HI)
        tip, normal = arm.ik.forward(q)
        tip2, rot, _ = nao.forward(q)
        assert np.allclose(tip, tip2, atol=1e-9) and np.allclose(normal, nao.pad_normal(rot), atol=1e-9)
    limits = w.physics.model.jnt_range[[w.physics.bind(j).element_id for j in w.arm.joints]]
    assert np.allclose(limits[:, 0], nao.LO) and np.allclose(limits[:, 1], nao.HI)


def test_the_arm_reaches_every_block_position_of_the_scenarios():
    w = World(WorldOptions(blocks=["red"], with_hand=False))
    arm = SimArm(w)
    for name, x in LOCATIONS.items():
        for level in range(3):  # on the table and on top of one or two blocks
            target = grasp_point(np.array([x * BLOCK, 0.0, BLOCK / 2 + level * BLOCK]))
            _, err = arm.ik.solve(target, READY, iters=300)
            assert err < 0.002, (name, level, err)


def test_the_arm_reaches_the_whole_table_the_wide_lens_sees_at_every_level_its_torso_on_a_rail():
    """Issue #28 item 3: the wide lens sees the table to ±0.405 m; the arm alone reaches ±0.24 m, so its torso
    follows the hand along a rail beyond ±RAIL_FREE (not for the paper cases' L..R, nor on the way home), and
    every grasp point across the table is reached at levels 1-6 on a way from the ready pose (nothing moves)."""
    from demonet_robot_dmcontrol.arm import RAIL_FREE, rail_of

    assert all(rail_of(np.array([x * BLOCK, 0.0, 0.1])) == 0.0 for x in LOCATIONS.values() if abs(x * BLOCK) <= RAIL_FREE)
    w = World(WorldOptions(blocks=["red"], with_hand=False, view="wide"))
    arm = SimArm(w)
    for x in np.linspace(-0.38, 0.38, 9):  # a block's centre half a block in from each of the table's edges
        err, where = arm.reach_error([grasp_point(np.array([x, 0.0, BLOCK / 2 + level * BLOCK])) for level in range(6)],
                                     high=0.32)
        assert err < REACH_TOL, (x, where, err)
    arm.approach(grasp_point(np.array([0.36, 0.0, BLOCK / 2])), high=0.2)
    assert float(w.rail_joint.qpos[0]) > 0.1 and np.linalg.norm(arm.tip()[:2] - [0.36, 0.0]) < 0.01
    arm.home(high=0.2)
    assert abs(float(w.rail_joint.qpos[0])) < 0.005  # home: the torso back where the camera never sees it


def test_a_block_pushed_along_the_cameras_line_of_sight_is_felt_for_and_taken():
    """recovery.py, 3block drop@3:0.57 (seed 0): green came down on red and shoved both 3.3 cm deeper; the camera
    (a fixed depth, the paper's) reads green 2 cm higher than it is, and the guarded descent stopped 5 mm above
    it four times ("the hand found no block"). On blocks the pad now feels deeper, then to either side."""
    import types

    from demonet_robot_dmcontrol.executor import SimRobot

    w = World(WorldOptions(blocks=["red", "green"], with_hand=False))
    w.set_block("red", np.array([0.013, 0.031, BLOCK / 2]))
    w.set_block("green", np.array([0.012, 0.033, 1.5 * BLOCK]))  # as the truth had them
    w.physics.forward()
    w.step(300)
    arm = SimArm(w)
    g = grasp_point(np.array([0.012, 0.0, 0.095]))  # where the camera saw green
    arm.approach(g + [0, 0, 0.05], 1.4)
    assert not arm.descend_until_contact(g, extra=0.015)  # the descent as it was
    arm.move_to(arm.tip() + [0, 0, 0.05], 0.3)
    found = SimRobot._feel_for(types.SimpleNamespace(arm=arm), g)
    assert found is not None
    arm.magnet(True)
    arm.move_to(found + [0, 0, 0.05], 0.5)
    arm.settle(0.3)
    assert w.block_pos("green")[2] > 2 * BLOCK and w.block_pos("red")[2] < BLOCK  # green lifted, red left


def test_a_move_out_of_reach_is_found_before_the_arm_moves_and_a_carry_out_of_reach_stops_it():
    w = World(WorldOptions(blocks=["red"], with_hand=False))
    arm = SimArm(w)
    q0 = np.array(w.arm_joints.qpos, float)
    near = [grasp_point(np.array([x * BLOCK, 0.0, BLOCK / 2])) for x in (-3, 0, 3)]
    err, _ = arm.reach_error(near)
    assert err < REACH_TOL
    far = grasp_point(np.array([0.65, 0.0, BLOCK / 2]))  # beyond the table's end and the rail's
    err, where = arm.reach_error(near + [far])
    assert err > 0.05 and np.allclose(where, far)
    assert np.allclose(w.arm_joints.qpos, q0)  # solved on the IK's own data: nothing moved
    arm.approach(near[1] + [0, 0, 0.05])
    before = arm.tip()
    with pytest.raises(OutOfReach, match="the arm stopped"):
        arm.follow(np.linspace(near[1] + [0, 0, 0.05], far, 30), 1.0, stop_above=2 * REACH_TOL)
    stopped = arm.tip()
    assert stopped[0] < 0.50 and np.linalg.norm(stopped - before) < 0.5  # it stopped short, it did not swing on


def test_a_step_the_arm_cannot_do_is_refused_before_anything_moves(paper_models, paper_videos, monkeypatch):
    """(Every step of the paper's cases is in reach: the refusal is provoked by a tolerance no IK meets.)"""
    from demonet.interfaces import PlanStep
    import demonet_robot_dmcontrol.executor as ex

    robot = _two_block_robot(paper_models, paper_videos)
    blocks = robot.world.block_positions()
    q0 = np.array(robot.world.arm_joints.qpos, float)
    monkeypatch.setattr(ex, "REACH_TOL", -1.0)
    res = robot.execute_step(PlanStep("t1", {"p1": 1}, {"p3": 1}))
    assert not res.ok and "refused before moving" in res.message and "block's way to" in res.message, res.message
    assert "red" in res.message
    assert robot.steps_done == 0 and np.allclose(robot.world.arm_joints.qpos, q0)
    after = robot.world.block_positions()
    assert all(np.allclose(after[c], blocks[c], atol=1e-4) for c in blocks)


def test_a_plan_with_a_step_out_of_reach_is_refused_whole_before_its_first_step(paper_models, paper_videos,
                                                                                 monkeypatch):
    """The whole plan is checked before the arm stirs (ChecksReach, asked by the core's executor): each step's
    way worked out with the blocks where the steps before leave them. (Provoked, as above: the arm is made to
    miss any set-down higher than the table, so only the step that stacks is out of reach.)"""
    import re

    import demonet_robot_dmcontrol.arm as arm_mod
    from demonet.executor import Executor

    robot = _two_block_robot(paper_models, paper_videos)
    blocks = robot.world.block_positions()
    q0 = np.array(robot.world.arm_joints.qpos, float)
    table = grasp_point(np.array([0.0, 0.0, BLOCK / 2]))[2]
    reach = arm_mod.SimArm.reach_error

    def no_stacking(self, points, high=arm_mod.SAFE_Z, offsets=None):
        if points[-1][2] > table + BLOCK / 2:
            return 0.05, np.array(points[-1])
        return reach(self, points, high=high, offsets=offsets)

    monkeypatch.setattr(arm_mod.SimArm, "reach_error", no_stacking)
    net = robot._net
    stacking = [t for t in ("t1", "t2") if net.places[net.transitions[t].moved[1]].relation != "none"]
    assert stacking == ["t2"]  # the paper's 2-block task: a block moved on the table, then one onto it
    out = Executor(robot, net).run(["t1", "t2"])
    assert not out.success and out.problem.startswith("refused before moving: step 2 of the plan, t2 refused "
                                                      "before moving"), out.problem
    assert robot.steps_done == 0 and not out.steps and np.allclose(robot.world.arm_joints.qpos, q0)
    after = robot.world.block_positions()
    assert all(np.allclose(after[c], blocks[c], atol=1e-4) for c in blocks)  # nothing moved
    # the refused set-down is over where t1 will have put its block, not where that block stands now
    x = float(re.search(r"short at \[([-0-9.e]+),", out.problem).group(1))
    first = robot._move(net.transitions["t1"], robot._look())
    assert abs(x - float(first.goal[0])) < 0.3 * BLOCK and abs(x - float(first.start[0])) > BLOCK, (x, first)


def _two_block_robot(paper_models, paper_videos):
    """The simulated robot with the paper's 2-block model, its world set up as the start picture shows it."""
    from demonet.sources import read_image

    model = paper_models["2block"]
    robot = manager().create("robot", "dmcontrol", {"model_dir": str(model)})
    robot._load(model)
    robot.setup_world(robot.layout_from_picture(read_image(paper_videos["2block-exact"] / "initial.png")),
                      record=False)
    return robot


def test_a_carry_stopped_out_of_reach_lets_the_block_go_and_goes_home(paper_models, paper_videos, monkeypatch):
    """(The IK's failure mid-carry is provoked: every step of the paper's cases is in reach.)"""
    from demonet.interfaces import PlanStep
    from demonet_kit.arm import HOME
    import demonet_robot_dmcontrol.arm as arm_mod

    robot = _two_block_robot(paper_models, paper_videos)
    follow = arm_mod.SimArm.follow

    def stops_half_way(self, points, seconds, stop_above=None, offsets=None):
        if stop_above is None:
            return follow(self, points, seconds, offsets=offsets)
        follow(self, points[: len(points) // 2], seconds / 2)
        raise OutOfReach("the arm stopped: it reaches 30 mm short of [0.3, 0.0, 0.2]", points[-1], 0.03)

    monkeypatch.setattr(arm_mod.SimArm, "follow", stops_half_way)
    res = robot.execute_step(PlanStep("t1", {"p1": 1}, {"p3": 1}))
    assert not res.ok and "the arm stopped" in res.message and "let go" in res.message, res.message
    assert float(np.ravel(robot.world.magnet.ctrl)[0]) == 0.0  # the magnet off
    assert np.linalg.norm(np.array(robot.world.arm_joints.qpos) - HOME) < 0.1  # and the arm home
    robot.world.step(500)
    assert robot.world.block_velocity("red") < 1e-2 and robot.world.block_pos("red")[2] < BLOCK  # on the table


def test_a_scripted_pick_and_place_stacks_a_block_that_stands_for_two_seconds():
    w = World(WorldOptions(blocks=["red", "blue"], with_hand=False))
    w.set_block("red", place_xy(-3))
    w.set_block("blue", place_xy(0))
    w.physics.forward()
    w.step(200)
    arm = SimArm(w)
    g = grasp_point(w.block_pos("red"))
    arm.approach(g + [0, 0, 0.05])
    assert arm.descend_until_contact(g)
    arm.magnet(True)
    goal = grasp_point(w.block_pos("blue") + [0, 0, BLOCK])
    s = np.linspace(0, 1, 60)[:, None]
    path = g + 0.012 + (goal - g) * s
    path[:, 2] += 0.08 * np.sin(np.pi * s[:, 0])
    arm.follow(path, 1.5)
    arm.move_to(goal - [0, 0, 0.004], 0.3)
    arm.magnet(False)
    arm.home()
    t0 = w.time
    arm.settle(2.0)
    assert w.time - t0 >= 2.0 - 1e-6
    red, blue = w.block_pos("red"), w.block_pos("blue")
    assert abs(red[2] - (blue[2] + BLOCK)) < 0.003 and np.linalg.norm(red[:2] - blue[:2]) < 0.4 * BLOCK
    assert w.block_velocity("red") < 1e-3


def _carry(w: World, arm: SimArm, colour: str, to_x: float, stance: tuple[float, float]) -> float:
    """Take ``colour`` where it stands, carry it to ``to_x`` (block widths) on the table and set it down, the
    torso at ``stance`` (offsets at the take and the set-down); the block's turn about the vertical (degrees)."""
    g0, g1 = grasp_point(w.block_pos(colour)), grasp_point(place_xy(to_x) + [0, 0, BLOCK / 2])
    path = np.linspace(g0 + [0, 0, 0.07], g1 + [0, 0, 0.07], 60)
    arm.offset = stance[0]
    arm.approach(g0 + [0, 0, 0.05])
    assert arm.descend_until_contact(g0)
    arm.magnet(True)
    arm.move_to(g0 + [0, 0, 0.07], 0.5)
    arm.follow(path, 1.8, offsets=np.linspace(stance[0], stance[1], len(path)))
    arm.move_to(g1 - [0, 0, 0.004], 0.6)
    arm.settle(0.2)
    arm.magnet(False)
    arm.move_to(arm.tip() + [0, 0, 0.05], 0.4)
    arm.home()
    arm.settle(0.5)
    q = w.block_quat(colour)
    return float(np.degrees(2 * np.arctan2(q[3], q[0])))


def test_a_block_carried_across_the_table_turns_little_with_the_stance_the_rail_gives():
    """The 5-joint arm cannot choose its hand's heading with the pad down: a block carried from one end of
    the table to the middle turns with it (some 45 degrees), and set down beside another its corner sweeps
    into it. The rail is a sixth degree of freedom: the stance chosen by the dry run of the whole move
    (SimArm.stances, SimArm.transit) turns it a few degrees, and the arm reaches every point of it."""
    from demonet_robot_dmcontrol.arm import TURN_OK, quarter

    w = World(WorldOptions(blocks=["red", "blue"], with_hand=False, view="wide"))
    arm = SimArm(w)
    w.set_block("red", place_xy(-6.6))
    w.set_block("blue", place_xy(6.6))
    w.step(200)
    g0, g1 = grasp_point(w.block_pos("red")), grasp_point(place_xy(2.0) + [0, 0, BLOCK / 2])
    usual, options = arm.stances(g0, g1)
    assert usual > 30 and options and options[0][0] < usual / 2, (usual, options[:3])
    way = [g0 + [0, 0, 0.05], g0, *np.linspace(g0 + [0, 0, 0.07], g1 + [0, 0, 0.07], 60), g1]
    chosen = None
    for _, o0, o1 in options[:6]:
        err, turn = arm.transit(way, [o0] * 2 + [o0 + (o1 - o0) * i / 59 for i in range(60)] + [o1])
        if err <= 2 * REACH_TOL and turn < 2 * TURN_OK:
            chosen = (o0, o1)
            break
    assert chosen is not None
    assert arm.transit(way, [0.0] * len(way))[1] > 30  # the usual stance, as the dry run goes: the same turn
    turned = _carry(w, arm, "red", 2.0, chosen)
    assert abs(quarter(turned)) < 2 * TURN_OK, turned
    assert arm.max_error <= 2 * REACH_TOL and np.linalg.norm(w.block_pos("red")[:2] - place_xy(2.0)[:2]) < 0.25 * BLOCK
    assert arm.offset == 0.0 and abs(float(w.rail_joint.qpos[0])) < 1e-3  # home: the stance given back
    turned = _carry(w, arm, "blue", -2.0, (0.0, 0.0))  # from the other end, standing as usual: it turns
    assert abs(quarter(turned)) > 20, turned


def test_the_demonstrators_video_decodes_and_its_truth_matches_the_rendered_blocks(paper_videos):
    d = paper_videos["2block-exact"]
    truth = json.loads((d / "2block-exact.truth.json").read_text())
    frames, fps = read_video(d / "2block-exact.mp4")
    assert len(frames) == len(truth["frames"]) and fps == 30
    for i in (0, len(frames) - 1):  # at rest, the block's colour is where the truth projects it
        for colour, (u, v) in truth["frames"][i]["pixels"].items():
            px = frames[i][int(round(v)), int(round(u))].astype(float)
            want = np.array(COLOURS[colour][::-1]) * 255
            assert np.argmax(px) == np.argmax(want), (colour, px)
    for name in ("initial", "intermediate", "final"):
        assert cv2.imread(str(d / f"{name}.png")) is not None
    assert [mv["block"] for mv in truth["moves"]] == ["red", "blue"]


def test_the_nao_arm_demonstrates_a_scenario_under_physics_and_is_filmed(tmp_path):
    """--demonstrator nao: the NAO-style arm itself carries the scenario out with its magnet (a teleoperated
    robot's demonstration); by the truth both moves are done, and the arm is in the film while it works and
    out of it at the start and the end."""
    from demonet_kit.conditions import Conditions, with_look

    sim = manager().simulator()
    paths = sim.demonstrate("2block-exact", tmp_path, conditions=with_look(Conditions(), demonstrator="nao"))
    truth = json.loads(paths["truth"].read_text())
    end = truth["frames"][-1]["blocks"]
    assert abs(end["red"][0] - LOCATIONS["C"] * BLOCK) < 0.3 * BLOCK and abs(end["red"][2] - BLOCK / 2) < 0.005
    assert abs(end["blue"][0] - end["red"][0]) < 0.3 * BLOCK and abs(end["blue"][2] - 1.5 * BLOCK) < 0.005
    frames, _ = read_video(paths["video"])
    first, last = frames[0].astype(int), frames[-1].astype(int)
    middle = frames[truth["moves"][0]["first_frame"] + 40].astype(int)
    assert np.abs(middle - first).mean() > 2.0  # the arm is in view mid-move (a few % of the picture's pixels)
    assert np.abs(last[:40] - first[:40]).mean() < 0.5  # and gone at the end (the top rows: wall, no block)
    with pytest.raises(ValueError, match="drawn renderer has no NAO-style arm"):
        from demonet_kit.drawn import film
        film(load_scenario("2block-exact"), tmp_path / "d", with_look(Conditions(), demonstrator="nao"))


def test_scenarios_ship_for_the_paper_and_beyond_and_bad_ones_are_clear_errors(tmp_path):
    names = set(scenario_names())
    assert {"2block-exact", "2block-tap", "2block-greenblue", "3block-exact", "3block-other",
            "4block-two-stacks", "tower-of-three"} <= names
    for n in names:
        load_scenario(n)
    with pytest.raises(ScenarioError, match="unknown location"):
        parse_scenario({"blocks": {"red": "nowhere"}})
    with pytest.raises(ScenarioError, match="unknown block"):
        parse_scenario({"blocks": {"red": "L"}, "moves": [{"move": "red", "onto": "green"}]})
    with pytest.raises(ScenarioError, match="no scenario"):
        load_scenario(str(tmp_path / "missing.yaml"))


def test_a_plan_over_the_bus_through_the_core_executor_reaches_the_goal(paper_models, paper_videos, demonet_bus):
    """The robot stage (the core's executor) runs the simulator: refused transitions, then a whole plan."""
    from demonet.modelio import load_net
    from demonet.stage import RobotRunner

    model = paper_models["2block"]
    robot = _two_block_robot(paper_models, paper_videos)
    runner = RobotRunner(demonet_bus, robot, net=load_net(model), model_dir=str(model),
                         planner=manager().create("planner", "astar"), token=False)
    runner.start()
    try:
        def ask(req):
            got = demonet_bus.query(demonet_bus.keys.execute, req, m.ExecuteReply, timeout=120)
            assert got, "no reply from the robot stage"
            return got[0]

        refused = ask(m.ExecuteRequest(plan=["t1", "t9"]))
        assert not refused.ok and "t9" in refused.error
        elsewhere = ask(m.ExecuteRequest(plan=["t1"], model_dir=str(paper_models["3block"])))
        assert not elsewhere.ok and "only its own model" in elsewhere.error
        reply = ask(m.ExecuteRequest(plan=["t1", "t2"]))
    finally:
        runner.stop()
        runner.join(2)
    assert reply.ok and reply.steps_done == 2, reply
    assert reply.final_marking == {"p4": 1, "p5": 1}
    red, blue = robot.world.block_pos("red"), robot.world.block_pos("blue")  # the truth agrees with the camera
    assert abs(blue[2] - red[2] - BLOCK) < 0.004


@pytest.mark.parametrize("six", [["red", "green", "blue", "yellow", "orange", "purple"],
                                 ["red", "green", "blue", "yellow", "magenta", "cyan"]])  # a scene's
def test_the_colour_map_tells_six_block_colours_apart(six):
    assert set(six) <= set(COLOURS)
    w = World(WorldOptions(blocks=six, with_arm=False, with_hand=False))
    for i, c in enumerate(six):
        w.set_block(c, place_xy(-4 + 1.6 * i))
    w.physics.forward()
    vis = manager().create("vision", "som", {})
    img = np.ascontiguousarray(w.render()[:, :, ::-1])
    labels = [colour for colour, _ in vis.states_in_image(img)]
    assert len(labels) == 6 and len(set(labels)) == 6
    assert sorted(labels) == sorted(six)  # and they are named by their hues


def test_the_simulator_camera_publishes_frames_live_on_the_bus(demonet_cmd):
    import subprocess

    from demonet.bus import Bus, BusConfig
    from demonet.testing import free_port

    ep = f"tcp/127.0.0.1:{free_port()}"
    with Bus(BusConfig(listen=[ep]), cell="cam") as bus:
        inbox = bus.subscribe(bus.keys.frames("front"))
        res = subprocess.run([*demonet_cmd, "run", "source", "--impl", "sim-camera", "--option", "scenario=2block-exact",
                              "--option", "realtime=false", "--connect", ep, "--cell", "cam"], capture_output=True,
                             text=True, timeout=120)
        assert res.returncode == 0, res.stderr
        frames = []
        while (item := inbox.get(timeout=0.5)) is not None:
            frames.append(m.decode(m.Frame, item[1]))
    assert frames and frames[-1].eos and frames[0].width == 320 and frames[0].demo == "2block-exact"
    assert len(frames) > 150  # live: latest frame wins, but on loopback nearly every frame arrives


def imitate_2block(demonet_cmd, model, videos, out, *extra, timeout=600, task="2block-exact"):
    """`demonet imitate` of the 2-block task (or ``task``) from its demonstration's pictures (a process of its
    own)."""
    import subprocess

    v = videos[task]
    return subprocess.run([*demonet_cmd, "imitate", str(model), "--initial", str(v / "initial.png"), "--final",
                           str(v / "final.png"), "--out", str(out), *extra], capture_output=True, text=True,
                          timeout=timeout)


@pytest.mark.slow
def test_a_fault_the_net_knows_is_recovered_and_judged_by_the_camera_and_the_truth(demonet_cmd, paper_models,
                                                                                  paper_videos, tmp_path):
    """`--fault undo@1`: after the first step a person puts the block back; the executor sees it, plans
    again from what it sees, and reaches the goal — by the camera and by the simulator's ground truth."""
    res = imitate_2block(demonet_cmd, paper_models["2block"], paper_videos, tmp_path, "--fault", "undo@1")
    assert res.returncode == 0, res.stderr[-2000:]
    doc = json.loads((tmp_path / "result.json").read_text())
    assert doc["success"] and doc["truth_success"] and doc["replans"] >= 1
    assert [f["kind"] for f in doc["faults"]] == ["undo"] and doc["corrections"] == 0


@pytest.mark.slow
def test_a_swap_the_papers_places_cannot_see_is_seen_by_colour_and_grounded(demonet_cmd, paper_models, paper_videos,
                                                                           tmp_path):
    """`--fault swap@3` on the 3-block task: blue and green exchanged before the last move (the bridge). The
    paper's places are states, not colours, so the marking is the one the step fires from; the robot, which
    sees colours too, notices that other blocks are in its places than at its last look, begins nothing,
    and grounds the moves the net shows (shift, unstack, bridge) for the blocks where they are and the
    goal picture (a spare spot from the start picture): green out of the way, blue into place, green across
    both. No correction is asked for; both judges agree."""
    res = imitate_2block(demonet_cmd, paper_models["3block"], paper_videos, tmp_path, "--fault", "swap@3",
                         "--scenario", "3block-exact", task="3block-exact")
    doc = json.loads((tmp_path / "result.json").read_text())
    assert res.returncode == 0, (res.stderr[-2000:], doc.get("problem"))
    assert [f["kind"] for f in doc["faults"]] == ["swap"] and "exchanged" in doc["exchanged"], doc["faults"]
    assert doc["success"] and doc["truth_success"] and all(b["ok"] for b in doc["truth"].values()), doc["truth"]
    assert doc["regrounded"] == 1 and doc["corrections"] == 0
    done = [st["transition"] for st in doc["steps"] if st.get("ok")]
    assert done[:2] == ["t1", "t2"] and len(done) == 5 and "_across_" in done[-1], done


def test_a_state_no_demonstration_shows_stops_with_the_situation_and_exit_4(demonet_cmd, paper_models, paper_videos,
                                                                            tmp_path):
    """`--fault knock@1 --recover ask`: the block just placed is pushed beside the other; no demonstration
    shows a way on from there, and a person is to be asked (not the net's moves grounded). The executor stops,
    says what it sees, writes situation.json and situation.png, and exits 4 (not 1: a correction is asked
    for, not a failure)."""
    import subprocess

    v = paper_videos["2block-exact"]
    res = imitate_2block(demonet_cmd, paper_models["2block"], paper_videos, tmp_path, "--fault", "knock@1",
                         "--recover", "ask")
    assert res.returncode == 4, res.stderr[-2000:]
    situation = json.loads((tmp_path / "situation.json").read_text())
    assert {b["colour"] for b in situation["blocks"]} == {"red", "blue"} and situation["problem"]
    assert cv2.imread(str(tmp_path / "situation.png")) is not None
    doc = json.loads((tmp_path / "result.json").read_text())
    assert not doc["success"] and not doc["truth_success"] and doc["situation"] == situation
    bad = imitate_2block(demonet_cmd, paper_models["2block"], paper_videos, tmp_path / "x", "--fault", "melt@1")
    assert bad.returncode != 0 and "KIND@STEP" in bad.stderr and "Traceback" not in bad.stderr
    # the person shows the way out on video (here the simulated demonstrator, filmed by its camera), it is
    # learned like any demonstration, and the imitation goes on from the situation
    import shutil

    model = tmp_path / "model"
    shutil.copytree(paper_models["2block"], model)
    corr = tmp_path / "correction"
    film = subprocess.run([*demonet_cmd, "demonstrate", "--correct", str(tmp_path), "--out", str(corr)],
                          capture_output=True, text=True, timeout=600)
    assert film.returncode == 0, film.stderr[-2000:]
    learned = subprocess.run([*demonet_cmd, "learn", str(corr / "correction.mp4"), "--model", str(model), "--out",
                              str(model), "--quiet"], capture_output=True, text=True, timeout=600)
    assert learned.returncode == 0, learned.stderr[-2000:]
    net = json.loads((model / "model.json").read_text())
    assert len(net["transitions"]) == 3 and len(net["places"]) == 6  # a new place, and the way out of it
    on = subprocess.run([*demonet_cmd, "imitate", str(model), "--final", str(v / "final.png"), "--out",
                         str(tmp_path / "resumed"), "--resume", str(tmp_path)], capture_output=True, text=True,
                        timeout=600)
    assert on.returncode == 0, on.stderr[-2000:]
    doc = json.loads((tmp_path / "resumed" / "result.json").read_text())
    assert doc["success"] and doc["truth_success"]


def test_a_block_dropped_onto_its_supports_edge_is_taken_again_and_set_down_square(demonet_cmd, paper_models,
                                                                                     paper_videos, tmp_path):
    """drop@2:0.75 on the 2-block task: the magnet lets the blue block go above red's edge, and it comes to rest
    on red half a block off centre: on red by the net (so no move of it says otherwise), 0.3 block and more from
    where the demonstration left it by the truth. The look after the step sees it off its aim, and the arm takes
    it again where it lies and sets it down square (benchmarks/recovery.py, seed 8, lost it before)."""
    res = imitate_2block(demonet_cmd, paper_models["2block"], paper_videos, tmp_path, "--fault", "drop@2:0.75")
    doc = json.loads((tmp_path / "result.json").read_text())
    assert res.returncode == 0, (res.stderr[-2000:], doc.get("problem"))
    assert [(f["kind"], f["step"]) for f in doc["faults"]] == [("drop", 2)], doc["faults"]
    assert "taken again and set down square" in doc["steps"][-1]["message"], doc["steps"]
    assert doc["success"] and doc["truth_success"] and doc["corrections"] == 0, doc["truth"]


@pytest.mark.slow
def test_a_repeated_drop_landing_elsewhere_is_put_back_by_the_schemas_asking_nobody(demonet_cmd, paper_models,
                                                                                     paper_videos, tmp_path):
    """The 3-block task, the blue block dropped twice on its way to C-0.6: half way it lands on the table 1.1
    blocks short; at 0.7 of the carry it comes down on green at C. Neither is a state any demonstration
    showed; each time the moves the net shows (shift, unstack, bridge) are grounded for the blocks as the
    camera sees them, and the arm reaches the goal by the truth with no correction asked."""
    import shutil

    model = tmp_path / "model"
    shutil.copytree(paper_models["3block"], model)
    seen = []
    for out, fault in (("a", "drop@2"), ("b", "drop@2:0.7")):
        res = imitate_2block(demonet_cmd, model, paper_videos, tmp_path / out, "--fault", fault, "--corrections",
                             "auto", "--scenario", "3block-exact", timeout=900, task="3block-exact")
        doc = json.loads((tmp_path / out / "result.json").read_text())
        assert res.returncode == 0, (res.stderr[-2000:], doc.get("problem"))
        assert doc["success"] and doc["truth_success"] and doc["corrections"] == 0, doc["truth"]
        assert doc["regrounded"] >= 1 and doc["off_places"], doc
        seen.append(doc["off_places"])
    assert seen[0] != seen[1], seen


@pytest.mark.slow
@pytest.mark.parametrize("task,fault", [("2block", "knock@1"), ("2block", "drop@1"), ("3block", "knock@1")])
def test_corrections_auto_learns_the_way_out_once_and_never_asks_again(demonet_cmd, paper_models, paper_videos,
                                                                       tmp_path, task, fault):
    """With ``--recover ask`` (a person asked, not the net's moves grounded). knock: the block just placed
    pushed aside; drop: the block slips from the magnet mid-carry and lands
    where physics puts it (the vision reads the nearest location, the geometry says it is not there). On
    the 3-block task the knocked block lands in the spot the next step needs: the corrected net's two
    shortest plans differ in order, and only the one that clears that spot first can be carried out."""
    import shutil

    model = tmp_path / "model"
    shutil.copytree(paper_models[task], model)
    scenario = f"{task}-exact"
    first = imitate_2block(demonet_cmd, model, paper_videos, tmp_path / "a", "--fault", fault, "--corrections", "auto",
                           "--recover", "ask", timeout=900, task=scenario)
    assert first.returncode == 0, first.stderr[-2000:]
    a = json.loads((tmp_path / "a" / "result.json").read_text())
    assert a["success"] and a["truth_success"] and a["corrections"] == 1
    again = imitate_2block(demonet_cmd, model, paper_videos, tmp_path / "b", "--fault", fault, "--recover", "ask",
                           task=scenario)
    assert again.returncode == 0, again.stderr[-2000:]
    b = json.loads((tmp_path / "b" / "result.json").read_text())
    assert b["success"] and b["truth_success"] and b["corrections"] == 0 and b["replans"] >= 1


def test_a_grounded_spot_beside_one_block_keeps_its_gap_to_that_block_as_seen():
    """A bridge's second foot goes 1.2 blocks from the first by the goal picture; the first, set down 0.15 block
    off its own spot (a long carry lets it slip on the pad), would leave the second 3 mm; and a neighbour the
    arm set down turned 19 degrees (no stance) reaches 0.64 block from its centre (the 3-block swap's recovery
    set blue down 1.24 from such a red, onto its corner). The spot is moved away from the nearest column's foot
    as the camera sees it, by what it takes to leave 1.15 blocks (up to 0.2) or, beside a block set down turned,
    toward 1.3 by up to 0.1; never nearer than 1.15 to a block beyond it; left where it is when 1.15 cannot be
    had."""
    from types import SimpleNamespace

    from demonet import Block
    from demonet_robot_dmcontrol.executor import Seen, SimRobot

    def seen(colour, x, level=0):
        return Seen(Block(colour, (0.0, 0.0), (0.0, 0.0), (x, level + 0.5), None),
                    np.array([x * BLOCK, 0.0, (level + 0.5) * BLOCK]))

    def goal_x(spot, blocks, moved=None, turned=()):
        moved = moved or seen("green", -2.0)
        dst = SimpleNamespace(support="", x=spot, id="s4", meaning="green on the table at s4")
        return float(SimRobot._grounded_goal(None, dst, moved, [moved, *blocks], turned=set(turned))[0]) / BLOCK

    assert goal_x(-0.69, [seen("red", 0.55)], turned={"red"}) == pytest.approx(-0.75)  # the swap's: 1.24 to 1.3
    assert goal_x(-0.69, [seen("red", 0.55)]) == pytest.approx(-0.69)  # a red set down square: 1.24 is room
    assert goal_x(2.188, [seen("blue", 0.988)]) == pytest.approx(2.188)  # where the goal has it: 1.2 off
    assert goal_x(2.188, [seen("blue", 0.988)], turned={"blue"}) == pytest.approx(2.288)  # blue turned: to 1.3
    assert goal_x(2.188, [seen("blue", 1.14)]) == pytest.approx(2.29)  # 1.05 off: to 1.15 (and no farther
    assert goal_x(2.188, [seen("blue", 1.14)], turned={"blue"}) == pytest.approx(2.29)  # with 0.2: read at it)
    assert goal_x(2.188, [seen("blue", 0.8)], turned={"blue"}) == pytest.approx(2.188)  # 1.39 off: left as it is
    assert goal_x(2.188, [seen("blue", 3.236)]) == pytest.approx(2.086)  # the neighbour on the other side
    assert goal_x(2.188, [seen("blue", 1.14), seen("red", 1.16, 1)]) == pytest.approx(2.29)  # a column: one
    assert goal_x(2.188, [seen("blue", 1.30)]) == pytest.approx(2.188)  # 0.2 leaves 1.09: left as it is
    assert goal_x(2.188, [seen("blue", 1.14), seen("red", 3.4)]) == pytest.approx(2.188)  # no room for 1.15
    assert goal_x(2.188, [seen("blue", 1.14), seen("red", 3.5)]) == pytest.approx(2.29)  # room enough
    assert goal_x(2.188, [seen("blue", 1.088), seen("red", 3.438)]) == pytest.approx(2.238)  # between two:
    assert goal_x(2.188, [seen("blue", 1.088), seen("red", 3.438)], turned={"blue"}) == pytest.approx(2.288)
    # (1.15 and 1.2; 1.2 and 1.15 beside a turned blue); a block beyond on another limits it too, and the moved
    # block itself never does
    assert goal_x(2.188, [seen("blue", 0.988), seen("red", 3.6), seen("yellow", 3.25, 1)],
                  turned={"blue"}) == pytest.approx(2.188)
    assert goal_x(2.188, [seen("blue", 0.988)], moved=seen("green", 2.5), turned={"blue"}) == pytest.approx(2.288)
    with pytest.raises(Exception, match="already there"):
        goal_x(2.188, [seen("blue", 1.5)])
