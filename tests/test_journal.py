"""The robot's execution journal (demonet.journal) and the executor's resume: a run that stops mid-plan (the
process killed) goes on from what was written down, sending the step in flight again under its id and
nothing done before; a torn last line is cut off; old runs are compacted away."""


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


class SlipsOnce(Arm):
    """The first step attempt slips: reported failed, nothing moved."""

    def execute_step(self, step):
        if self.calls == 0:
            self.calls += 1
            return StepResult(False, "slipped")
        return super().execute_step(step)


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
    assert list(arm.moved) == [f"r1/{i}/{t}" for i, t in enumerate(plan)]
    assert res.steps_done == 3 and len(res.steps) == 3
    assert arm.calls == 4  # the step in flight was sent again (and acknowledged by its id)


def test_resuming_between_a_step_and_its_replan_plans_again(tmp_path):
    """What is left of the plan no longer leads to the goal from where the journal says the run was: the
    resumed run re-plans first instead of firing a step that is not enabled — and, as the run would have
    without the restart, begins the new plan with another step than the one just refused from there."""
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
    moved = list(arm.moved.values())
    assert sorted(moved) == sorted(plan) and moved[0] != plan[0], moved
    assert list(arm.moved)[0] == f"r2/1/{moved[0]}"  # the refused attempt's key is spent
    live = SlipsOnce()  # the same slip without a restart: the same order
    lj = ExecutionJournal(tmp_path / "live.jsonl")
    lj.write("r3", "request", {"plan": plan, "goal": {}, "initial": {}})
    again = run(net, live, lj, "r3", plan)
    assert again.success and list(live.moved.values()) == moved


def test_a_torn_last_line_is_cut_off_a_bad_line_skipped_and_old_runs_are_compacted(tmp_path):
    path = tmp_path / "executions.jsonl"
    j = ExecutionJournal(path)
    for i in range(2 * KEEP + 5):  # compacted as it goes: at the (2 KEEP + 1)-th answer, to the last KEEP
        j.write(f"id{i}", "request", {"plan": ["t1"], "goal": {}, "initial": {}})
        j.write(f"id{i}", "reply", {"ok": True})
    j.write("open", "request", {"plan": ["t1"], "goal": {}, "initial": {}})
    j.close()
    with open(path, "a") as fh:
        fh.write("not json at all\n")  # a bad line: skipped, the records after it kept
        fh.write('{"id": "open", "k": "entry", "d": {"transition": "t1", "ok": true}}\n')
        fh.write('{"id": "open", "k": "entry", "d": {"transi')  # killed mid-write
    again = ExecutionJournal(path)
    assert again.get("open")["entries"] == [{"transition": "t1", "ok": True}]
    assert again.get("id0") is None and again.get(f"id{2 * KEEP + 4}")["reply"] == {"ok": True}
    assert len(again.runs) == KEEP + 5
    assert path.read_text().endswith('"ok":true}}\n') or path.read_text().endswith('"ok": true}}\n')
    with pytest.raises(ValueError, match="no request"):
        again.write("never-asked", "entry", {})


def test_one_robot_stage_per_journal(tmp_path):
    a, b = ExecutionJournal(tmp_path / "j.jsonl"), ExecutionJournal(tmp_path / "j.jsonl")
    a.write("r", "request", {"plan": [], "goal": {}, "initial": {}})
    with pytest.raises(OSError, match="in use by another robot stage"):
        b.write("s", "request", {"plan": [], "goal": {}, "initial": {}})
    a.close()
    b.write("s", "request", {"plan": [], "goal": {}, "initial": {}})  # the first one gone (a kill frees it too)
    b.close()


class Eyes(Arm):
    """A robot that sees: the marking follows each step carried out (by id, like the bridge)."""

    def __init__(self, net, die_at=None):
        super().__init__(die_at)
        self.net, self.marking = net, dict(net.initial_marking)

    def execute_step(self, step):
        if step.id not in self.moved:
            self.marking = self.net.fire(self.marking, step.transition)
        return super().execute_step(step)

    def observe(self):
        return dict(self.marking)


def test_a_robot_that_sees_resumes_with_the_step_it_had_carried_out_counted_not_sent_again(tmp_path):
    """Killed after the arm carried out step 2 but before it was written down: the resumed run sees the
    step done, writes it down, and goes on with step 3 under a new key (never the spent one)."""
    net = net3()
    plan = plan3(net)
    arm = Eyes(net, die_at=1)
    j = ExecutionJournal(tmp_path / "e.jsonl")
    j.write("r3", "request", {"plan": plan, "goal": {}, "initial": {}})
    with pytest.raises(Killed):
        run(net, arm, j, "r3", plan)
    rec = j.get("r3")
    res = run(net, arm, j, "r3", plan, history={"start": rec["start"], "entries": rec["entries"]})
    assert res.success and res.replans == 0 and res.steps_done == 3
    assert list(arm.moved.values()) == plan and arm.calls == 3  # step 2 was not sent again
    assert [s.get("message") for s in res.steps][1] == "carried out before the restart"
    assert list(arm.moved)[2].startswith("r3/2/")


def test_a_resume_keeps_to_the_replan_budget(tmp_path):
    """Killed after a step that went wrong, with the re-plan budget spent: the resumed run ends as the
    first would have, without planning again."""
    net = net3()
    plan = plan3(net)
    start = {"initial": dict(net.initial_marking), "goal": final3(net)}
    wrong = {"transition": plan[0], "ok": False, "message": "slipped", "marking_seen": dict(net.initial_marking),
             "marking_expected": net.fire(net.initial_marking, plan[0])}
    history = {"start": start, "entries": [wrong, {"replan": plan, "from": dict(net.initial_marking)}, wrong]}
    arm = Arm()
    ex = Executor(arm, net, manager().create("planner", "bfs", {}), step_ids="r4", max_replans=1)
    res = ex.run(plan, history=history)
    assert not res.success and res.replans == 1 and arm.calls == 0
    assert "slipped" in res.problem or "sees" in res.problem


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


def test_the_client_gets_the_robot_stages_error_at_once_and_a_clear_error_when_no_robot_is_up(demonet_bus,
                                                                                            demonet_endpoint,
                                                                                            tmp_path):
    """`demonet.remote.execute`: an error reply (here, a robot whose step raises) is the answer, not a
    reason to wait for another robot stage; with no robot stage at all it gives up at its deadline."""
    from demonet import messages as m
    from demonet.bus import Bus, BusConfig
    from demonet.remote import RobotGone, execute
    from demonet.stage import RobotRunner

    class Broken(Arm):
        def execute_step(self, step):
            raise RuntimeError("the arm's driver crashed")

    net = net3()
    plan = plan3(net)
    with Bus(BusConfig(connect=[demonet_endpoint]), cell=demonet_bus.keys.cell) as client:
        assert client.wait_connected(5)
        with pytest.raises(RobotGone, match="no robot stage"):
            execute(client, m.ExecuteRequest(plan=plan), timeout=1.0)
        runner = RobotRunner(demonet_bus, Broken(), net=net, model_dir=str(tmp_path),
                             planner=None)
        runner.start()
        try:
            with pytest.raises(RuntimeError, match="driver crashed"):
                execute(client, m.ExecuteRequest(plan=plan), timeout=30)
        finally:
            runner.stop()
            runner.join(5)

