"""PNML out and in: ours, PM4Py's dialect, hand-written standard files."""

import pytest

from demonet_kit import paper_cases as pc
from demonet.learner import PaperLearner
from demonet.pnml import PnmlError, read_pnml, write_pnml


@pytest.fixture
def net():
    lr = PaperLearner()
    lr.learn(pc.two_block_exact())
    lr.learn(pc.two_block_tap())
    return lr.net


def test_pm4py_reads_our_pnml_with_the_same_structure(net, tmp_path):
    pm4py = pytest.importorskip("pm4py")
    path = tmp_path / "net.pnml"
    path.write_text(write_pnml(net))
    pn, im, fm = pm4py.read_pnml(str(path))
    assert {p.name for p in pn.places} == set(net.places)
    assert {t.name for t in pn.transitions} == set(net.transitions)
    arcs = {(a.source.name, a.target.name, a.weight) for a in pn.arcs}
    ours = {(p, t.id, w) for t in net.transitions.values() for p, w in t.inputs.items()} | \
           {(t.id, p, w) for t in net.transitions.values() for p, w in t.outputs.items()}
    assert arcs == ours
    assert {p.name: c for p, c in im.items()} == net.initial_marking


def test_pnml_written_by_pm4py_reads_back(net, tmp_path):
    pm4py = pytest.importorskip("pm4py")
    path = tmp_path / "ours.pnml"
    path.write_text(write_pnml(net))
    pn, im, fm = pm4py.read_pnml(str(path))
    out = tmp_path / "theirs.pnml"
    pm4py.write_pnml(pn, im, fm, str(out))
    assert "pnmlcoremodel" in out.read_text()
    back = read_pnml(out)
    assert set(back.places) == set(net.places)
    assert {t: (x.inputs, x.outputs) for t, x in back.transitions.items()} == \
           {t: (x.inputs, x.outputs) for t, x in net.transitions.items()}
    assert back.initial_marking == net.initial_marking


def test_weights_survive_the_round_trip():
    lr = PaperLearner()
    start = {"a": pc.S("L"), "b": pc.S("L"), "c": pc.S("R")}
    lr.learn(pc._demo("w", start, [("c", "k", {"c": pc.S("C"), "a": pc.S("X"), "b": pc.S("X")})]))
    text = write_pnml(lr.net)
    assert "<inscription>" in text
    assert read_pnml(text).same_structure(lr.net)


@pytest.mark.parametrize("ns", ['xmlns="http://www.pnml.org/version-2009/grammar/pnml"', ""])
def test_hand_written_standard_file_with_or_without_namespace(ns):
    text = f"""<?xml version="1.0"?>
<pnml {ns}><net id="n" type="http://www.pnml.org/version-2009/grammar/ptnet"><page id="pg">
 <place id="a"><name><text>start</text></name><initialMarking><text>2</text></initialMarking></place>
 <place id="b"/>
 <transition id="go"><name><text>go</text></name></transition>
 <arc id="x" source="a" target="go"><inscription><text>2</text></inscription></arc>
 <arc id="y" source="go" target="b"/>
</page></net></pnml>"""
    net = read_pnml(text)
    assert net.initial_marking == {"a": 2}
    assert net.transitions["go"].inputs == {"a": 2} and net.transitions["go"].outputs == {"b": 1}
    assert net.places["a"].location == "start"


@pytest.mark.parametrize("text, why", [
    ("<pnml><net id='n'><place id='a'/><arc id='x' source='a' target='zz'/></net></pnml>", "unknown node"),
    ("<pnml><net id='n'><place id='a'/><place id='a'/></net></pnml>", "used twice"),
    ("<notpnml/>", "not <pnml>"),
    ("<pnml><net", "not well-formed"),
    ("<pnml><net id='n'><place id='a'/><transition id='t'/><arc id='x' source='a' target='t'>"
     "<inscription><text>-1</text></inscription></arc></net></pnml>", "weight"),
])
def test_malformed_pnml_is_a_clear_error(text, why):
    with pytest.raises(PnmlError, match=why):
        read_pnml(text)


def test_pnml_carries_net_svgs_layout_and_pm4py_still_reads_it(tmp_path):
    """Every place and transition has a <graphics><position> where net.svg draws it (Graphviz's layout of the
    same graph), and PM4Py imports the file as before."""
    import xml.etree.ElementTree as ET

    from demonet_kit import paper_cases as pc
    from demonet.draw import layout
    from demonet.learner import PaperLearner
    from demonet.pnml import read_pnml, write_pnml

    lr = PaperLearner()
    lr.learn(pc.two_block_exact())
    text = write_pnml(lr.net)
    ns = {"p": "http://www.pnml.org/version-2009/grammar/pnml"}
    root = ET.fromstring(text)
    where = layout(lr.net)
    nodes = root.findall(".//p:place", ns) + root.findall(".//p:transition", ns)
    assert len(nodes) == 7
    for el in nodes:
        pos = el.find("p:graphics/p:position", ns)
        assert pos is not None, el.get("id")
        assert (float(pos.get("x")), float(pos.get("y"))) == where[el.get("id")]
    assert len({where[el.get("id")] for el in nodes}) == 7  # a real layout: no two nodes in one spot
    (tmp_path / "net.pnml").write_text(text)
    back = read_pnml(tmp_path / "net.pnml")
    assert set(back.places) == set(lr.net.places) and set(back.transitions) == set(lr.net.transitions)
    pm4py = __import__("pytest").importorskip("pm4py")
    pn, im, fm = pm4py.read_pnml(str(tmp_path / "net.pnml"))
    assert len(pn.places) == 5 and len(pn.transitions) == 2


def test_the_reachability_picture_names_places_by_meaning():
    from demonet_kit import paper_cases as pc
    from demonet.draw import reachability_graph
    from demonet.learner import PaperLearner

    lr = PaperLearner()
    lr.learn(pc.two_block_exact())
    src = reachability_graph(lr.net).source
    first = next(p for p in lr.net.places.values())
    assert f"{first.id} {first.meaning}" in src and "(1,1,0,0,0)" not in src
