"""The paper's learner on symbolic observations (section V), and the model files it writes."""

import json

import pytest

from demonet import messages as m
from demonet_kit import paper_cases as pc
from demonet.learner import PaperLearner
from demonet.modelio import load_net


def learn(*demos, model_dir=None):
    lr = PaperLearner(model_dir)
    for d in demos:
        lr.learn(d)
    return lr


def test_two_block_exact_gives_the_papers_net():
    net = learn(pc.two_block_exact()).net
    assert len(net.places) == 5 and len(net.transitions) == 2
    assert [p.meaning for p in net.places.values()] == ["L", "R", "C", "C, under", "C, on"]
    t1, t2 = net.transitions["t1"], net.transitions["t2"]
    assert (t1.inputs, t1.outputs) == ({"p1": 1}, {"p3": 1})
    assert (t2.inputs, t2.outputs) == ({"p3": 1, "p2": 1}, {"p4": 1, "p5": 1})
    assert net.initial_marking == {"p1": 1, "p2": 1}


def test_tap_becomes_self_loop_and_second_demo_only_adds():
    lr = learn(pc.two_block_exact())
    before = {t: (x.inputs, x.outputs) for t, x in lr.net.transitions.items()}
    lr.learn(pc.two_block_tap())
    net = lr.net
    assert len(net.places) == 5 and len(net.transitions) == 3
    assert {t: (x.inputs, x.outputs) for t, x in net.transitions.items() if t != "t3"} == before
    assert net.transitions["t3"].is_self_loop and net.transitions["t3"].inputs == {"p3": 1}


def test_learning_the_same_demonstration_again_changes_nothing():
    lr = learn(pc.two_block_exact())
    rev = lr.net.revision
    snapshot = lr.net.to_message()
    lr.learn(pc.two_block_exact())
    assert lr.net.to_message() == snapshot and lr.net.revision == rev


def test_three_block_has_nine_places_and_both_orders_give_the_same_net():
    a = learn(pc.three_block("exact")).net
    assert len(a.places) == 9 and len(a.transitions) == 3
    assert a.transitions["t3"].inputs == {"p6": 1, "p4": 1, "p5": 1}
    assert a.transitions["t3"].outputs == {"p7": 1, "p8": 1, "p9": 1}
    both = learn(pc.three_block("exact"), pc.three_block("other")).net
    assert both.same_structure(a)


def test_two_blocks_leaving_one_state_together_weigh_two():
    start = {"a": pc.S("L"), "b": pc.S("L"), "c": pc.S("R")}
    demo = pc._demo("w", start, [("c", "k9", {"c": pc.S("C"), "a": pc.S("C", "above"), "b": pc.S("C", "above")})])
    net = learn(demo).net
    t = net.transitions["t1"]
    assert t.inputs == {"p1": 2, "p2": 1}
    assert t.outputs[net.place_for(m.State("C", "above"))[0].id] == 2


def test_a_kind_seen_with_other_places_becomes_a_variant_not_a_merge():
    lr = learn(pc.two_block_exact())
    odd = pc._demo("odd", {"red": pc.S("R"), "blue": pc.S("L")}, [("red", "k1", {"red": pc.S("C")})])
    lr.learn(odd)
    net = lr.net
    assert net.transitions["t1"].inputs == {"p1": 1}  # untouched
    variant = net.transitions["t3"]
    assert variant.kind == "k1" and variant.inputs == {"p2": 1} and variant.outputs == {"p3": 1}
    assert lr.conflicts and lr.conflicts[0]["variant"] == "t3"


def test_model_folder_round_trips_and_resumes(tmp_path):
    lr = learn(pc.two_block_exact(), model_dir=tmp_path)
    doc = json.loads((tmp_path / "model.json").read_text())
    assert doc["format"] == "demonet-model" and len(doc["places"]) == 5
    assert load_net(tmp_path).same_structure(lr.net)
    assert load_net(tmp_path / "net.pnml").same_structure(lr.net)
    resumed = PaperLearner(tmp_path)
    resumed.learn(pc.two_block_exact())  # replay after a restart: nothing new
    resumed.learn(pc.two_block_tap())
    assert len(resumed.net.transitions) == 3


def test_event_without_the_moved_objects_state_is_refused():
    lr = learn(pc.two_block_exact())
    bad = m.MotionEvent(demo="x", index=0, object="ghost", kind="k1", changes=[])
    with pytest.raises(ValueError, match="ghost"):
        lr.observe(bad)
    assert len(lr.net.transitions) == 2
