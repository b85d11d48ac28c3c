"""The cost planner's own tests, written against demonet's public API and demonet.testing."""

from demonet import Budget, PetriNet
from demonet.learner import PaperLearner
from demonet.messages import State
from demonet.plugins import manager


def planner(**options):
    return manager().create("planner", "cost", options)


def test_it_agrees_with_the_paper_when_every_motion_costs_the_same(paper):
    lr = PaperLearner()
    lr.learn(paper.three_block("exact"))
    reply = planner().plan(lr.net, paper.THREE_BLOCK["initial"], paper.THREE_BLOCK["final"], Budget())
    assert reply.plan in paper.THREE_BLOCK["shortest_plans"]


def test_the_quickest_plan_may_be_longer_than_the_shortest():
    net = PetriNet()
    a, b, c, goal = (net.place_for(State(x))[0].id for x in ("A", "B", "C", "G"))
    net.add_transition("slow", {a: 1}, {goal: 1})          # t1: straight there, slowly
    net.add_transition("hop", {a: 1}, {b: 1})              # t2, t3, t4: three quick hops
    net.add_transition("hop", {b: 1}, {c: 1})
    net.add_transition("hop", {c: 1}, {goal: 1})
    costs = {"t1": 10.0, "t2": 1.0, "t3": 1.0, "t4": 1.0}
    assert planner(costs=costs).plan(net, {a: 1}, {goal: 1}, Budget()).plan == ["t2", "t3", "t4"]
    assert manager().create("planner", "bfs").plan(net, {a: 1}, {goal: 1}, Budget()).plan == ["t1"]
