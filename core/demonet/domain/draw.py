"""Pictures drawn like the paper's figures: circles with tokens, bars for transitions.

Uses the ``graphviz`` package for the DOT source and Graphviz's ``dot`` (Debian
package ``graphviz``, installed by the Makefile) to render SVG and PNG.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path
from typing import Mapping

import graphviz

from .petri import PetriNet


def _tokens(n: int) -> str:
    return "" if n == 0 else ("●" * n if n <= 3 else f"{n}●")


def net_graph(net: PetriNet, marking: Mapping[str, int] | None = None) -> graphviz.Digraph:
    marking = net.initial_marking if marking is None else marking
    g = graphviz.Digraph("net", graph_attr={"rankdir": "LR", "fontname": "Helvetica", "nodesep": "0.9",
                                            "ranksep": "1.3", "forcelabels": "true", "pad": "0.3"},
                         node_attr={"fontname": "Helvetica", "fontsize": "11"}, edge_attr={"fontsize": "10"})
    for p in net.places.values():
        g.node(p.id, label=_tokens(marking.get(p.id, 0)), shape="circle", width="0.45", fixedsize="true",
               xlabel=f"{p.id}\n{p.meaning}")
    for t in net.transitions.values():
        g.node(t.id, label="", shape="box", style="filled", fillcolor="black", width="0.1", height="0.6",
               xlabel=f"{t.id}\n{t.label or t.kind}")
        for p, w in t.inputs.items():
            g.edge(p, t.id, label="" if w == 1 else str(w))
        for p, w in t.outputs.items():
            g.edge(t.id, p, label="" if w == 1 else str(w))
    return g


def layout(net: PetriNet) -> dict[str, tuple[float, float]]:
    """Where net.svg puts each place and transition: node id -> (x, y) in points, y downwards from the
    top (PNML's convention), from Graphviz's own layout of :func:`net_graph`. Empty when Graphviz's
    ``dot`` is not installed."""
    import json

    try:
        doc = json.loads(net_graph(net).pipe(format="json"))
    except graphviz.ExecutableNotFound:
        return {}
    height = float(doc["bb"].split(",")[3])
    out = {}
    for obj in doc.get("objects", []):
        if "pos" in obj:
            x, y = (float(v) for v in obj["pos"].split(","))
            out[obj["name"]] = (round(x, 1), round(height - y, 1))
    return out


def marking_label(net: PetriNet, vec: tuple[int, ...]) -> str:
    """A marking as the places it marks, each with its meaning: ``p1 L`` / ``p5 R, on`` (tokens if more than one)."""
    ids = list(net.places)
    lines = [f"{ids[i]} {net.places[ids[i]].meaning}" + (f" x{n}" if n > 1 else "") for i, n in enumerate(vec) if n]
    return "\n".join(lines) or "(empty)"


def reachability_graph(net: PetriNet, marking: Mapping[str, int] | None = None,
                       max_nodes: int = 200) -> graphviz.Digraph:
    """The reachability graph from a marking (repeated markings linked back), cut at ``max_nodes``: each
    marking as the places it marks with their meanings, in net.svg's style."""
    cn = net.compiled()
    start = net.vector(net.initial_marking if marking is None else marking)
    g = graphviz.Digraph("reach", graph_attr={"rankdir": "TB", "fontname": "Helvetica", "pad": "0.3"},
                         node_attr={"shape": "box", "style": "rounded", "fontname": "Helvetica", "fontsize": "11"},
                         edge_attr={"fontname": "Helvetica", "fontsize": "10"})
    labels = {t.id: f"{t.id} {t.label or t.kind}" for t in net.transitions.values()}
    seen = {start: 0}
    queue = deque([start])
    g.node("m0", marking_label(net, start), style="rounded,bold")
    while queue:
        vec = queue.popleft()
        for k in cn.enabled(vec):
            nxt = cn.fire(vec, k)
            if nxt not in seen:
                if len(seen) >= max_nodes:
                    continue
                seen[nxt] = len(seen)
                g.node(f"m{seen[nxt]}", marking_label(net, nxt))
                queue.append(nxt)
            g.edge(f"m{seen[vec]}", f"m{seen[nxt]}", label=labels.get(cn.transition_ids[k], cn.transition_ids[k]))
    return g


def write_pictures(net: PetriNet, out_dir: Path, marking: Mapping[str, int] | None = None) -> list[Path]:
    """net.svg, net.png, reachability.svg, reachability.png (and their .dot sources)."""
    from concurrent.futures import ThreadPoolExecutor

    from .files import atomic_write

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    jobs = []
    for stem, graph in (("net", net_graph(net, marking)), ("reachability", reachability_graph(net, marking))):
        (out_dir / f"{stem}.dot").write_text(graph.source)
        jobs += [(graph, fmt, out_dir / f"{stem}.{fmt}") for fmt in ("svg", "png")]

    def draw(job) -> bytes:
        graph, fmt, _path = job
        try:
            return graph.pipe(format=fmt)
        except graphviz.ExecutableNotFound:
            raise RuntimeError("Graphviz's `dot` is not installed (Debian package graphviz; `make` installs it)") from None

    with ThreadPoolExecutor(len(jobs)) as pool:  # four `dot` processes at once, not one after another
        pictures = list(pool.map(draw, jobs))
    for (_graph, _fmt, path), data in zip(jobs, pictures):
        atomic_write(path, data)
    return [path for _graph, _fmt, path in jobs]
