"""The core executor's re-planning choices (demonet.executor), on a robot that sees and refuses what a real
table refuses: a block set down on a spot another block holds."""

from __future__ import annotations

from demonet import Budget, StepResult
from demonet.contract.interfaces import PartialGoals
from demonet.executor import Executor
from demonet.journal import Replan, Request, Run, Start, Step
from demonet.petri import PetriNet
from demonet.plugins import manager


def corrected_net(cls: type[PetriNet] = PetriNet) -> PetriNet:
    """The 3-block net after a knock correction (benchmarks/recovery.py, knock@1): the block at L to CL (t1),
    a block at CL to C (t3, the correction), and the block at R onto both (t2). From {L, CL, R} both orders
    are shortest; t1 first puts two blocks in CL."""
    net = cls()
    from demonet.petri import Place

    for pid, loc, rel in [("p1", "L", "none"), ("p4", "C", "none"), ("p5", "R", "none"), ("p6", "CL", "none"),
                          ("p7", "CL", "below"), ("p8", "C", "below"), ("p9", "CL+C", "above")]:
        net.places[pid] = Place(pid, loc, rel)
    net.add_transition("move", {"p1": 1}, {"p6": 1}, moved=("p1", "p6"))  # t1: L -> CL
    net.add_transition("move", {"p6": 1, "p4": 1, "p5": 1}, {"p7": 1, "p8": 1, "p9": 1}, moved=("p5", "p9"))
    net.add_transition("move", {"p6": 1}, {"p4": 1}, moved=("p6", "p4"))  # t3: CL -> C
    net.initial_marking = {"p1": 1, "p6": 1, "p5": 1}
    return net


class Table:
    """Sees the marking; refuses (nothing moves) a step onto a table place that already holds a block."""

    def __init__(self, net: PetriNet):
        self.net, self.marking, self.done = net, dict(net.initial_marking), []

    def execute_step(self, step):
        t = self.net.transitions[step.transition]
        dst = t.moved[1]
        if self.net.places[dst].relation == "none" and self.marking.get(dst, 0) >= 1:
            return StepResult(False, f"{dst} is on the table, but a block is already there")
        self.marking = self.net.fire(self.marking, step.transition)
        self.done.append(step.transition)
        return StepResult(True, "done", observed_marking=dict(self.marking))

    def observe(self):
        return dict(self.marking)


GOAL = {"p7": 1, "p8": 1, "p9": 1}


class FirstOnly:
    """A planner whose chosen plan begins with ``first`` (by default t1: the crowded order, as dfs-tree's
    first shortest was in the knock@1 run); its ``shortest_plans`` hold both orders."""

    def __init__(self, first="t1"):
        self.first = first

    def plan(self, net, initial, final, budget):
        reply = manager().create("planner", "bfs", {}).plan(net, initial, final, budget)
        mine = [p for p in reply.shortest_plans if p[0] == self.first]
        reply.plan = mine[0] if mine else reply.plan
        reply.shortest_plans = mine + [p for p in reply.shortest_plans if p not in mine]
        return reply


def test_a_replan_after_a_refused_step_does_not_begin_with_it_again():
    """The robot refused t1 and nothing changed: the re-plan takes the other shortest order (t3 first), not
    the same refusal until the budget runs out (the knock@1 failure: four refusals of the same step)."""
    net = corrected_net()
    robot = Table(net)
    res = Executor(robot, net, FirstOnly(), max_replans=3, budget=Budget(max_seconds=5)).run(["t1", "t3", "t2"], GOAL)
    assert res.success and robot.done == ["t3", "t1", "t2"], res.to_json()
    assert res.replans == 1 and [s.transition for s in res.steps if isinstance(s, Step)][0] == "t1"


class Knocked(Table):
    """Its first step is not carried out: a hand knocks the block at C into CL instead (the world moved on
    its own; the step reports done and the camera's marking)."""

    def execute_step(self, step):
        if not self.done:
            self.done.append("knocked")
            self.marking = {"p1": 1, "p6": 1, "p5": 1}
            return StepResult(True, "done", observed_marking=dict(self.marking))
        return super().execute_step(step)


def test_a_replan_prefers_the_order_that_never_puts_two_blocks_in_one_place():
    """After the knock both orders are shortest; the executor carries out the one whose markings never hold
    two tokens in a place (t3 first), and the robot refuses nothing."""
    net = corrected_net()
    net.initial_marking = {"p1": 1, "p4": 1, "p5": 1}
    robot = Knocked(net)
    res = Executor(robot, net, FirstOnly(), max_replans=3, budget=Budget(max_seconds=5)).run(["t1", "t2"], GOAL)
    assert res.success and robot.done == ["knocked", "t3", "t1", "t2"], res.to_json()
    assert res.replans == 1 and all(s.ok for s in res.steps if isinstance(s, Step)), res.to_json()


class Roomy(PetriNet):
    """A net of a world with room for any number of blocks on a spot: no marking is crowded."""

    def crowded(self, marking):
        return False


def test_which_marking_is_crowded_is_the_domains_to_say_not_the_loops():
    """The table-spot rule is the net's (:meth:`PetriNet.crowded`: two blocks on a place of relation "none"),
    and the executor asks it: told that nothing is crowded, it takes the planner's own order after the knock
    (t1 first), which this table refuses, and gets there one refusal later."""
    net = corrected_net()
    assert net.crowded({"p6": 2}) and not net.crowded({"p6": 1, "p1": 1}) and not net.crowded({"p7": 2})
    assert net.places["p6"].table_spot and not net.places["p9"].table_spot
    roomy = corrected_net(Roomy)
    roomy.initial_marking = {"p1": 1, "p4": 1, "p5": 1}
    robot = Knocked(roomy)
    res = Executor(robot, roomy, FirstOnly(), max_replans=3, budget=Budget(max_seconds=5)).run(["t1", "t2"], GOAL)
    assert res.success and robot.done == ["knocked", "t3", "t1", "t2"], res.to_json()
    assert [s.transition for s in res.steps if isinstance(s, Step) and not s.ok] == ["t1"], res.to_json()


class Blocked(Table):
    """A wide table (two blocks fit a spot) where the block at L stands in the way of t3's carry: t3 is
    refused, nothing moving, while L holds a block."""

    def execute_step(self, step):
        if step.transition == "t3" and self.marking.get("p1"):
            return StepResult(False, "the block at L is in the way")
        self.marking = self.net.fire(self.marking, step.transition)
        self.done.append(step.transition)
        return StepResult(True, "done", observed_marking=dict(self.marking))


def test_a_step_refused_from_a_marking_is_not_the_first_of_the_next_plan_from_it():
    """t3 refused while the world stays as it was: the next plan begins with the other order (t1), though
    the planner (and the two-blocks-on-a-spot preference) would begin with t3 again — until the budget
    ran out."""
    net = corrected_net()
    robot = Blocked(net)
    res = Executor(robot, net, FirstOnly("t3"), max_replans=3, budget=Budget(max_seconds=5)).run(
        ["t3", "t1", "t2"], GOAL)
    assert res.success and robot.done == ["t1", "t3", "t2"], res.to_json()
    assert res.replans == 1


def test_a_run_resumed_after_a_restart_remembers_the_step_refused_before_it():
    """The robot stage restarted after t3 was refused (its re-plan not yet written down): the resumed run
    takes the refusal back from the journal, so its re-plan begins with t1, not with t3 refused again."""
    net = corrected_net()
    robot = Blocked(net)
    start = dict(net.initial_marking)
    history = Run(Request(["t3", "t1", "t2"]), Start(initial=start, goal=GOAL),
                  [Step("t3", False, "the block at L is in the way", marking_seen=start,
                        marking_expected=net.fire(start, "t3"))])
    res = Executor(robot, net, FirstOnly("t3"), max_replans=3, budget=Budget(max_seconds=5)).run(
        ["t3", "t1", "t2"], GOAL, history=history)
    assert res.success and robot.done == ["t1", "t3", "t2"], res.to_json()
    assert res.replans == 1 and sum(1 for s in res.steps if isinstance(s, Step) and not s.ok) == 1, res.to_json()


def test_a_resumed_run_takes_a_replan_made_on_an_earlier_resume_from_what_it_saw():
    """The journal's re-plan was made on an earlier resume, from a marking other than the one before it
    (its ``from``); a refusal after it was from that marking, and is remembered on the next resume."""
    net = corrected_net()
    robot = Blocked(net)
    seen = dict(net.initial_marking)
    history = Run(Request(["t1", "t2"]), Start(initial={"p1": 1, "p4": 1, "p5": 1}, goal=GOAL),
                  [Replan(["t3", "t1", "t2"], seen),
                   Step("t3", False, "the block at L is in the way", marking_seen=seen,
                        marking_expected=net.fire(seen, "t3"))])
    res = Executor(robot, net, FirstOnly("t3"), max_replans=3, budget=Budget(max_seconds=5)).run(
        ["t1", "t2"], GOAL, history=history)
    assert res.success and robot.done == ["t1", "t3", "t2"], res.to_json()
    assert res.replans == 2 and sum(1 for s in res.steps if isinstance(s, Step) and not s.ok) == 1, res.to_json()


# ------------------------------------------------------------------ a partial goal (--goal at-least)
class Slips(Table):
    """The first time it is asked, its step reports done but the block slips back (the camera sees nothing
    changed); after that it does what it is asked."""

    slipped = False

    def execute_step(self, step):
        if not self.slipped:
            self.slipped = True
            return StepResult(True, "done (it slipped back)", observed_marking=dict(self.marking))
        return super().execute_step(step)


class Asked:
    """bfs, noting the goal mode of every plan asked for (``None``: asked without the keyword); it declares
    partial goals as an implementation would (``provides``, what a guarded stage object carries)."""

    provides = (PartialGoals,)

    def __init__(self):
        self.modes = []

    def plan(self, net, initial, final, budget, goal="exact"):
        self.modes.append(goal)
        return manager().create("planner", "bfs", {}).plan(net, initial, final, budget, goal=goal)


def two_block_net() -> PetriNet:
    from demonet.learner import PaperLearner
    from demonet_kit import paper_cases as pc

    lr = PaperLearner()
    lr.learn(pc.two_block_exact())
    return lr.net


def test_a_replan_keeps_the_partial_goal_and_done_means_it_holds_at_least():
    """Goal: red in the centre (p3), blue free. The first step slips; the re-plan is asked at-least too (an
    exact {p3} is unreachable: blue would have to vanish), and the run succeeds with blue where it stood."""
    net = two_block_net()
    net.initial_marking = {"p1": 1, "p2": 1}
    robot, planner = Slips(net), Asked()
    res = Executor(robot, net, planner, max_replans=2, budget=Budget(max_seconds=5)).run(
        ["t1"], {"p3": 1}, goal_mode="at-least")
    assert res.success and res.final_marking == {"p2": 1, "p3": 1}, res.to_json()
    assert res.replans == 1 and planner.modes == ["at-least"] and robot.done == ["t1"]
    assert res.to_json()["goal_mode"] == "at-least"
    exact = Executor(Table(net), net, Asked()).run(["t1"], {"p3": 1})  # the same end, judged exact: not done
    assert not exact.success and exact.final_marking == {"p2": 1, "p3": 1}


def test_a_partial_goal_with_a_planner_that_plans_exact_goals_only_is_a_failed_replan_not_an_exact_one():
    net = two_block_net()
    net.initial_marking = {"p1": 1, "p2": 1}

    class ExactOnly:
        def plan(self, net, initial, final, budget):
            raise AssertionError("asked without its goal")

    res = Executor(Slips(net), net, ExactOnly(), max_replans=2).run(["t1"], {"p3": 1}, goal_mode="at-least")
    assert not res.success and "plans exact goals only" in res.problem, res.to_json()


def test_a_resumed_run_keeps_the_goal_mode_its_journal_started_with():
    net = two_block_net()
    net.initial_marking = {"p1": 1, "p2": 1}
    start = dict(net.initial_marking)
    history = Run(Request(["t1"], goal={"p3": 1}, goal_mode="at-least"),
                  Start(initial=start, goal={"p3": 1}, mode="at-least"),
                  [Step("t1", True, "done (it slipped back)", marking_seen=start,
                        marking_expected=net.fire(start, "t1"))])
    planner = Asked()
    res = Executor(Table(net), net, planner, max_replans=2).run(["t1"], {"p3": 1}, history=history)
    assert res.success and planner.modes == ["at-least"] and res.goal_mode == "at-least", res.to_json()
    old = Start(initial=start, goal={"p3": 1})  # a journal written before goal modes: exact
    assert old.mode == "exact"


def test_a_halt_ends_the_run_before_the_next_step_and_that_step_is_never_sent():
    net = corrected_net()
    table = Table(net)
    why = []
    ex = Executor(table, net, halt=lambda: why[0] if why else "")
    table_step = table.execute_step

    def step_then_lose(step):  # the lease goes while the first step is in flight
        res = table_step(step)
        why.append("lost the cell's robot lease to session abc")
        return res

    table.execute_step = step_then_lose
    out = ex.run(["t3", "t1", "t2"])
    assert table.done == ["t3"] and not out.success
    assert out.problem == "stopped before t1: lost the cell's robot lease to session abc"
