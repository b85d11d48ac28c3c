"""The hardware stub: with a (fake) bridge it sends checked trajectories; without one it fails at once."""

import json
import subprocess
import sys
import time

import pytest

from demonet import PlanStep
from demonet.bus import Bus, BusConfig
from demonet.learner import PaperLearner
from demonet_kit import paper_cases as pc
from demonet.plugins import manager
from demonet.testing import free_port


@pytest.fixture
def router(demonet_cmd):
    ep = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen([*demonet_cmd, "router", "--listen", ep], stderr=subprocess.DEVNULL)
    yield ep
    proc.terminate()
    proc.wait(5)


@pytest.fixture
def model(tmp_path):
    """The 2-block net with a motion library of synthetic moves, and stated positions."""
    import numpy as np

    from demonet import messages as m

    lr = PaperLearner(tmp_path)
    lr.learn(pc.two_block_exact())
    mot = manager().create("motion", "dmp-ap", {})
    for i, (a, b) in enumerate((((-3.0, 0.5), (0.0, 0.5)), ((3.0, 0.5), (0.0, 1.5)))):
        t = np.linspace(0, 1, 40)
        s = 10 * t ** 3 - 15 * t ** 4 + 6 * t ** 5
        pts = [m.TrajectoryPoint(float(tt), a[0] + (b[0] - a[0]) * ss, a[1] + (b[1] - a[1]) * ss + 1.2 * np.sin(np.pi * ss))
               for tt, ss in zip(t, s)]
        mot.identify(m.MotionSegment(object="x", trajectory=pts, changes=[]), "syn", i)
    mot.save(tmp_path)
    # the learner's kinds are k1, k2; the motion library's are m1, m2: map them as the pipeline would
    import json

    doc = json.loads((tmp_path / "model.json").read_text())
    for t, kind in zip(doc["transitions"], ("m1", "m2")):
        t["kind"] = kind
    (tmp_path / "model.json").write_text(json.dumps(doc))
    return tmp_path


def step(tid, start, goal):
    return PlanStep(tid, {}, {}, extra={"start": start, "goal": goal})


def test_without_a_bridge_it_fails_at_once_and_moves_nothing(router, model):
    robot = manager().create("robot", "hardware", {"model_dir": str(model), "connect": [router], "cell": "hw0"})
    try:
        t0 = time.monotonic()
        res = robot.execute_step(step("t1", [-0.15, 0, 0.025], [0.0, 0, 0.025]))
        assert not res.ok and "no hardware bridge" in res.message and "nothing was moved" in res.message
        assert time.monotonic() - t0 < 5
    finally:
        robot.close()


def test_with_a_bridge_each_step_is_a_checked_and_acknowledged_joint_trajectory(router, model):
    bridge = subprocess.Popen([sys.executable, "-m", "demonet_robot_hardware.fakebridge", "--connect", router,
                               "--cell", "hw1"], stdout=subprocess.PIPE, text=True)
    robot = manager().create("robot", "hardware", {"model_dir": str(model), "connect": [router], "cell": "hw1"})
    try:
        assert bridge.stdout.readline().startswith("fake bridge ready")
        with Bus(BusConfig(connect=[router]), cell="hw1") as bus:
            assert bus.wait_alive(["hw-bridge"], timeout=10)
        res = robot.execute_step(step("t1", [-0.15, 0, 0.025], [0.0, 0, 0.025]))
        assert res.ok and "acknowledged" in res.message and res.extra["points"] > 50
        res = robot.execute_step(step("t2", [0.15, 0, 0.025], [0.0, 0, 0.075]))
        assert res.ok
        refused = robot.execute_step(step("t7", [0, 0, 0.025], [0, 0, 0.025]))
        assert not refused.ok and "not in the model" in refused.message
        traj = robot.trajectory(step("t2", [0.15, 0, 0.025], [0.0, 0, 0.075]))
        assert max(traj.magnet) == 1.0 and traj.magnet[0] == 0.0 and traj.magnet[-1] == 0.0
    finally:
        robot.close()
        bridge.terminate()
        bridge.wait(5)


def test_the_robot_stage_runs_a_whole_plan_on_the_hardware_stub_over_the_bus(router, paper_models, demonet_cmd):
    """`demonet run robot --impl hardware` (its own process) with the fake bridge executes the 3-block plan
    through the core executor; a step the bridge reports not done is planned again and retried; a request
    naming another model is refused."""
    from demonet import messages as m

    cell = f"hwbus{free_port()}"
    model = paper_models["3block"]
    bridge = subprocess.Popen([sys.executable, "-m", "demonet_robot_hardware.fakebridge", "--connect", router,
                               "--cell", cell, "--fail", "t2"], stdout=subprocess.PIPE, text=True)
    stage = subprocess.Popen([*demonet_cmd, "run", "robot", "--impl", "hardware", "--model", str(model),
                              "--connect", router, "--cell", cell], stderr=subprocess.PIPE, text=True)
    try:
        assert bridge.stdout.readline().startswith("fake bridge ready")
        with Bus(BusConfig(connect=[router]), cell=cell) as bus:
            assert bus.wait_alive(["hw-bridge", "robot"], timeout=30), stage.stderr.read() if stage.poll() else ""
            steps = bus.subscribe(bus.keys.steps)
            got = bus.query(bus.keys.execute, m.ExecuteRequest(plan=["t1", "t2", "t3"]), m.ExecuteReply, timeout=60)
            assert got, "the robot stage did not answer"
            reply = got[0]
            assert reply.ok, reply
            assert reply.steps_done == 3 and reply.replans == 1, reply
            assert any("t2: failed" in s for s in reply.steps) and reply.final_marking == {"p7": 1, "p8": 1, "p9": 1}
            events = []  # what a watcher (view, record) saw on robot/steps: each step, the re-plan, the end
            while not (events and events[-1].done):
                item = steps.get(timeout=10)
                assert item is not None, events
                events.append(m.decode(m.StepEvent, item[1]))
            assert [(e.transition, e.ok) for e in events if e.transition] == [
                ("t1", True), ("t2", False), ("t2", True), ("t3", True)], events
            assert sum(1 for e in events if e.replan is not None) == 1
            assert events[-1].ok and events[-1].marking_seen == reply.final_marking
            other = bus.query(bus.keys.execute, m.ExecuteRequest(plan=["t1"], model_dir=str(paper_models["2block"])),
                              m.ExecuteReply, timeout=30)
            assert other and not other[0].ok and "only its own model" in other[0].error
        # the same over the command line (`demonet execute`: a request with an id, sent again if the robot restarts)
        cli = [*demonet_cmd, "execute", "t1,t2,t3", "--connect", router, "--cell", cell]
        done = subprocess.run([*cli, "--json"], capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        assert json.loads(done.stdout)["ok"] and json.loads(done.stdout)["steps_done"] == 3
        bad = subprocess.run([*demonet_cmd, "execute", "t1", "t99", "--connect", router, "--cell", cell],
                             capture_output=True, text=True, timeout=60)
        assert bad.returncode == 1 and "not done" in bad.stdout and "t99" in bad.stdout, (bad.stdout, bad.stderr)
    finally:
        for p in (stage, bridge):
            p.terminate()
            p.wait(10)
