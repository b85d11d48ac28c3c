"""The robot's execution journal (demonet.journal) and the executor's resume: a run that stops mid-plan (the
process killed) goes on from what was written down, sending the step in flight again under its id and
nothing done before; a torn last line is cut off; old runs are compacted away."""


import pytest

from demonet import StepResult
from demonet_kit import paper_cases as pc
from demonet.executor import Executor
from demonet import messages as m
from demonet.journal import KEEP, ExecutionJournal, Replan, ReplanFailed, Request, Run, Start, Step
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
                  journal=lambda record: journal.write(rid, record))
    return ex.run(plan, history=history)


@pytest.mark.parametrize("die_at", [0, 1, 2])
def test_a_run_killed_mid_step_goes_on_from_the_journal_and_does_no_step_twice(tmp_path, die_at):
    net = net3()
    plan = plan3(net)
    assert len(plan) == 3
    arm = Arm(die_at=die_at)
    j = ExecutionJournal(tmp_path / "executions.jsonl")
    j.write("r1", Request(plan))
    with pytest.raises(Killed):
        run(net, arm, j, "r1", plan)
    j.close()
    again = ExecutionJournal(tmp_path / "executions.jsonl")  # the restarted process reads it back
    rec = again.get("r1")
    assert rec.start.goal == final3(net)
    assert sum(1 for e in rec.entries if isinstance(e, Step)) == die_at
    res = run(net, arm, again, "r1", plan, history=rec)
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
    start = Start(initial=dict(net.initial_marking), goal=final3(net))
    # a first step that the robot saw fail (nothing changed): the executor had not re-planned yet
    entries = [Step(plan[0], False, "slipped", marking_seen=dict(net.initial_marking),
                    marking_expected=net.fire(net.initial_marking, plan[0]))]
    arm = Arm()
    j = ExecutionJournal(tmp_path / "j.jsonl")
    j.write("r2", Request(plan))
    res = run(net, arm, j, "r2", plan, history=Run(Request(plan), start, entries))
    assert res.success and res.replans == 1
    moved = list(arm.moved.values())
    assert sorted(moved) == sorted(plan) and moved[0] != plan[0], moved
    assert list(arm.moved)[0] == f"r2/1/{moved[0]}"  # the refused attempt's key is spent
    live = SlipsOnce()  # the same slip without a restart: the same order
    lj = ExecutionJournal(tmp_path / "live.jsonl")
    lj.write("r3", Request(plan))
    again = run(net, live, lj, "r3", plan)
    assert again.success and list(live.moved.values()) == moved


def test_a_torn_last_line_is_cut_off_a_bad_line_skipped_and_old_runs_are_compacted(tmp_path):
    path = tmp_path / "executions.jsonl"
    j = ExecutionJournal(path)
    for i in range(2 * KEEP + 5):  # compacted as it goes: at the (2 KEEP + 1)-th answer, to the last KEEP
        j.write(f"id{i}", Request(["t1"]))
        j.write(f"id{i}", m.ExecuteReply(ok=True))
    j.write("open", Request(["t1"]))
    j.close()
    with open(path, "a") as fh:
        fh.write("not json at all\n")  # a bad line: skipped, the records after it kept
        fh.write('{"id": "open", "k": "entry", "d": {"entry": "step", "transition": "t1", "ok": true}}\n')
        fh.write('{"id": "open", "k": "entry", "d": {"entry": "step", "transi')  # killed mid-write
    again = ExecutionJournal(path)
    assert again.get("open").entries == [Step("t1", True)]
    assert again.get("id0") is None and again.get(f"id{2 * KEEP + 4}").reply == m.ExecuteReply(ok=True)
    assert len(again.runs) == KEEP + 5
    assert path.read_text().endswith('"ok": true}}\n')  # the torn line cut off, the one before it whole
    with pytest.raises(ValueError, match="no request"):
        again.write("never-asked", Step("t1", True))
    with pytest.raises(TypeError, match="a journal record is"):
        again.write("open", {"transition": "t1", "ok": True})  # an untyped entry is refused, not written


def test_one_robot_stage_per_journal(tmp_path):
    a, b = ExecutionJournal(tmp_path / "j.jsonl"), ExecutionJournal(tmp_path / "j.jsonl")
    a.write("r", Request([]))
    with pytest.raises(OSError, match="in use by another robot stage"):
        b.write("s", Request([]))
    a.close()
    b.write("s", Request([]))  # the first one gone (a kill frees it too)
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
    j.write("r3", Request(plan))
    with pytest.raises(Killed):
        run(net, arm, j, "r3", plan)
    rec = j.get("r3")
    res = run(net, arm, j, "r3", plan, history=rec)
    assert res.success and res.replans == 0 and res.steps_done == 3
    assert list(arm.moved.values()) == plan and arm.calls == 3  # step 2 was not sent again
    assert [s.message for s in res.steps][1] == "carried out before the restart"
    assert list(arm.moved)[2].startswith("r3/2/")


def test_a_resume_keeps_to_the_replan_budget(tmp_path):
    """Killed after a step that went wrong, with the re-plan budget spent: the resumed run ends as the
    first would have, without planning again."""
    net = net3()
    plan = plan3(net)
    start = Start(initial=dict(net.initial_marking), goal=final3(net))
    wrong = Step(plan[0], False, "slipped", marking_seen=dict(net.initial_marking),
                 marking_expected=net.fire(net.initial_marking, plan[0]))
    history = Run(Request(plan), start, [wrong, Replan(plan, dict(net.initial_marking)), wrong])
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



# journals written before the entries were typed: an entry a plain object, "replan" a plan or an error string
OLD_JOURNAL = """\
{"id":"done","k":"request","d":{"plan":["t1","t2"],"goal":{},"initial":{}}}
{"id":"done","k":"start","d":{"initial":{"p1":1},"goal":{"p3":1}}}
{"id":"done","k":"entry","d":{"transition":"t1","ok":false,"message":"slipped","marking_seen":{"p1":1},\
"marking_expected":{"p2":1}}}
{"id":"done","k":"entry","d":{"replan":["t1","t2"],"from":{"p1":1}}}
{"id":"done","k":"entry","d":{"transition":"t1","ok":true,"message":"done","marking_seen":{"p2":1},\
"marking_expected":{"p2":1}}}
{"id":"done","k":"entry","d":{"transition":"t2","ok":true,"message":"done","marking_seen":{"p3":1},\
"marking_expected":{"p3":1}}}
{"id":"done","k":"reply","d":{"type":"execute_reply","schema":1,"ok":true,"error":"","steps_done":2,\
"final_marking":{"p3":1},"replans":1,"steps":["t1: failed: slipped","re-plan: t1 t2","t1: done: done",\
"t2: done: done"]}}
{"id":"stuck","k":"request","d":{"plan":["t1","t2"],"goal":{},"initial":{}}}
{"id":"stuck","k":"start","d":{"initial":{"p1":1},"goal":{"p3":1}}}
{"id":"stuck","k":"entry","d":{"transition":"t1","ok":false,"message":"slipped","marking_seen":{"p1":1},\
"marking_expected":{"p2":1}}}
{"id":"stuck","k":"entry","d":{"replan":"unreachable: no plan","from":{"p1":1}}}
{"id":"blocked","k":"request","d":{"plan":["t2"],"goal":{"p3":1},"initial":{}}}
{"id":"blocked","k":"start","d":{"initial":{"p1":1},"goal":{"p3":1}}}
{"id":"blocked","k":"entry","d":{"transition":"t2","ok":false,"message":"not enabled in {'p1': 1}: no"}}
{"id":"open","k":"request","d":{"plan":["t1","t2"],"goal":{},"initial":{}}}
{"id":"open","k":"start","d":{"initial":{"p1":1},"goal":{"p3":1}}}
{"id":"open","k":"entry","d":{"transition":"t1","ok":true,"message":"done","marking_seen":{"p2":1},\
"marking_expected":{"p2":1}}}
"""


def line_net():
    """p1 -t1-> p2 -t2-> p3: one block carried along two spots."""
    from demonet.petri import PetriNet, Place

    net = PetriNet()
    for pid in ("p1", "p2", "p3"):
        net.places[pid] = Place(pid, pid.upper())
    net.add_transition("move", {"p1": 1}, {"p2": 1})
    net.add_transition("move", {"p2": 1}, {"p3": 1})
    net.initial_marking = {"p1": 1}
    return net


def test_a_journal_written_before_the_entries_were_typed_still_loads_and_resumes(tmp_path):
    path = tmp_path / "executions.jsonl"
    path.write_text(OLD_JOURNAL)
    j = ExecutionJournal(path)
    done, stuck, blocked, open_ = j.get("done"), j.get("stuck"), j.get("blocked"), j.get("open")
    assert done.request == Request(["t1", "t2"]) and done.start == Start({"p1": 1}, {"p3": 1})
    assert done.entries == [Step("t1", False, "slipped", {"p1": 1}, {"p2": 1}), Replan(["t1", "t2"], {"p1": 1}),
                            Step("t1", True, "done", {"p2": 1}, {"p2": 1}),
                            Step("t2", True, "done", {"p3": 1}, {"p3": 1})]
    assert done.reply == m.ExecuteReply(ok=True, steps_done=2, final_marking={"p3": 1}, replans=1,
                                        steps=["t1: failed: slipped", "re-plan: t1 t2", "t1: done: done",
                                               "t2: done: done"])
    assert stuck.entries[1] == ReplanFailed("unreachable: no plan", {"p1": 1}) and stuck.reply is None
    assert blocked.entries == [Step("t2", False, "not enabled in {'p1': 1}: no")]
    assert blocked.entries[0].marking_seen is None and blocked.entries[0].marking_expected is None
    # what the executor makes of them is what it made of them before: the run that had no plan ends there, and
    # so does the one whose step was not enabled ...
    arm = Arm()
    ex = Executor(arm, line_net(), manager().create("planner", "bfs", {}), step_ids="stuck")
    ended = ex.run(["t1", "t2"], history=stuck)
    assert not ended.success and arm.calls == 0 and ended.replans == 1
    assert ended.problem == "no plan from {'p1': 1}: unreachable: no plan"
    ended = Executor(arm, line_net(), None, step_ids="blocked").run(["t2"], history=blocked)
    assert not ended.success and arm.calls == 0 and ended.problem == "not enabled in {'p1': 1}: no"
    # ... and the run killed after its first step goes on with the second, in the old journal's file
    res = run(line_net(), arm, j, "open", ["t1", "t2"], history=open_)
    assert res.success and list(arm.moved) == ["open/1/t2"] and res.steps_done == 2
    assert res.to_json()["steps"][0] == {"transition": "t1", "ok": True, "message": "done", "marking_seen": {"p2": 1},
                                         "marking_expected": {"p2": 1}}  # result.json's steps as before
    j.close()
    again = ExecutionJournal(path)  # old lines and new ones, read back together
    assert again.get("open").entries[-1] == Step("t2", True, "done", {"p3": 1}, {"p3": 1})
    assert again.get("done") == done


def test_the_robot_stage_answers_an_old_journals_request_from_it(tmp_path, demonet_bus):
    from demonet.stage import RobotRunner

    (tmp_path / "executions.jsonl").write_text(OLD_JOURNAL)
    arm = Arm()
    runner = RobotRunner(demonet_bus, arm, net=line_net(), model_dir=str(tmp_path), token=False,
                         planner=manager().create("planner", "bfs", {}))
    runner.setup()
    rep = runner.execute(m.ExecuteRequest(plan=["t1", "t2"], id="done"))
    assert rep.ok and rep.steps == ["t1: failed: slipped", "re-plan: t1 t2", "t1: done: done", "t2: done: done"]
    assert arm.calls == 0
