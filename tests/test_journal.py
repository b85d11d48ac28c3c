"""The robot's execution journal (demonet.journal) and the executor's resume: a run that stops mid-plan (the
process killed) goes on from what was written down, sending the step in flight again under its id and
nothing done before; a torn last line is cut off; old runs are compacted away."""

import json

import pytest

from demonet import StepResult
from demonet import paper_cases as pc
from demonet.executor import Executor
from demonet.journal import KEEP, ExecutionJournal
from demonet.learner import PaperLearner
from demonet.plugins import manager


class Killed(BaseException):
    """The process dying mid-step (not an Exception: nothing in the executor catches it)."""


class Arm:
    """A blind robot that remembers every step attempt it carried out by id, like the hardware bridge;
    ``die_at``: the attempt (0-based, over its whole life) during which the process dies after the arm moved."""

    def __init__(self, die_at=None):
        self.moved: dict[str, str] = {}
        self.die_at = die_at
        self.calls = 0

    def execute_step(self, step):
        self.calls += 1
        if step.id not in self.moved:  # an attempt already carried out is acknowledged again, not done twice
            self.moved[step.id] = step.transition
        if self.die_at is not None and self.calls - 1 == self.die_at:
            self.die_at = None
            raise Killed
        return StepResult(True, "done")


def net3():
    lr = PaperLearner()
    lr.learn(pc.three_block())
    return lr.net


def plan3(net):
    return manager().create("planner", "bfs", {}).plan(net, net.initial_marking, final3(net), budget()).plan


def final3(net):
    m = dict(net.initial_marking)
    for t in sorted(net.transitions, key=lambda t: int(t[1:])):
        m = net.fire(m, t)
    return m


def budget():
    from demonet import Budget

    return Budget(max_seconds=5)


def run(net, arm, journal, rid, plan, history=None):
    ex = Executor(arm, net, manager().create("planner", "bfs", {}), step_ids=rid,
                  journal=lambda kind, d: journal.write(rid, kind, d))
    return ex.run(plan, history=history)


@pytest.mark.parametrize("die_at", [0, 1, 2])
def test_a_run_killed_mid_step_goes_on_from_the_journal_and_does_no_step_twice(tmp_path, die_at):
    net = net3()
    plan = plan3(net)
    assert len(plan) == 3
    arm = Arm(die_at=die_at)
    j = ExecutionJournal(tmp_path / "executions.jsonl")
    j.write("r1", "request", {"plan": plan, "goal": {}, "initial": {}})
    with pytest.raises(Killed):
        run(net, arm, j, "r1", plan)
    j.close()
    again = ExecutionJournal(tmp_path / "executions.jsonl")  # the restarted process reads it back
    rec = again.get("r1")
    assert rec["start"]["goal"] == final3(net)
    assert sum(1 for e in rec["entries"] if "transition" in e) == die_at
    res = run(net, arm, again, "r1", plan, history={"start": rec["start"], "entries": rec["entries"]})
    assert res.success and res.final_marking == final3(net)
    assert list(arm.moved.values()) == plan  # every step carried out once, in order
    assert list(arm.moved) == [f"r1/{i}" for i in range(3)]
    assert res.steps_done == 3 and len(res.steps) == 3
    assert arm.calls == 4  # the step in flight was sent again (and acknowledged by its id)


def test_resuming_between_a_step_and_its_replan_plans_again(tmp_path):
    """What is left of the plan no longer leads to the goal from where the journal says the run was: the
    resumed run re-plans first instead of firing a step that is not enabled."""
    net = net3()
    plan = plan3(net)
    start = {"initial": dict(net.initial_marking), "goal": final3(net)}
    # a first step that the robot saw fail (nothing changed): the executor had not re-planned yet
    entries = [{"transition": plan[0], "ok": False, "message": "slipped", "marking_seen": dict(net.initial_marking),
                "marking_expected": net.fire(net.initial_marking, plan[0])}]
    arm = Arm()
    j = ExecutionJournal(tmp_path / "j.jsonl")
    j.write("r2", "request", {"plan": plan, "goal": {}, "initial": {}})
    res = run(net, arm, j, "r2", plan, history={"start": start, "entries": entries})
    assert res.success and res.replans == 1
    assert list(arm.moved.values()) == plan and list(arm.moved)[0] == "r2/1"


def test_a_torn_last_line_is_cut_off_and_old_runs_are_compacted(tmp_path):
    path = tmp_path / "executions.jsonl"
    j = ExecutionJournal(path)
    for i in range(2 * KEEP + 5):
        j.write(f"id{i}", "request", {"plan": ["t1"], "goal": {}, "initial": {}})
        j.write(f"id{i}", "reply", {"ok": True})
    j.write("open", "request", {"plan": ["t1"], "goal": {}, "initial": {}})
    j.close()
    with open(path, "a") as fh:
        fh.write('{"id": "open", "k": "entry", "d": {"transi')  # killed mid-write
    again = ExecutionJournal(path)
    assert again.get("open") is not None and again.get("open")["entries"] == []
    assert again.get("id0") is None and again.get(f"id{2 * KEEP + 4}")["reply"] == {"ok": True}
    assert len(again.runs) == KEEP + 1
    lines = path.read_text().splitlines()
    assert all(json.loads(line) for line in lines) and len(lines) == 2 * KEEP + 1


def test_the_robot_stage_answers_a_finished_request_again_and_refuses_an_id_used_for_another_plan(tmp_path,
                                                                                                 demonet_bus):
    from demonet import messages as m
    from demonet.stage import RobotRunner

    net = net3()
    plan = plan3(net)
    arm = Arm()
    bus = demonet_bus
    if True:
        runner = RobotRunner(bus, arm, net=net, model_dir=str(tmp_path), planner=manager().create("planner", "bfs", {}),
                             token=False)
        runner.setup()
        first = runner.execute(m.ExecuteRequest(plan=plan, id="job-1"))
        assert first.ok and first.steps_done == 3 and arm.calls == 3
        again = runner.execute(m.ExecuteRequest(plan=plan, id="job-1"))  # a lost reply: asked again
        assert again == first and arm.calls == 3  # answered from the journal, nothing moved
        other = runner.execute(m.ExecuteRequest(plan=plan[:1], id="job-1"))
        assert not other.ok and "another plan" in other.error and arm.calls == 3
        long = runner.execute(m.ExecuteRequest(plan=plan, id="x" * 1000))
        assert not long.ok and "at most" in long.error
    assert (tmp_path / "executions.jsonl").is_file()
