"""The planners on the paper's cases, their errors, and their agreement on random nets."""

from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from demonet import Budget, PetriNet, PlanningError
from demonet_kit import paper_cases as pc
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
    from demonet_kit.netfamilies import family_a

    net, initial, final = family_a(14)
    with pytest.raises(BudgetExceeded, match="budget"):
        planner(name).plan(net, initial, final, Budget(max_states=500))


def test_astar_scales_on_concurrent_moves():
    from demonet_kit.netfamilies import family_a, family_b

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


# --------------------------------------------------------------------- grounded scenes: the bit-set A*
SCHEMAS = {k: {"name": k, "kinds": ["carry"], "transitions": []} for k in ("shift", "stack", "unstack", "restack")}


def grounded(start, goal):
    """A grounded scene's task: ``start``/``goal`` are columns (x, [bottom .. top]) of named blocks."""
    from demonet.lifted import ground, scene_from_positions

    def scene(cols):
        return scene_from_positions([(b, x, lvl) for x, col in cols for lvl, b in enumerate(col)])

    g = ground(SCHEMAS, scene(start), scene(goal))
    return g.net, g.initial, g.final


@st.composite
def block_scenes(draw):
    names = [f"b{i}" for i in range(draw(st.integers(2, 4)))]

    def layout():
        order = draw(st.permutations(names))
        cuts = sorted(draw(st.sets(st.integers(1, len(names) - 1), max_size=len(names) - 1)))
        cols = [list(order[a:b]) for a, b in zip([0] + cuts, cuts + [len(names)])]
        xs = draw(st.lists(st.sampled_from([0.0, 2.0, 4.0, 6.0, 8.0]), min_size=len(cols), max_size=len(cols),
                           unique=True))
        return list(zip(xs, cols))

    return layout(), layout()


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(block_scenes())
def test_astar_on_grounded_scenes_plans_as_short_as_bfs(case):
    from demonet.planning import SafeTask, prepare

    net, initial, final = grounded(*case)
    cn, start, goal = prepare(net, initial, final)
    assert SafeTask(cn, start, goal).heuristic is not None  # the bit-set search with its heuristic serves it
    budget = Budget(max_states=200_000, max_seconds=60)
    try:
        b = planner("bfs").plan(net, initial, final, budget)
    except Unreachable:  # the scene's spots are too few (a tower moved to the only other spot)
        with pytest.raises(Unreachable):
            planner("astar").plan(net, initial, final, budget)
        return
    a = planner("astar").plan(net, initial, final, budget)
    assert len(a.plan) == len(b.plan)
    assert net.run(initial, a.plan) == final
    assert all(p in b.shortest_plans for p in a.shortest_plans) or b.shortest_plans_truncated
    # a partial goal: only the top block's place; every planner as short as bfs
    top = next(p for p in sorted(final) if "_on_" in p or "_at_" in p)
    partial = {top: 1}
    b = planner("bfs").plan(net, initial, partial, budget, goal="at-least")
    a = planner("astar").plan(net, initial, partial, budget, goal="at-least")
    assert len(a.plan) == len(b.plan) and net.run(initial, a.plan).get(top) == 1


def test_a_tower_of_ten_plans_shortest_with_few_markings():
    names = [f"b{i}" for i in range(10)]
    net, initial, final = grounded([(2.0 * i, [b]) for i, b in enumerate(names)], [(0.0, names[::-1])])
    r = planner("astar").plan(net, initial, final, Budget(max_states=5_000))
    # every spot is taken and b0 stands where b9 goes, but belongs on top: it leaves s1 onto a block (no spot
    # is empty), that block must move later, so b0 leaves it again, and ends on b1: 3 moves; the others 1 each
    assert len(r.plan) == 12 and net.run(initial, r.plan) == final
    assert r.states_explored < 1_000  # of the millions of markings of ten blocks


# --------------------------------------------------------------------------- goals: exact or at-least
GOAL_PLANNERS = PLANNERS + ["cost"]


def test_a_goal_is_exact_unless_at_least_is_asked():
    net = net_of(pc.two_block_exact())
    start = pc.TWO_BLOCK["initial"]
    partial = {p: c for p, c in list(pc.TWO_BLOCK["final"].items())[:1]}  # one of the goal's two places
    for name in GOAL_PLANNERS:
        try:
            impl = planner(name)
        except Exception:  # the cost example is installed with `make test`; elsewhere it may not be
            continue
        with pytest.raises(Unreachable, match="exact"):
            impl.plan(net, start, partial, Budget())  # the other block's place must be empty: it is not
        r = impl.plan(net, start, partial, Budget(), goal="at-least")
        reached = net.run(start, r.plan)
        assert all(reached.get(p, 0) >= c for p, c in partial.items()), name
        assert len(r.plan) == len(planner("bfs").plan(net, start, partial, Budget(), goal="at-least").plan)
        with pytest.raises(PlanningError, match="unknown goal"):
            impl.plan(net, start, partial, Budget(), goal="most")


@pytest.mark.parametrize("name", PLANNERS)
def test_at_least_goal_already_met_is_the_empty_plan(name):
    net = net_of(pc.two_block_exact())
    start = pc.TWO_BLOCK["initial"]
    one = dict(list(start.items())[:1])
    assert planner(name).plan(net, start, one, Budget(), goal="at-least").plan == []


def test_a_partial_goal_picture_of_a_grounded_scene_names_only_the_blocks_it_shows():
    """A scene's goal picture that shows only green on red (blue left out, the spots it shows empty free):
    its marking is green's place and green's clear top; one move (green onto red), blue where it stood.
    Exact, a picture that leaves a block out is refused; a partial one may not bring in a block."""
    from demonet.lifted import GroundingError, ground, scene_from_positions
    from demonet.planning import plan_goal

    def scene(cols):
        return scene_from_positions([(b, x, lvl) for x, col in cols for lvl, b in enumerate(col)])

    start = scene([(0.0, ["red"]), (2.0, ["blue"]), (4.0, ["green"])])
    shows = scene([(0.0, ["red", "green"])])
    g = ground(SCHEMAS, start, shows, partial=True)
    assert g.final == {"red_at_s1": 1, "green_on_red": 1, "green_free": 1}
    for name in ("astar", "bfs"):
        r = plan_goal(planner(name), g.net, g.initial, g.final, Budget(), "at-least", name)
        end = g.net.run(g.initial, r.plan)
        assert len(r.plan) == 1 and end["green_on_red"] == 1 and end["blue_at_s2"] == 1, (name, r.plan)
    with pytest.raises(GroundingError, match="same blocks"):
        ground(SCHEMAS, start, shows)
    with pytest.raises(GroundingError, match="not bring new ones"):
        ground(SCHEMAS, scene([(0.0, ["red"])]), shows, partial=True)


def template_planner(tmp_path):
    """The planner `demonet new-plugin planner` writes, imported from the folder it writes (not installed), and
    made by a plugin manager from its hook, as an installed one is (with the capabilities it declares)."""
    import importlib.util
    import sys

    from demonet.tools.scaffold import new_plugin

    root = new_plugin("planner", "tplgoal", tmp_path)
    spec = importlib.util.spec_from_file_location("demonet_tplgoal", root / "demonet_tplgoal" / "__init__.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["demonet_tplgoal"] = mod
    spec.loader.exec_module(mod)
    from demonet.runtime.plugins import PluginManager

    return PluginManager(load_entrypoints=False, extra=[("tplgoal", mod)]).create("planner", "tplgoal")


def test_a_partial_goal_leaves_a_free_places_token_where_it_is(tmp_path):
    """Red to the centre (p3), nothing said of blue (p2): one move, and blue's token stays in p2 — for every
    installed planner, the new-plugin template's too, asked as the core asks them (plan_goal)."""
    from demonet.planning import plan_goal

    net = net_of(pc.two_block_exact())
    start = pc.TWO_BLOCK["initial"]
    impls = {name: planner(name) for name in GOAL_PLANNERS if name in manager().names("planner")}
    impls["template"] = template_planner(tmp_path)
    for name, impl in impls.items():
        r = plan_goal(impl, net, start, {"p3": 1}, Budget(), "at-least", name)
        assert r.plan == ["t1"] and r.goal == "at-least", name
        assert net.run(start, r.plan) == {"p2": 1, "p3": 1}, name
        with pytest.raises(Unreachable, match="exact"):
            plan_goal(impl, net, start, {"p3": 1}, Budget(), "exact", name)


def test_the_planner_example_of_plugins_md_plans_partial_goals():
    import re

    doc = (Path(__file__).resolve().parents[1] / "docs" / "plugins.md").read_text()
    block = next(b for b in re.findall(r"```python\n(.*?)```", doc, re.S) if "class Bfs1" in b)
    ns: dict = {}
    exec(block, ns)  # noqa: S102 - the docs' own example
    bfs1, net, start = ns["Bfs1"]({}), net_of(pc.two_block_exact()), pc.TWO_BLOCK["initial"]
    assert bfs1.plan(net, start, pc.TWO_BLOCK["final"], Budget()).plan == ["t1", "t2"]
    assert bfs1.plan(net, start, {"p3": 1}, Budget(), goal="at-least").plan == ["t1"]
    assert bfs1.plan(net, start, {"p2": 1}, Budget(), goal="at-least").plan == []
    with pytest.raises(Unreachable, match="exact"):
        bfs1.plan(net, start, {"p3": 1}, Budget())
    from demonet.contract.interfaces import PartialGoals

    assert ns["demonet_planner_implementations"]()[0].provides == (PartialGoals,)  # it says so, as it must


def test_a_planner_that_declares_no_partial_goals_serves_exact_goals_and_is_refused_a_partial_one():
    from demonet.planning import plan_goal

    class Old:  # written before goals: plan(net, initial, final, budget), no PartialGoals declared
        def plan(self, net, initial, final, budget):
            return planner("bfs").plan(net, initial, final, budget)

    net = net_of(pc.two_block_exact())
    case = pc.TWO_BLOCK
    assert plan_goal(Old(), net, case["initial"], case["final"], Budget()).plan == ["t1", "t2"]
    with pytest.raises(PlanningError, match="exact goals only"):
        plan_goal(Old(), net, case["initial"], {"p3": 1}, Budget(), "at-least", "old")


# --------------------------------------------------------------------------------- PDDL
def test_the_pddl_of_a_grounded_task_is_solved_by_pyperplan_to_the_same_length(tmp_path):
    pytest.importorskip("pyperplan")
    import subprocess
    import sys

    from demonet.pddl import read_plan, write_pddl

    net, initial, final = grounded([(0.0, ["red", "green"]), (2.0, ["blue"])], [(4.0, ["green", "blue", "red"])])
    domain, problem = write_pddl(net, initial, final, tmp_path)
    assert ":negative-preconditions" not in domain.read_text()  # every place is in a token group
    ours = planner("astar").plan(net, initial, final, Budget())
    run = subprocess.run([sys.executable, "-m", "pyperplan", "-s", "astar", "-H", "hmax", str(domain), str(problem)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-500:]
    names = dict(line.split("\t") for line in (tmp_path / "actions.tsv").read_text().splitlines())
    theirs = read_plan(Path(str(problem) + ".soln").read_text(), names)
    assert len(theirs) == len(ours.plan) == len(planner("bfs").plan(net, initial, final, Budget()).plan)
    assert net.run(initial, theirs) == final  # their plan is a firing sequence of our net


def test_pddl_refuses_a_net_with_more_than_a_token_a_place(tmp_path):
    from demonet.pddl import write_pddl

    net = net_of(pc.three_block("exact"))
    with pytest.raises(PlanningError, match="PDDL"):
        write_pddl(net, {"p1": 2}, pc.THREE_BLOCK["final"], tmp_path)


def test_plan_command_takes_a_partial_goal_and_says_a_goal_is_exact(tmp_path, demonet_cmd):
    import json
    import subprocess

    lr = PaperLearner(tmp_path / "model")
    lr.learn(pc.three_block("exact"))
    start = ",".join(f"{p}={c}" for p, c in pc.THREE_BLOCK["initial"].items())
    place, count = next(iter(pc.THREE_BLOCK["final"].items()))

    def plan(*extra):
        return subprocess.run([*demonet_cmd, "plan", str(tmp_path / "model"), "--initial-marking", start,
                               "--final-marking", f"{place}={count}", "--planner", "astar", *extra],
                              capture_output=True, text=True, timeout=120)

    exact = plan()
    assert exact.returncode != 0 and "exact" in exact.stderr and "Traceback" not in exact.stderr
    partial = plan("--goal", "at-least", "--json")
    assert partial.returncode == 0, partial.stderr
    doc = json.loads(partial.stdout)
    assert lr.net.run(pc.THREE_BLOCK["initial"], doc["plan"]).get(place, 0) >= count
    want = planner("bfs").plan(lr.net, pc.THREE_BLOCK["initial"], {place: count}, Budget(), goal="at-least")
    assert len(doc["plan"]) == len(want.plan)
