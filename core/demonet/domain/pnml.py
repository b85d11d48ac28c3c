"""PNML 2009 P/T nets: write ours, read ours, PM4Py's (ProM ``pnmlcoremodel``, no namespace) and hand-written files.

Places and transitions carry their meaning in ``<name>`` (other tools show it)
and, exactly, in a ``<toolspecific tool="demonet">`` element (location,
relation; motion kind) that other tools ignore. Arcs with weight other than 1
have an ``<inscription>``. The initial marking is the last demonstration's.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from .petri import PetriNet, Place, Transition

PNML_NS = "http://www.pnml.org/version-2009/grammar/pnml"
PTNET = "http://www.pnml.org/version-2009/grammar/ptnet"
TOOL = "demonet"


class PnmlError(ValueError):
    """A PNML file that cannot be read as a P/T net."""


LAYOUT_MAX = 150  # nodes: a bigger net is written without <graphics>


def write_pnml(net: PetriNet, name: str = "demonet") -> str:
    ET.register_namespace("", PNML_NS)
    q = lambda tag: f"{{{PNML_NS}}}{tag}"  # noqa: E731
    root = ET.Element(q("pnml"))
    enet = ET.SubElement(root, q("net"), id="net1", type=PTNET)
    _text(ET.SubElement(enet, q("name")), q, name)
    page = ET.SubElement(enet, q("page"), id="page1")
    from .draw import layout

    # the positions net.svg has, so that other tools need not lay the net out; not for a net of hundreds of
    # nodes (a net grounded for a scene), which graphviz takes minutes to lay out and nobody draws
    where = layout(net) if len(net.places) + len(net.transitions) <= LAYOUT_MAX else {}

    def graphics(el: ET.Element, node: str) -> None:
        if node in where:
            x, y = where[node]
            ET.SubElement(ET.SubElement(el, q("graphics")), q("position"), x=f"{x:g}", y=f"{y:g}")

    for p in net.places.values():
        ep = ET.SubElement(page, q("place"), id=p.id)
        _text(ET.SubElement(ep, q("name")), q, f"{p.id}: {p.meaning}")
        graphics(ep, p.id)
        tokens = net.initial_marking.get(p.id, 0)
        if tokens:
            _text(ET.SubElement(ep, q("initialMarking")), q, str(tokens))
        ts = ET.SubElement(ep, q("toolspecific"), tool=TOOL, version="1")
        extra = {"block": p.block, "support": p.support, **({"x": f"{p.x:g}"} if p.x is not None else {})} \
            if p.block or p.x is not None else {}  # a place of a net grounded for a scene: whose, on what, where
        ET.SubElement(ts, q("state"), location=p.location, relation=p.relation, **extra)
    for t in net.transitions.values():
        et = ET.SubElement(page, q("transition"), id=t.id)
        _text(ET.SubElement(et, q("name")), q, f"{t.id}: {t.label or t.kind}")
        graphics(et, t.id)
        ts = ET.SubElement(et, q("toolspecific"), tool=TOOL, version="1")
        attrs = {"kind": t.kind, "label": t.label}
        if t.moved:
            attrs.update({"moved_from": t.moved[0], "moved_to": t.moved[1]})
        ET.SubElement(ts, q("motion"), **attrs)
    n = 0
    for t in net.transitions.values():
        for src, dst, w in [(p, t.id, w) for p, w in t.inputs.items()] + [(t.id, p, w) for p, w in t.outputs.items()]:
            n += 1
            ea = ET.SubElement(page, q("arc"), id=f"a{n}", source=src, target=dst)
            if w != 1:
                _text(ET.SubElement(ea, q("inscription")), q, str(w))
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _text(parent: ET.Element, q, value: str) -> None:
    ET.SubElement(parent, q("text")).text = value


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _child(el: ET.Element, name: str) -> ET.Element | None:
    for c in el:
        if _local(c.tag) == name:
            return c
    return None


def _child_text(el: ET.Element, name: str) -> str | None:
    c = _child(el, name)
    if c is None:
        return None
    t = _child(c, "text")
    return (t.text or "").strip() if t is not None else (c.text or "").strip() or None


def _tool(el: ET.Element, what: str) -> ET.Element | None:
    for c in el:
        if _local(c.tag) == "toolspecific" and c.get("tool") == TOOL:
            return _child(c, what)
    return None


def read_pnml(source: str | Path) -> PetriNet:
    """Read the first net of a PNML file (or a PNML string)."""
    where = str(source)
    try:
        if isinstance(source, Path) or (isinstance(source, str) and not source.lstrip().startswith("<")):
            path = Path(source)
            if not path.is_file():
                raise PnmlError(f"{path}: no such PNML file")
            root = ET.parse(path).getroot()
        else:
            where = "PNML text"
            root = ET.fromstring(source)
    except ET.ParseError as exc:
        raise PnmlError(f"{where}: not well-formed XML ({exc})") from None
    if _local(root.tag) != "pnml":
        raise PnmlError(f"{where}: root element is <{_local(root.tag)}>, not <pnml>")
    enet = _child(root, "net")
    if enet is None:
        raise PnmlError(f"{where}: no <net> element")
    net = PetriNet()
    elements = list(enet.iter())
    ids: dict[str, str] = {}
    for el in elements:
        tag = _local(el.tag)
        if tag not in ("place", "transition"):
            continue
        eid = el.get("id")
        if not eid:
            raise PnmlError(f"{where}: a <{tag}> has no id")
        if eid in ids:
            raise PnmlError(f"{where}: id {eid!r} is used twice")
        ids[eid] = tag
        name = _child_text(el, "name") or eid
        if tag == "place":
            st = _tool(el, "state")
            if st is not None:
                place = Place(eid, st.get("location", name), st.get("relation", "none"))
                if place.relation not in ("none", "above", "below", "both"):
                    raise PnmlError(f"{where}: place {eid} has unknown relation {place.relation!r}")
            else:
                place = Place(eid, name, "none")
            net.places[eid] = place
            marking = _child_text(el, "initialMarking")
            if marking:
                try:
                    count = int(marking.split(",")[-1].strip())
                except ValueError:
                    raise PnmlError(f"{where}: place {eid} has initial marking {marking!r}, not a count") from None
                if count:
                    net.initial_marking[eid] = count
        else:
            mo = _tool(el, "motion")
            kind = mo.get("kind", eid) if mo is not None else eid
            label = mo.get("label", "") if mo is not None else name
            moved = (mo.get("moved_from"), mo.get("moved_to")) if mo is not None and mo.get("moved_from") else None
            net.transitions[eid] = Transition(eid, kind, {}, {}, label, moved)
    for el in elements:
        if _local(el.tag) != "arc":
            continue
        src, dst = el.get("source"), el.get("target")
        if src not in ids or dst not in ids:
            raise PnmlError(f"{where}: arc {el.get('id')!r} joins unknown node {src if src not in ids else dst!r}")
        if ids[src] == ids[dst]:
            raise PnmlError(f"{where}: arc {el.get('id')!r} joins two {ids[src]}s")
        text = _child_text(el, "inscription") or "1"
        try:
            weight = int(text.split(",")[-1].strip())
        except ValueError:
            raise PnmlError(f"{where}: arc {el.get('id')!r} has inscription {text!r}, not a weight") from None
        if weight < 1:
            raise PnmlError(f"{where}: arc {el.get('id')!r} has weight {weight}; weights are >= 1")
        if ids[src] == "place":
            t = net.transitions[dst]
            t.inputs[src] = t.inputs.get(src, 0) + weight
        else:
            t = net.transitions[src]
            t.outputs[dst] = t.outputs.get(dst, 0) + weight
    return net
