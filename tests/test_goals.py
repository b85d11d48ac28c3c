"""Partial goals (``--goal at-least``) on every path a user has: over the bus to the planner stage (PlanRequest's
``goal``, `demonet plan --remote`), the robot stage's re-plans (ExecuteRequest's ``goal_mode``), and
`demonet imitate` from pictures with the simulator."""

from __future__ import annotations

import json
import signal
import subprocess

import msgspec
import pytest

from demonet import messages as m
from demonet.bus import Bus, BusConfig
from demonet.testing import free_port
from demonet_kit import paper_cases as pc


def test_a_plan_request_without_a_goal_decodes_as_exact_and_one_with_another_is_refused():
    """Old requests (and recordings) carry no ``goal``: they decode, exact. A goal the wire does not know is a
    malformed message, not an exact plan."""
    old = msgspec.msgpack.encode({"type": "plan_request", "schema": 1, "initial_marking": {"p1": 1},
                                  "final_marking": {"p3": 1}})
    assert m.decode(m.PlanRequest, old).goal == "exact"
    old_reply = msgspec.msgpack.encode({"type": "plan_reply", "schema": 1, "ok": True, "plan": ["t1"]})
    assert m.decode(m.PlanReply, old_reply).goal == "exact"
    assert m.decode(m.ExecuteRequest, msgspec.msgpack.encode({"type": "execute", "schema": 1,
                                                              "plan": ["t1"]})).goal_mode == "exact"
    bad = msgspec.msgpack.encode({"type": "plan_request", "schema": 1, "initial_marking": {}, "final_marking": {},
                                  "goal": "most"})
    with pytest.raises(m.MalformedMessage, match="goal"):
        m.decode(m.PlanRequest, bad)


@pytest.fixture
def planner_cell(demonet_cmd, tmp_path):
    """A router, and a planner stage (bfs) with the paper's 2-block model, as processes on a fresh cell."""
    from demonet.learner import PaperLearner

    model = tmp_path / "model"
    PaperLearner(model).learn(pc.two_block_exact())
    ep, cell = f"tcp/127.0.0.1:{free_port()}", f"goal{free_port()}"
    procs = [subprocess.Popen([*demonet_cmd, "router", "--listen", ep], stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True)]
    try:
        assert "listening" in procs[0].stderr.readline()
        procs.append(subprocess.Popen([*demonet_cmd, "run", "planner", "--impl", "bfs", "--model", str(model),
                                       "--connect", ep, "--cell", cell], stdout=subprocess.DEVNULL,
                                      stderr=subprocess.PIPE, text=True))
        with Bus(BusConfig(connect=[ep]), cell=cell) as bus:
            assert bus.wait_alive(["planner"], timeout=30), bus.alive()
        yield ep, cell, model
    finally:
        for p in procs[::-1]:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5)


def test_the_planner_stage_plans_a_partial_goal_over_the_bus(planner_cell, demonet_cmd):
    """A PlanRequest with goal at-least: the stage's plan moves red to the centre and leaves blue where it is;
    the same request exact is unreachable; the reply says which goal it planned for, on `plan` and on `plans`.
    `demonet plan --remote --connect ... --goal at-least` sends the same request and prints the stage's plan."""
    ep, cell, _ = planner_cell
    start = pc.TWO_BLOCK["initial"]
    ask = m.PlanRequest(initial_marking=start, final_marking={"p3": 1}, goal="at-least")
    with Bus(BusConfig(connect=[ep]), cell=cell) as bus:
        plans = bus.subscribe(bus.keys.plans)
        assert bus.wait_alive(["planner"], timeout=30)  # its token, declared after its queryable, seen here
        exact = bus.query(bus.keys.plan, m.PlanRequest(initial_marking=start, final_marking={"p3": 1}),
                          m.PlanReply, timeout=30)
        watched = None
        for _ in range(5):  # each answer is put on `plans` once; the stage may put one before it has heard
            partial = bus.query(bus.keys.plan, ask, m.PlanReply, timeout=30)  # of this subscriber
            while watched is None and (item := plans.get(timeout=3)) is not None:
                got = m.decode(m.PlanReply, item[1])  # (the exact request's refusal is put there too)
                watched = got if got.ok else None
            if watched is not None:
                break
        assert watched is not None, "no plan on `plans`"
    assert partial[0].ok and partial[0].plan == ["t1"] and partial[0].goal == "at-least", partial
    from demonet.domain.modelio import load_net

    net = load_net(str(planner_cell[2]))
    assert net.run(start, partial[0].plan) == {"p2": 1, "p3": 1}  # blue's token stayed in p2
    assert not exact[0].ok and "exact" in exact[0].error and exact[0].goal == "exact"
    assert watched.plan == ["t1"] and watched.goal == "at-least"

    def plan(*extra):
        return subprocess.run([*demonet_cmd, "plan", "--remote", "--connect", ep, "--cell", cell,
                               "--initial-marking", "p1=1,p2=1", "--final-marking", "p3=1", "--json", *extra],
                              capture_output=True, text=True, timeout=120)

    remote = plan("--goal", "at-least")
    assert remote.returncode == 0, remote.stderr[-1500:]
    doc = json.loads(remote.stdout)
    assert doc["plan"] == ["t1"] and doc["goal"] == "at-least" and doc["planner"] == "bfs"
    refused = plan()
    assert refused.returncode == 3 and "exact" in refused.stderr and "Traceback" not in refused.stderr


def test_plan_remote_without_a_cell_or_planner_is_a_one_line_error(demonet_cmd):
    res = subprocess.run([*demonet_cmd, "plan", "--remote", "--initial-marking", "p1=1", "--final-marking", "p3=1"],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode != 0 and "--remote" in res.stderr and "Traceback" not in res.stderr
    ep = f"tcp/127.0.0.1:{free_port()}"
    router = subprocess.Popen([*demonet_cmd, "router", "--listen", ep], stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE, text=True)
    try:
        assert "listening" in router.stderr.readline()
        res = subprocess.run([*demonet_cmd, "plan", "--remote", "--connect", ep, "--cell", f"none{free_port()}",
                              "--initial-marking", "p1=1", "--final-marking", "p3=1"],
                             capture_output=True, text=True, timeout=60)
    finally:
        router.send_signal(signal.SIGTERM)
        router.wait(10)
    assert res.returncode != 0 and "no planner stage 'planner' is alive" in res.stderr and "Traceback" not in res.stderr


def test_imitate_with_a_partial_goal_picture_succeeds_where_the_exact_goal_cannot(demonet_cmd, paper_models,
                                                                                 paper_videos, tmp_path):
    """The goal picture shows only the red block, in the centre (filmed by the simulator: the 2-block
    scenario without blue). Exact, it is no goal of the 2-block net (a block cannot vanish): no plan. At
    least: red to the centre is planned and carried out by the simulated arm, blue left where it stood;
    the camera's marking holds the goal and the simulator's ground truth has red where the picture has it."""
    from demonet.plugins import manager

    sim = manager().simulator()
    scenario = tmp_path / "red-to-centre.yaml"
    scenario.write_text("name: red-to-centre\nblocks: {red: L}\nmoves:\n  - {move: red, to: C}\n"
                        "variation: {seed: 1, jitter: 0.06, light: 0.1, camera: 0.001}\n")
    sim.demonstrate(str(scenario), tmp_path / "film")
    goal_picture = tmp_path / "film" / "final.png"
    model, start = paper_models["2block"], paper_videos["2block-exact"] / "initial.png"

    def imitate(out, *extra):
        return subprocess.run([*demonet_cmd, "imitate", str(model), "--initial", str(start), "--final",
                               str(goal_picture), "--out", str(tmp_path / out), *extra],
                              capture_output=True, text=True, timeout=600)

    exact = imitate("exact")
    assert exact.returncode != 0 and "exact" in exact.stderr and "Traceback" not in exact.stderr, exact.stderr[-1500:]
    partial = imitate("partial", "--goal", "at-least")
    assert partial.returncode == 0, partial.stdout[-2000:] + partial.stderr[-2000:]
    doc = json.loads((tmp_path / "partial" / "result.json").read_text())
    assert doc["goal_mode"] == "at-least" and doc["final_marking_wanted"] == {"p3": 1}
    assert doc["plan"] == ["t1"] and doc["success"] and doc["truth_success"], doc
    assert doc["final_marking_seen"] == {"p2": 1, "p3": 1}  # blue, free, stayed where it stood
    assert list(doc["truth"]) == ["red"]  # the truth is judged on what the goal picture shows


def test_the_robot_stage_keeps_the_goal_mode_of_an_execute_request_in_its_replans_journal_and_answer(tmp_path,
                                                                                                   demonet_bus):
    """ExecuteRequest.goal_mode at-least: the step slips (the camera sees nothing changed), the re-plan is for a
    partial goal (exact it would be none), the answer is done with blue left where it was; the journal's start
    says the mode, so a resumed run keeps it. The same request exact finds no re-plan and ends not done."""
    from demonet import StepResult
    from demonet.journal import ExecutionJournal
    from demonet.learner import PaperLearner
    from demonet.plugins import manager
    from demonet.stage import RobotRunner

    class SeeingArm:
        def __init__(self, net):
            self.net, self.marking, self.slipped = net, dict(pc.TWO_BLOCK["initial"]), False

        def execute_step(self, step):
            if not self.slipped:
                self.slipped = True
                return StepResult(True, "slipped back", observed_marking=dict(self.marking))
            self.marking = self.net.fire(self.marking, step.transition)
            return StepResult(True, "done", observed_marking=dict(self.marking))

        def observe(self):
            return dict(self.marking)

    lr = PaperLearner()
    lr.learn(pc.two_block_exact())

    arm = SeeingArm(lr.net)
    runner = RobotRunner(demonet_bus, arm, net=lr.net, model_dir=str(tmp_path), token=False,
                         planner=manager().create("planner", "bfs", {}))
    runner.setup()
    partial = runner.execute(m.ExecuteRequest(plan=["t1"], goal={"p3": 1}, goal_mode="at-least", id="partial"))
    assert partial.ok and partial.replans == 1 and partial.final_marking == {"p2": 1, "p3": 1}, partial
    arm.__init__(lr.net)  # the blocks back where they started, the first step to slip again
    exact = runner.execute(m.ExecuteRequest(plan=["t1"], goal={"p3": 1}, id="exact"))
    assert not exact.ok and "no plan from" in exact.error and "exact" in exact.error, exact  # exact: no re-plan
    journal = ExecutionJournal(tmp_path / "executions.jsonl")
    try:
        assert journal.get("partial").start.mode == "at-least" and journal.get("exact").start.mode == "exact"
        assert journal.get("partial").request.goal_mode == "at-least"
    finally:
        journal.close()


def scene_without_the_towers_top(demonet_cmd, tmp_path, seed, renderer=()):
    """`demonstrate --blocks 3 --goal tower:2@free` (start and goal pictures in tmp_path/scene), and a picture of
    its goal without the tower's top block (tmp_path/partial/initial.png, filmed from the goal's scenario with
    that block taken out). Returns (scene folder, that picture, the tower's foot, its top, the blocks shown)."""
    import yaml

    scene = tmp_path / "scene"
    subprocess.run([*demonet_cmd, "demonstrate", "--blocks", "3", "--seed", str(seed), "--goal", "tower:2@free",
                    *renderer, "--out", str(scene)], check=True, capture_output=True, timeout=600)
    foot, top = json.loads((scene / "scene.json").read_text())["order"][:2]
    goal = yaml.safe_load((scene / "goal.yaml").read_text())
    for part in ("blocks", "positions"):
        goal[part].pop(top)
    goal["name"] += "-partial"
    (tmp_path / "partial.yaml").write_text(yaml.safe_dump(goal, sort_keys=False))
    subprocess.run([*demonet_cmd, "demonstrate", str(tmp_path / "partial.yaml"), *renderer, "--out",
                    str(tmp_path / "partial")], check=True, capture_output=True, timeout=600)
    return scene, tmp_path / "partial" / "initial.png", foot, top, set(goal["blocks"])


def test_plan_from_pictures_of_a_scene_with_a_partial_goal_picture(demonet_cmd, tmp_path):
    """A lifted model, a 3-block scene's start picture, and a goal picture (drawn renderer) of the scene's goal
    without the tower's top block: exact it is refused in one line (the same blocks are needed); at least,
    one move puts the tower's foot where the picture has it, clear; the left-out block stays where it stood."""
    from demonet.lifted import LiftedLearner
    from demonet.modelio import record_stage
    from demonet.plugins import manager

    model = tmp_path / "model"
    LiftedLearner(model).learn(pc.two_block_exact())
    pm = manager()
    record_stage(model, "learner", pm.get("learner", "lifted"))
    record_stage(model, "vision", pm.get("vision", "grid"))  # colours by hue: no learned map needed
    scene, picture, foot, top, _ = scene_without_the_towers_top(demonet_cmd, tmp_path, 2, ("--renderer", "drawn"))

    def plan(*extra):
        return subprocess.run([*demonet_cmd, "plan", str(model), "--initial", str(scene / "initial.png"), "--final",
                               str(picture), "--json", *extra],
                              capture_output=True, text=True, timeout=120)

    exact = plan()
    assert exact.returncode != 0 and "at-least" in exact.stderr and "Traceback" not in exact.stderr
    partial = plan("--goal", "at-least")
    assert partial.returncode == 0, partial.stderr[-1500:]
    doc = json.loads(partial.stdout)
    assert doc["goal"] == "at-least" and len(doc["plan"]) == 1 and doc["plan"][0].startswith(f"{foot}_")
    assert f"{foot}_free" in doc["final_marking"] and not any(p.startswith(f"{top}_") for p in doc["final_marking"])
    assert not any(p.endswith("_empty") for p in doc["final_marking"])  # a spot shown empty is no demand


@pytest.mark.slow  # about 40 s of its own (make test-all); the paper model's imitation above is in the suite
def test_imitate_a_scene_with_a_partial_goal_picture_in_the_simulator(demonet_cmd, tmp_path):
    """A lifted model learned from the simulator's 2-block film; a 3-block scene (the simulator's wide view) whose
    goal picture leaves the tower's top block out. Exact: refused in one line. At least: the simulated arm puts
    the tower's foot where the picture has it (one move), the left-out block stays; the camera's marking holds
    the partial goal and the simulator's truth has each block the picture shows where it shows it."""
    from demonet.pipeline import learn

    subprocess.run([*demonet_cmd, "demonstrate", "2block-exact", "--out", str(tmp_path / "v")], check=True,
                   capture_output=True, timeout=600)
    learn([tmp_path / "v" / "2block-exact.mp4"], tmp_path / "model", learner="lifted", quiet=True)
    scene, picture, foot, top, shown = scene_without_the_towers_top(demonet_cmd, tmp_path, 11)

    def imitate(out, *extra):
        return subprocess.run([*demonet_cmd, "imitate", str(tmp_path / "model"), "--initial",
                               str(scene / "initial.png"), "--final", str(picture), "--out", str(tmp_path / out),
                               *extra], capture_output=True, text=True, timeout=600)

    exact = imitate("exact")
    assert exact.returncode != 0 and "--goal at-least" in exact.stderr and "Traceback" not in exact.stderr
    partial = imitate("out", "--goal", "at-least")
    assert partial.returncode == 0, partial.stderr[-2000:]
    res = json.loads((tmp_path / "out" / "result.json").read_text())
    assert res["goal_mode"] == "at-least" and res["success"] and res["truth_success"], res
    assert len(res["plan"]) == 1 and res["plan"][0].startswith(f"{foot}_") and set(res["truth"]) == shown
    assert all(res["final_marking_seen"].get(p, 0) >= n for p, n in res["final_marking_wanted"].items())
