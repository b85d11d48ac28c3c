"""The `lifted` learner and grounding (issue #17): the schemas a paper net shows, nets grounded for scenes
the demonstrations never showed (new layouts, more blocks), their markings, and plans on them with the
existing planners; scenes laid out and pictured by the OpenCV renderer (not the simulator) and grounded
through the vision by `demonet plan`."""

import json
import random
import subprocess

import pytest

from demonet_kit import paper_cases
from demonet.interfaces import Block, Budget
from demonet_kit.layouts import LayoutError, parse_goal, scene
from demonet.learner import PaperLearner
from demonet.lifted import (GroundingError, LiftedLearner, SceneBlock, ground, read_lifted, scene_from_positions,
                            schemas_of)
from demonet.plugins import manager


def learned(*demos) -> LiftedLearner:
    lr = LiftedLearner()
    for d in demos:
        lr.learn(d)
    return lr


def table(**xs: float) -> dict[str, SceneBlock]:
    return {b: SceneBlock(b, x, 0, "") for b, x in xs.items()}


def tower(x: float, *names: str, **rest: float) -> dict[str, SceneBlock]:
    out = {n: SceneBlock(n, x, i, names[i - 1] if i else "") for i, n in enumerate(names)}
    out.update(table(**rest))
    return out


def planner(name: str):
    return manager().create("planner", name, {})


def test_the_schemas_of_the_papers_demonstrations():
    two = learned(paper_cases.two_block_exact())
    assert list(two.schemas) == ["shift", "stack"]  # red L -> C, then blue onto red
    three = learned(paper_cases.three_block())
    # red off green to CR, blue to CL, green across both: a bridge, from the table onto two side by side
    assert list(three.schemas) == ["shift", "unstack", "bridge"]
    assert all(s["kinds"] and s["transitions"] for s in three.schemas.values())
    tap = learned(paper_cases.two_block_tap())
    assert list(tap.schemas) == ["shift", "stack"]  # the tap is no move
    # the paper's net is the paper learner's, unchanged
    paper = PaperLearner()
    paper.learn(paper_cases.two_block_exact())
    assert paper.net.same_structure(two.net)


def test_a_model_folder_keeps_the_schemas_beside_the_net(tmp_path):
    lr = LiftedLearner(tmp_path)
    lr.learn(paper_cases.two_block_exact())
    doc = read_lifted(tmp_path)
    assert [s["name"] for s in doc["schemas"]] == ["shift", "stack"]
    assert (tmp_path / "model.json").is_file()
    again = LiftedLearner(tmp_path)  # a restarted learner has what it learned
    assert list(again.schemas) == ["shift", "stack"] and again.net.same_structure(lr.net)


def test_grounding_a_two_block_scene_anywhere_on_the_table():
    g = ground(learned(paper_cases.two_block_exact()).schemas, table(red=-2.2, blue=1.3), tower(3.7, "red", "blue"))
    assert set(g.spots.values()) == {-2.2, 1.3, 3.7}
    assert g.initial == {"red_at_s1": 1, "blue_at_s2": 1, "red_free": 1, "blue_free": 1, "s3_empty": 1}
    assert g.final == {"red_at_s3": 1, "blue_on_red": 1, "blue_free": 1, "s1_empty": 1, "s2_empty": 1}
    for name in ("bfs", "astar", "dfs-tree"):
        reply = planner(name).plan(g.net, g.initial, g.final, Budget(max_seconds=10))
        assert reply.plan == ["red_s1_to_s3", "blue_s2_onto_red"], name
    # a schema never demonstrated gives no transition: nothing is ever taken off a block here
    assert not any("_off_" in t for t in g.net.transitions)


def test_a_block_half_a_block_from_its_goal_spot_is_moved_onto_it_and_spots_that_overlap_hold_one_block():
    """Grounded precisely (the robot's camera after a fault), a dropped block that came down 0.5 block beside
    where the goal wants it is not there (the truth allows a quarter): its own spot, which overlaps the goal's. It is moved onto the goal spot, and nothing is set down
    at a spot another block overlaps."""
    schemas = learned(paper_cases.two_block_exact()).schemas
    g = ground(schemas, table(red=0.5, blue=2.0), tower(0.0, "red", "blue"), precise=True)
    assert sorted(g.spots.values()) == [0.0, 0.5, 2.0]  # within 0.2 a spot (precise), not within 0.85
    reply = planner("astar").plan(g.net, g.initial, g.final, Budget(max_seconds=10))
    at = {x: s for s, x in g.spots.items()}
    assert reply.plan == [f"red_{at[0.5]}_to_{at[0.0]}", "blue_s3_onto_red"], reply.plan
    # red at 0.5 overlaps 0.0: blue cannot be put at 0.0 while red is there (the spot's emptiness read)
    move = g.net.transitions[f"blue_s3_to_{at[0.0]}"]
    assert move.inputs.get(f"{at[0.5]}_empty") == 1 == move.outputs.get(f"{at[0.5]}_empty")  # read, not taken
    assert move.id not in g.net.enabled(g.initial)
    # a reading within 0.2 of a spot is at it (the camera's noise), farther is not
    assert g.marking_of_scene(table(red=0.15, blue=2.1))["red_at_s1"] == 1
    with pytest.raises(GroundingError, match="at no spot of this scene"):
        g.marking_of_scene(table(red=1.2, blue=2.0))
    # pictures through a wide lens (not precise): positions within 0.85 are one spot, as the start's
    loose = ground(schemas, table(red=0.5, blue=2.0), tower(0.0, "red", "blue"))
    assert sorted(loose.spots.values()) == [0.5, 2.0] and loose.marking_of_scene(table(red=0.1, blue=2.0))


def test_the_papers_net_refuses_the_same_scene():
    """The contrast: the paper's places are absolute, so a layout never shown has no marking."""
    from demonet.pipeline import marking_of

    class Vis:
        def blocks_in_image(self, image):
            from demonet import messages as m
            return [Block("red", (0, 0), (0, 0), (-2.2, 0.5), m.State("L-2.2")),
                    Block("blue", (0, 0), (0, 0), (1.3, 0.5), m.State("R+1.3"))]

    net = learned(paper_cases.two_block_exact()).net
    with pytest.raises(ValueError, match="never showed it"):
        marking_of(net, Vis(), "start.png", "initial")


def tower_of_three():
    """tower-of-three: red L onto green at C, then yellow R onto red — stacks, nothing else."""
    S = paper_cases.S
    return paper_cases._demo("tower", {"red": S("L"), "green": S("C"), "yellow": S("R")},
                             [("red", "k1", {"red": S("C", "below"), "green": S("C", "above")}),
                              ("yellow", "k2", {"yellow": S("C", "below"), "red": S("C", "both")})])


@pytest.mark.parametrize("k", [4, 5, 6])
def test_towers_taller_than_shown_from_a_random_layout_plan_shortest(k):
    """From the tower of three alone (it shows stacking and nothing else): a tower of k from a random
    layout, one move a block moved, the plan found by astar (bfs too, for the smaller)."""
    lr = learned(tower_of_three())
    assert list(lr.schemas) == ["stack"] and lr.schemas["stack"]["kinds"] == ["k1", "k2"]
    rng = random.Random(k)
    names = ["red", "green", "blue", "yellow", "magenta", "cyan"][:k]
    rng.shuffle(names)
    start = table(**{n: -4.0 + 1.6 * i + rng.uniform(-0.2, 0.2) for i, n in enumerate(names)})
    base = names[rng.randrange(k)]
    order = [base] + [n for n in names if n != base]
    g = ground(lr.schemas, start, tower(start[base].x, *order))
    assert all("_onto_" in t for t in g.net.transitions)  # only stacks
    for name in ("astar", "bfs") if k < 6 else ("astar",):
        reply = planner(name).plan(g.net, g.initial, g.final, Budget(max_seconds=60))
        assert len(reply.plan) == k - 1, name
        assert [t.split("_")[0] for t in reply.plan] == order[1:], name
        assert g.net.run(g.initial, reply.plan) == g.final


def test_two_stacks_of_three_from_the_two_stacks_demonstration():
    S = paper_cases.S
    demo = paper_cases._demo("4block-two-stacks", {"red": S("LL"), "yellow": S("LC"), "blue": S("RC"),
                                                   "green": S("RR")},
                             [("yellow", "k1", {"yellow": S("LL", "below"), "red": S("LL", "above")}),
                              ("green", "k2", {"green": S("RC", "below"), "blue": S("RC", "above")})])
    lr = learned(demo)
    assert list(lr.schemas) == ["stack"]
    names = ["red", "green", "blue", "yellow", "magenta", "cyan"]
    start = table(**{n: -4.0 + 1.6 * i for i, n in enumerate(names)})
    goal = tower(-4.0, "red", "green", "blue") | tower(0.8, "yellow", "magenta", "cyan")
    g = ground(lr.schemas, start, goal)
    reply = planner("astar").plan(g.net, g.initial, g.final, Budget(max_seconds=30))
    assert len(reply.plan) == 4 and g.net.run(g.initial, reply.plan) == g.final


def bridge(x: float, top: str, left: str, right: str, **rest: float) -> dict[str, SceneBlock]:
    out = {left: SceneBlock(left, x - 0.6, 0, ""), right: SceneBlock(right, x + 0.6, 0, ""),
           top: SceneBlock(top, x, 1, "+".join(sorted((left, right))))}
    out.update(table(**rest))
    return out


def test_a_bridge_is_read_grounded_and_planned_anywhere_and_after_a_swap():
    """The 3-block task's last move sets a block across two: the scene reads it from positions (a block
    nearer the midpoint of two columns' tops than either), the grounding has its place and the moves onto
    it for any two blocks on the table side by side, and a plan builds it where the paper never did, and
    from a start with two blocks exchanged (what a swap leaves)."""
    lr = learned(paper_cases.three_block())
    seen = scene_from_positions([("blue", -0.62, 0.5), ("red", 0.58, 0.5), ("green", 0.05, 1.3)])
    assert seen["green"].on == "blue+red" and seen["green"].supports == ["blue", "red"] and seen["green"].level == 1
    # nearer one top than the midpoint: on that one, not across
    assert scene_from_positions([("blue", -0.6, 0.5), ("red", 0.6, 0.5), ("green", -0.4, 1.3)])["green"].on == "blue"
    # a block leaning off its support, another block of that level a little more than a width away: no bridge
    assert scene_from_positions([("blue", -0.6, 0.5), ("red", 0.53, 0.5), ("green", -0.3, 1.3)])["green"].on == "blue"
    # the paper's layout (red on green at R, blue at L) and a layout it never showed, bridge elsewhere
    for start, goal, across, moves in [
            (tower(3.0, "green", "red", blue=-3.0), bridge(0.0, "green", "blue", "red"), "green_on_blue_red", 3),
            (table(red=-3.5, green=-1.5, blue=3.5), bridge(1.0, "red", "blue", "green"), "red_on_blue_green", 3)]:
        g = ground(lr.schemas, start, goal)
        assert g.final[across] == 1 and across not in g.initial
        reply = planner("astar").plan(g.net, g.initial, g.final, Budget(max_seconds=30))
        assert len(reply.plan) == moves and g.net.run(g.initial, reply.plan) == g.final
        assert "_across_" in reply.plan[-1]
    # bridge moves only onto the goal's supports at their goal spots (none leads anywhere else)
    assert sum("_across_" in t for t in g.net.transitions) == len(g.spots) - 2
    six = ground(lr.schemas, table(red=-4.0, green=-2.4, blue=-0.8, yellow=0.8, magenta=2.4, cyan=4.0),
                 tower(0.8, "yellow", "red", "green", "blue", "magenta", "cyan"))
    assert not any("_across_" in t for t in six.net.transitions)
    assert not any("+" in p.support for p in six.net.places.values())
    # blue and green exchanged before the first move: green at L, blue under red at R
    g = ground(lr.schemas, tower(3.0, "green", "red", blue=-3.0), bridge(0.0, "green", "blue", "red"))
    swapped = g.marking_of_scene(tower(3.0, "blue", "red", green=-3.0))
    assert swapped != g.initial
    reply = planner("astar").plan(g.net, swapped, g.final, Budget(max_seconds=30))
    assert [t.split("_")[0] for t in reply.plan] == ["red", "blue", "green"]
    # a model that never set a block across two cannot read a picture of one
    two = ground(learned(paper_cases.two_block_exact()).schemas, table(red=-0.6, blue=0.6, green=3.0),
                 table(red=-0.6, blue=0.6, green=3.0))
    with pytest.raises(GroundingError, match="no demonstration set a block across two"):
        two.marking_of_scene(scene_from_positions([("red", -0.6, 0.5), ("blue", 0.6, 0.5), ("green", 0.0, 1.5)]))


def test_markings_of_a_picture_and_what_is_in_no_place():
    g = ground(learned(paper_cases.two_block_exact()).schemas, table(red=-2.0, blue=2.0), tower(-2.0, "red", "blue"))
    # a leaning tower seen from above: heights shortened, x drifting; still blue on red
    seen = scene_from_positions([("red", -2.05, 0.5), ("blue", -1.8, 1.2)])
    assert g.marking_of_scene(seen) == g.final
    with pytest.raises(GroundingError, match="at no spot of this scene"):
        g.marking_of_scene(table(red=-2.0, blue=0.1))
    with pytest.raises(GroundingError, match="the scene has"):
        g.marking_of_scene(table(red=-2.0, green=2.0))
    with pytest.raises(GroundingError, match="same blocks"):
        ground(learned(paper_cases.two_block_exact()).schemas, table(red=0.0), table(blue=0.0))
    with pytest.raises(GroundingError, match="no move it can generalize"):
        ground({}, table(red=0.0), table(red=2.0))


def test_scene_layouts_are_seeded_and_their_goals_are_what_they_say():
    a, b = scene(6, 3, "tower:6"), scene(6, 3, "tower:6")
    assert a == b and scene(6, 4, "tower:6")["start"] != a["start"]
    xs = sorted(x for x, _ in a["start"].values())
    assert all(q - p >= 1.6 for p, q in zip(xs, xs[1:]))
    assert sorted(lv for _, lv in a["goal"].values()) == list(range(6))
    two = scene(6, 1, "stacks:3,3")
    assert sorted(lv for _, lv in two["goal"].values()) == [0, 0, 1, 1, 2, 2]
    free = scene(2, 5, "tower:2@free")
    base = [x for x, lv in free["goal"].values() if lv == 0][0]
    assert all(abs(base - x) >= 1.6 for x, _ in free["start"].values())
    row = scene(4, 2, "row")
    assert all(lv == 0 for _, lv in row["goal"].values())
    for seed in range(10):  # a bridge: the first block across the next two, away from every start
        br = scene(3, seed, "bridge")
        top, left, right = br["order"][:3]
        (xl, ll), (xr, lr_), (xt, lt) = br["goal"][left], br["goal"][right], br["goal"][top]
        assert (ll, lr_, lt) == (0, 0, 1) and xr - xl == pytest.approx(1.2) and xt == pytest.approx((xl + xr) / 2)
        assert all(abs(x - s) >= 1.2 for x, _ in br["start"].values() for s in (xl, xr))
        g = ground(learned(paper_cases.three_block()).schemas, scene_from_positions(
            [(b, x, lv + 0.5) for b, (x, lv) in br["start"].items()]), scene_from_positions(
            [(b, x, lv + 0.5) for b, (x, lv) in br["goal"].items()]))
        assert g.final[f"{top}_on_{'_'.join(sorted((left, right)))}"] == 1
    for n in (2, 5):
        with pytest.raises(LayoutError, match="a bridge is 3 blocks"):
            scene(n, 1, "bridge")
    for bad in ("tower:7", "stacks:4,3", "pyramid", "tower:x"):
        with pytest.raises(LayoutError):
            parse_goal(bad, 6)


def test_a_layout_spread_over_the_whole_table_has_blocks_at_both_edges_and_its_stacks_where_they_show():
    """--spread table (issue #28): the outermost blocks at the wide lens's table edges, each stack's foot
    where the whole stack shows in the picture (a stack's top leans outward in the perspective)."""
    from demonet_kit.layouts import GAP, LEAN, TABLE_SPAN

    for seed in range(20):
        for n, goal in ((6, "tower:6"), (6, "stacks:3,3"), (6, "stacks:2,2,2"), (4, "tower:4@0"), (2, "tower:2@free"),
                        (3, "bridge")):
            sc = scene(n, seed, goal, spread="table")
            xs = sorted(x for x, _ in sc["start"].values())
            assert xs[0] == -TABLE_SPAN and xs[-1] == TABLE_SPAN, (seed, goal, xs)
            assert all(q - p >= GAP for p, q in zip(xs, xs[1:]))
            feet = {x for x, lv in sc["goal"].values() if lv == 0 and any(
                lv2 > 0 and abs(x2 - x) < 0.7 for x2, lv2 in sc["goal"].values())}
            for foot in feet:
                height = 1 + max(lv for x, lv in sc["goal"].values() if abs(x - foot) < 0.7)
                assert abs(foot) <= TABLE_SPAN - LEAN * (height - 1) + 1e-9, (seed, goal, foot, height)
    at = scene(4, 3, "tower:4@0", spread="table")  # a tower at X: no block starts in its way
    assert all(abs(x) >= GAP for x, _ in at["start"].values())
    # the default layouts as they were before --spread (f7b603c): a seed's scene is the same scene
    assert scene(6, 3, "tower:6")["start"] == {"red": [-0.87, 0], "green": [4.156, 0], "blue": [0.881, 0],
                                               "yellow": [-4.095, 0], "magenta": [-2.481, 0], "cyan": [2.536, 0]}
    old = scene(4, 7, "tower:4@0")
    assert old["start"] == {"red": [-1.48, 0], "green": [1.268, 0], "blue": [-3.592, 0], "yellow": [3.761, 0]}
    assert old["goal"] == {"red": [0.0, 2], "green": [0.0, 0], "blue": [0.0, 1], "yellow": [0.0, 3]}
    assert scene(6, 1, "stacks:3,3")["goal"]["yellow"] == [0.954, 2] and "spread" not in old
    with pytest.raises(LayoutError, match="--spread"):
        scene(3, 1, "tower:3", spread="wall")


def test_the_opencv_renderer_pictures_a_whole_table_scene_through_the_wide_lens(tmp_path, demonet_cmd):
    """`demonstrate --spread table --renderer drawn`: the scene's view is the wide lens, so the drawn pictures
    show every block, the two at the table's edges too (before, the drawn renderer kept the demonstrations'
    lens and the start picture of this scene showed 4 of its 6 blocks)."""
    out = tmp_path / "scene"
    subprocess.run([*demonet_cmd, "demonstrate", "--blocks", "6", "--seed", "105", "--goal", "tower:6", "--spread",
                    "table", "--renderer", "drawn", "--out", str(out)], check=True, capture_output=True)
    for picture in ("initial.png", "final.png"):
        p = subprocess.run([*demonet_cmd, "look", str(out / picture)], capture_output=True, text=True, check=True)
        assert p.stdout.strip().splitlines()[-1].startswith("6 blocks:"), p.stdout


def test_plan_grounds_a_lifted_model_for_pictures_of_a_new_scene(tmp_path, demonet_cmd):
    from demonet.pnml import read_pnml

    """`demonet demonstrate --blocks` with the OpenCV renderer (not the simulator): a start and a goal picture;
    `demonet plan` reads from the model that its learner grounds, and plans on the scene's net."""
    model = tmp_path / "model"
    lr = LiftedLearner(model)
    lr.learn(paper_cases.two_block_exact())
    from demonet.modelio import record_stage

    pm = manager()
    record_stage(model, "learner", pm.get("learner", "lifted"))
    record_stage(model, "vision", pm.get("vision", "grid"))  # a vision without a learned map: colours by hue
    out = tmp_path / "scene"
    subprocess.run([*demonet_cmd, "demonstrate", "--blocks", "4", "--seed", "2", "--goal", "tower:2@free",
                    "--renderer", "drawn", "--out", str(out)], check=True, capture_output=True)
    sc = json.loads((out / "scene.json").read_text())
    p = subprocess.run([*demonet_cmd, "plan", str(model), "--initial", str(out / "initial.png"),
                        "--final", str(out / "final.png"), "--json", "--pnml", str(tmp_path / "scene.pnml"),
                        "--pddl", str(tmp_path / "pddl")], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    # the same task as PDDL: every transition an action, the start and goal pictures' markings
    domain, problem = ((tmp_path / "pddl" / f).read_text() for f in ("domain.pddl", "problem.pddl"))
    assert domain.count("(:action ") == len(read_pnml(tmp_path / "scene.pnml").transitions)
    assert "(:goal (and " in problem and (tmp_path / "pddl" / "actions.tsv").is_file()
    from demonet.pnml import read_pnml

    grounded = read_pnml(tmp_path / "scene.pnml")  # the scene's net, on request, with the start marking
    assert len(grounded.places) == 4 * 5 + 4 * 3 + 4 + 5 and sum(grounded.initial_marking.values()) == 4 + 4 + 1
    assert grounded.run(grounded.initial_marking, doc["plan"])  # the plan fires on it
    moved = [b for b in sc["blocks"] if sc["start"][b] != sc["goal"][b]]
    assert len(doc["plan"]) == len(moved) == 2
    assert [t.split("_")[0] for t in doc["plan"]] == sc["order"][:2]
    # the paper's learner on the same pictures: the demonstrations never showed this layout
    record_stage(model, "learner", pm.get("learner", "paper"))
    p = subprocess.run([*demonet_cmd, "plan", str(model), "--initial", str(out / "initial.png"),
                        "--final", str(out / "final.png")], capture_output=True, text=True)
    assert p.returncode != 0 and "never showed" in p.stderr and "Traceback" not in p.stderr


def test_schemas_of_an_empty_net_are_none():
    assert schemas_of(PaperLearner().net) == {}
