"""The planners on the paper's cases, their errors, and their agreement on random nets."""

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from demonet import Budget, PetriNet, PlanningError
from demonet import paper_cases as pc
from demonet.learner import PaperLearner
from demonet.petri import BudgetExceeded, Unbounded, Unreachable
from demonet.plugins import manager

PLANNERS = ["dfs-tree", "bfs", "astar"]


def planner(name):
    return manager().create("planner", name)


def net_of(*demos):
    lr = PaperLearner()
    for d in demos:
        lr.learn(d)
    return lr.net


@pytest.mark.parametrize("name", PLANNERS)
def test_two_block_exact_and_subset_plans(name):
    net = net_of(pc.two_block_exact())
    case = pc.TWO_BLOCK
    r = planner(name).plan(net, case["initial"], case["final"], Budget())
    assert r.plan == ["t1", "t2"] and r.shortest_plans == [["t1", "t2"]]
    assert planner(name).plan(net, case["initial"], case["intermediate"], Budget()).plan == ["t1"]
    assert planner(name).plan(net, case["intermediate"], case["final"], Budget()).plan == ["t2"]


@pytest.mark.parametrize("name", PLANNERS)
def test_tap_does_not_change_the_plan(name):
    net = net_of(pc.two_block_exact(), pc.two_block_tap())
    r = planner(name).plan(net, pc.TWO_BLOCK["initial"], pc.TWO_BLOCK["final"], Budget())
    assert r.plan == ["t1", "t2"] and r.shortest_plans == [["t1", "t2"]]


@pytest.mark.parametrize("name", PLANNERS)
@pytest.mark.parametrize("orders", [("exact",), ("exact", "other")])
def test_three_block_both_orders_first_chosen(name, orders):
    net = net_of(*[pc.three_block(o) for o in orders])
    r = planner(name).plan(net, pc.THREE_BLOCK["initial"], pc.THREE_BLOCK["final"], Budget())
    assert r.plan == pc.THREE_BLOCK["plan"]
    assert r.shortest_plans == pc.THREE_BLOCK["shortest_plans"]
    assert r.planner == name and r.states_explored > 0


@pytest.mark.parametrize("name", PLANNERS)
def test_unreachable_goal_is_an_error(name):
    net = net_of(pc.two_block_exact())
    with pytest.raises(Unreachable, match="not reachable"):
        planner(name).plan(net, {"p4": 1, "p5": 1}, {"p1": 1, "p2": 1}, Budget())


@pytest.mark.parametrize("name", PLANNERS)
def test_unknown_place_is_an_error(name):
    net = net_of(pc.two_block_exact())
    with pytest.raises(PlanningError, match="unknown place"):
        planner(name).plan(net, {"p1": 1, "p99": 1}, {"p4": 1}, Budget())


def pump():
    net = PetriNet()
    for p in ("a", "b", "goal"):
        net.place_for(pc.S(p))
    net.add_transition("grow", {"p1": 1}, {"p1": 1, "p2": 1})
    net.add_transition("stop", {"p1": 1}, {"p3": 1})
    return net


@pytest.mark.parametrize("name", PLANNERS)
def test_unbounded_net_is_an_error_never_a_plan(name):
    with pytest.raises((Unbounded, BudgetExceeded)):
        planner(name).plan(pump(), {"p1": 1}, {"p2": 1, "p3": 1}, Budget(max_states=10_000))


@pytest.mark.parametrize("name", ["dfs-tree", "bfs"])
def test_budget_is_reported(name):
    from demonet.netfamilies import family_a

    net, initial, final = family_a(14)
    with pytest.raises(BudgetExceeded, match="budget"):
        planner(name).plan(net, initial, final, Budget(max_states=500))


def test_astar_scales_on_concurrent_moves():
    from demonet.netfamilies import family_a, family_b

    net, initial, final = family_a(100)
    r = planner("astar").plan(net, initial, final, Budget(max_states=100_000))
    assert len(r.plan) == 101 and net.run(initial, r.plan) == final
    net, initial, final = family_b(4, 5)
    r = planner("astar").plan(net, initial, final, Budget(max_states=100_000))
    b = planner("bfs").plan(*family_b(2, 3), Budget())
    assert net.run(initial, r.plan) == final
    assert len(b.plan) == len(planner("astar").plan(*family_b(2, 3), Budget()).plan)


@st.composite
def small_nets(draw):
    n_places = draw(st.integers(2, 5))
    net = PetriNet()
    for i in range(n_places):
        net.place_for(pc.S(f"x{i}"))
    places = list(net.places)
    for _ in range(draw(st.integers(1, 5))):
        ins = draw(st.dictionaries(st.sampled_from(places), st.integers(1, 2), min_size=1, max_size=2))
        outs = draw(st.dictionaries(st.sampled_from(places), st.integers(1, 2), min_size=0, max_size=2))
        net.add_transition("k", ins, outs)
    initial = draw(st.dictionaries(st.sampled_from(places), st.integers(1, 2), min_size=1, max_size=3))
    # a goal that is reachable: fire a random walk
    cur = dict(initial)
    for _ in range(draw(st.integers(0, 4))):
        en = net.enabled(cur)
        if not en:
            break
        cur = net.fire(cur, draw(st.sampled_from(en)))
    return net, initial, cur


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(small_nets())
def test_bfs_and_astar_agree_on_random_small_nets(case):
    net, initial, final = case
    budget = Budget(max_states=20_000, max_seconds=10)
    try:
        b = planner("bfs").plan(net, initial, final, budget)
    except (Unbounded, BudgetExceeded):
        return
    a = planner("astar").plan(net, initial, final, budget)
    assert len(a.plan) == len(b.plan)
    assert net.run(initial, a.plan) == {k: v for k, v in final.items() if v}
    assert all(p in b.shortest_plans for p in a.shortest_plans) or b.shortest_plans_truncated
    try:
        d = planner("dfs-tree").plan(net, initial, final, budget)
    except (Unbounded, BudgetExceeded):  # it builds the whole tree, so it can meet what bfs did not reach
        return
    assert d.plan == b.plan and d.shortest_plans == b.shortest_plans
