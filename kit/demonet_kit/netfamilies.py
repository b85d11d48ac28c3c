"""Families of nets for planner tests and benchmarks (docs/BENCHMARKS.md).

(a) ``family_a(n)``: n blocks each moved on its own (concurrent), then one stacking
    step that needs them all: n! interleavings, one shortest plan length n + 1.
(b) ``family_b(k, m)``: k towers of m blocks; each tower is taken down and rebuilt in
    reverse order on a free spot. Order matters inside a tower; towers are concurrent.
"""

from __future__ import annotations

from demonet.contract.messages import State
from demonet.domain.petri import PetriNet


def _place(net: PetriNet, loc: str, rel: str = "none") -> str:
    return net.place_for(State(loc, rel))[0].id  # type: ignore[arg-type]


def family_a(n: int) -> tuple[PetriNet, dict[str, int], dict[str, int]]:
    net = PetriNet()
    start = [_place(net, f"start{i}") for i in range(n)]
    moved = [_place(net, f"moved{i}") for i in range(n)]
    stacked = [_place(net, f"stack{i}", "below") for i in range(n)]
    for i in range(n):
        net.add_transition(f"move{i}", {start[i]: 1}, {moved[i]: 1}, f"move block {i}")
    net.add_transition("stack", {p: 1 for p in moved}, {p: 1 for p in stacked}, "stack them all")
    return net, {p: 1 for p in start}, {p: 1 for p in stacked}


def family_b(k: int, m: int) -> tuple[PetriNet, dict[str, int], dict[str, int]]:
    net = PetriNet()
    initial: dict[str, int] = {}
    final: dict[str, int] = {}
    for j in range(k):
        A = {(h, top): _place(net, f"T{j}A{h}", "below" if h > 1 else "none") if top else
             _place(net, f"T{j}A{h}", "both" if h > 1 else "above") for h in range(1, m + 1) for top in (True, False)}
        B = {(h, top): _place(net, f"T{j}B{h}", "below" if h > 1 else "none") if top else
             _place(net, f"T{j}B{h}", "both" if h > 1 else "above") for h in range(1, m + 1) for top in (True, False)}
        for i in range(1, m + 1):
            h = m - i + 1
            ins = {A[(h, True)]: 1}
            outs = {B[(i, True)]: 1}
            if h > 1:
                ins[A[(h - 1, False)]] = 1
                outs[A[(h - 1, True)]] = 1
            if i > 1:
                ins[B[(i - 1, True)]] = 1
                outs[B[(i - 1, False)]] = 1
            net.add_transition(f"tower{j}move{i}", ins, outs, f"tower {j}: move {i}")
        initial[A[(m, True)]] = 1
        final[B[(m, True)]] = 1
        for h in range(1, m):
            initial[A[(h, False)]] = 1
            final[B[(h, False)]] = 1
    return net, initial, final
