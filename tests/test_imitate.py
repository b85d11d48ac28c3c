"""Imitation from pictures as the core's use case, for any robot (demonet.usecases.imitate): the hardware stub
over the bus (a real router, the fake arm bridge and `demonet imitate --robot hardware` as processes on
loopback), blind or looking through a camera; and robots' capabilities declared, not found by their methods."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from demonet import Implementation, StepResult
from demonet.bus import Bus, BusConfig
from demonet.guard import PluginError
from demonet.interfaces import Looks, World, capability
from demonet.plugins import PluginManager, UnknownImplementation
from demonet.testing import free_port


def spawn(*argv, **kw):
    return subprocess.Popen(list(argv), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def stop(*procs):
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5)


@pytest.fixture
def hw_cell(demonet_cmd, tmp_path):
    """A router on loopback and the fake arm bridge of the hardware stub in a fresh cell, the bridge's
    camera picture (``picture``: what a robot that looks sees) starting as ``start`` shows it. Yields a
    function that starts them: ``start(picture_of_start, shows={step: picture})`` -> (endpoint, cell, log)."""
    procs = []

    def start(first, shows=None):
        ep, cell = f"tcp/127.0.0.1:{free_port()}", f"hw{free_port()}"
        procs.append(spawn(*demonet_cmd, "router", "--listen", ep))
        picture, log = tmp_path / "camera.png", tmp_path / "bridge.jsonl"
        shutil.copyfile(first, picture)
        extra = [a for step, img in (shows or {}).items() for a in ("--shows", f"{step}={img}")]
        bridge = spawn(sys.executable, "-m", "demonet_robot_hardware.fakebridge", "--connect", ep, "--cell", cell,
                       "--log", str(log), "--picture", str(picture), *extra)
        procs.append(bridge)
        assert bridge.stdout.readline().startswith("fake bridge ready"), bridge.stderr.read()
        with Bus(BusConfig(connect=[ep]), cell=cell) as bus:  # the bridge's token is up at the router
            assert bus.wait_alive(["hw-bridge"], timeout=30), bus.alive()
        return ep, cell, picture, log

    yield start
    stop(*procs)


def imitate(demonet_cmd, model, video, out, ep, cell, *extra):
    return subprocess.run([*demonet_cmd, "imitate", str(model), "--initial", str(video / "initial.png"), "--final",
                           str(video / "final.png"), "--out", str(out), "--robot", "hardware", "--connect", ep,
                           "--cell", cell, *extra], capture_output=True, text=True, timeout=300)


def carried(log):
    return [json.loads(line)["step"] for line in log.read_text().splitlines()] if log.exists() else []


def test_imitate_with_the_hardware_stub_over_the_bus_carries_the_two_block_plan_out(demonet_cmd, paper_models,
                                                                                    paper_videos, hw_cell, tmp_path):
    """The paper's 2-block case from its start and goal pictures, planned in `demonet imitate`, each step a
    joint trajectory to the fake bridge over a router and acknowledged; the robot cannot look (no looks), so
    its result says the markings are what the net expects."""
    video = paper_videos["2block-exact"]
    ep, cell, _, log = hw_cell(video / "initial.png")
    res = imitate(demonet_cmd, paper_models["2block"], video, tmp_path / "out", ep, cell)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    doc = json.loads((tmp_path / "out" / "result.json").read_text())
    assert doc["plan"] == ["t1", "t2"] and doc["success"] and doc["observed"] is False, doc
    assert doc["final_marking_seen"] == doc["final_marking_wanted"] == {"p4": 1, "p5": 1}
    assert carried(log) == ["t1", "t2"]  # the bridge carried each step out, once
    assert "truth_success" not in doc and not (tmp_path / "out" / "imitation.mp4").exists()  # no world, no film


def test_the_hardware_robot_looks_through_its_camera_and_sees_each_step_done(demonet_cmd, paper_models,
                                                                             paper_videos, hw_cell, tmp_path):
    """With looks (a picture a camera over the table writes: the bridge puts the picture of each step's
    outcome there before it acknowledges the step), the marking after each step is what the vision sees."""
    video = paper_videos["2block-exact"]
    ep, cell, picture, log = hw_cell(video / "initial.png", {"t1": video / "intermediate.png",
                                                            "t2": video / "final.png"})
    res = imitate(demonet_cmd, paper_models["2block"], video, tmp_path / "out", ep, cell, "--option",
                  f"looks={picture}")
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    doc = json.loads((tmp_path / "out" / "result.json").read_text())
    assert doc["observed"] is True and doc["success"] and doc["replans"] == 0, doc
    assert [s["marking_seen"] for s in doc["steps"]] == [{"p2": 1, "p3": 1}, {"p4": 1, "p5": 1}]
    assert carried(log) == ["t1", "t2"]


def test_a_hardware_robot_whose_camera_sees_no_change_replans_and_does_not_pretend(demonet_cmd, paper_models,
                                                                                   paper_videos, hw_cell, tmp_path):
    """The bridge acknowledges t1 but the camera still shows the start (a step acknowledged that moved
    nothing): the robot sees it, plans again from what it sees, and the imitation ends not done (exit 1)."""
    video = paper_videos["2block-exact"]
    ep, cell, picture, log = hw_cell(video / "initial.png")
    res = imitate(demonet_cmd, paper_models["2block"], video, tmp_path / "out", ep, cell, "--option",
                  f"looks={picture}")
    assert res.returncode == 1, res.stdout[-2000:] + res.stderr[-2000:]
    doc = json.loads((tmp_path / "out" / "result.json").read_text())
    assert not doc["success"] and doc["replans"] >= 1
    assert doc["steps"][0]["marking_seen"] == {"p1": 1, "p2": 1} and doc["final_marking_seen"] == {"p1": 1, "p2": 1}


def test_faults_and_scenarios_need_a_simulated_world(demonet_cmd, paper_models, paper_videos, hw_cell, tmp_path):
    video = paper_videos["2block-exact"]
    ep, cell, _, log = hw_cell(video / "initial.png")
    res = imitate(demonet_cmd, paper_models["2block"], video, tmp_path / "out", ep, cell, "--fault", "drop@1")
    assert res.returncode != 0 and "simulated world" in res.stderr and "Traceback" not in res.stderr
    assert carried(log) == []  # nothing was moved


def test_the_hardware_robot_looks_through_a_source_or_says_it_cannot(paper_models, paper_videos, tmp_path):
    """Its looks come through a source stage object, read by the model's vision: a picture (the ``image``
    source, read again at each look), a video played as a live camera (the ``camera`` source); without looks
    it cannot look (None), and a look that shows a state the net has no place for is OutsideNet."""
    from demonet.interfaces import OutsideNet
    from demonet.plugins import manager

    pm, model, video = manager(), str(paper_models["2block"]), paper_videos["2block-exact"]
    picture = tmp_path / "camera.png"
    shutil.copyfile(video / "initial.png", picture)
    robot = pm.create("robot", "hardware", {"model_dir": model, "looks": str(picture)})
    assert robot.observe() == {"p1": 1, "p2": 1}
    shutil.copyfile(video / "final.png", picture)
    assert robot.observe() == {"p4": 1, "p5": 1}  # the picture as it is now
    filmed = pm.create("robot", "hardware", {"model_dir": model, "looks": str(video / "2block-exact.mp4")})
    try:
        assert filmed.observe() == {"p1": 1, "p2": 1}  # the film's first frame: the blocks at the start
    finally:
        filmed.close()
    assert pm.create("robot", "hardware", {"model_dir": model}).observe() is None
    shutil.copyfile(paper_videos["3block-exact"] / "initial.png", picture)  # a third block: no place for it
    with pytest.raises(OutsideNet, match="green"):
        robot.observe()


# ------------------------------------------------------------------ capabilities, declared


class Arm:
    def __init__(self, options):
        pass

    def execute_step(self, step):
        return StepResult(True, "done")

    def observe(self):
        return None


class SimWorld(Arm):
    """Has every method of World."""

    def demonstrate(self, scenario, out, size=None, conditions=None):
        return {}

    def set_up(self, initial, final, *, scenario=None, resume=None, scene=False):
        pass

    def inject(self, faults, seed=None, steps=3):
        return list(faults)

    def faults_done(self):
        return []

    def truth(self):
        return True, {}

    def truth_position(self, colour):
        return None


class OldArm:
    """A robot written before observe() was in the protocol."""

    def __init__(self, options):
        pass

    def execute_step(self, step):
        return StepResult(True, "done")


def manager_with(*impls):
    from demonet.plugins import hookimpl

    class Plugin:
        @hookimpl
        def demonet_robot_implementations(self):
            return list(impls)

    return PluginManager(load_entrypoints=False, extra=[("robots", Plugin())])


def test_the_simulator_is_the_robot_that_declares_a_world_not_one_that_has_its_methods():
    pm = manager_with(Implementation("looks-like-a-world", SimWorld), Implementation("arm", Arm),
                      Implementation("sim", SimWorld, provides=(World,)))
    assert pm.with_capability("robot", World) == ["sim"] and pm.simulator_name() == "sim"
    sim = pm.simulator()
    assert capability(sim, World) is sim and capability(sim, Looks) is None
    assert capability(pm.create("robot", "looks-like-a-world"), World) is None  # methods alone declare nothing
    with pytest.raises(UnknownImplementation, match="simulated world"):
        manager_with(Implementation("arm", Arm)).simulator()


def test_a_robot_declaring_a_capability_it_lacks_is_named_when_built():
    pm = manager_with(Implementation("liar", Arm, provides=(World,)), Implementation("odd", Arm, provides=(int,)))
    with pytest.raises(PluginError, match="declares World but its Arm lacks .*demonstrate"):
        pm.create("robot", "liar")
    with pytest.raises(PluginError, match="no capability"):
        pm.create("robot", "odd")


def test_a_robot_without_observe_is_one_that_cannot_look():
    robot = manager_with(Implementation("old", OldArm)).create("robot", "old")
    assert robot.observe() is None and robot.execute_step(None).ok


def test_situation_json_is_written_and_read_by_one_schema(tmp_path):
    """situation.json: the typed Situation, written and read by demonet.usecases.situation; the recovery reads
    it typed; a file that is not one is a one-line error naming it."""
    from demonet_kit.recovery import correction_scenario
    from demonet.usecases.situation import (Situation, SituationBlock, SituationPlace, read_situation,
                                            write_situation)

    sit = Situation(problem="the red block lies 1.6 blocks from C, where no demonstration left one",
                    blocks=[SituationBlock("red", "C", "p3", [-0.0777, 0.0, 0.0255], [-0.0777, 0.0, 0.025], -1.554,
                                           False),
                            SituationBlock("blue", "R", "p2", [0.1439, 0.0, 0.0255], [0.1439, 0.0, 0.025], 2.878,
                                           True)],
                    expected_marking={"p2": 1, "p3": 1},
                    places={"p2": SituationPlace("R", "none", 2.88), "p3": SituationPlace("C", "none", 0.54)},
                    model="m", final="final.png")
    write_situation(tmp_path, sit)
    assert read_situation(tmp_path) == sit
    assert json.loads((tmp_path / "situation.json").read_text())["blocks"][0]["in_place"] is False
    assert correction_scenario(read_situation(tmp_path))["moves"] == [{"move": "red", "to_x": 0.54}]
    (tmp_path / "situation.json").write_text(json.dumps({"problem": "x", "blocks": [{"colour": "red"}]}))
    with pytest.raises(ValueError, match="not a situation"):
        read_situation(tmp_path)
