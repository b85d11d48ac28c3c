"""The paper's learning algorithm (section IV, steps 1-5): motion events -> Petri net.

1. When all objects rest, each object's state is a place; a state never seen is a new place.
2./3. A finished motion arrives with its kind (the motion stage's AP cluster); a kind
   never seen becomes a new transition.
4. For every object whose state changed, the state before is an input place and
   the state after an output place of that transition; the moved object's before
   and after are joined whatever happens, so a motion that changes nothing (the
   tap) is a self-loop. Two objects leaving (entering) the same state together
   give an arc of weight 2.
5. Repeat until the observation ends.

Contradictions. A kind seen again whose input or output places differ from the
transition it made before would, merged into that transition, make it demand
states that were never observed together (or produce both outcomes). We never
merge: the observation becomes a *variant* transition of the same kind (a new
``t`` id whose ``kind`` is shared), and the conflict is recorded in
``model.json`` under ``conflicts``. Every transition of the net is therefore one
that was actually observed, arcs and all, and the planner stays sound.

Idempotence. An event is identified by (demonstration, index); replaying an
event already applied changes nothing, so a learner restarted from its saved
model can be fed the whole stream again.
"""

from __future__ import annotations

import logging
from collections import Counter
from pathlib import Path
from typing import Any

from demonet.contract import messages as m
from .model import Model
from .petri import PetriNet

log = logging.getLogger("demonet.learner")


def describe_motion(before: m.State, after: m.State) -> str:
    if before == after:
        return "tap"
    if after.relation in ("below", "both"):
        return f"move onto ({after.location})"
    return f"move to {after.location}"


class PaperLearner:
    """The default learner (implementation ``paper``). Persists after every change when given a model folder."""

    def __init__(self, model_dir: str | Path | None = None):
        self.model_dir = Path(model_dir) if model_dir else None
        self.model = Model.open(self.model_dir)  # what was learned before, if the folder has a model

    @property
    def net(self) -> PetriNet:
        return self.model.net

    @property
    def demonstrations(self) -> dict[str, dict[str, Any]]:
        return self.model.demonstrations

    @property
    def conflicts(self) -> list[dict[str, Any]]:
        return self.model.conflicts

    @property
    def applied(self) -> set[tuple[str, int]]:
        return self.model.applied

    # --------------------------------------------------------------- step 1
    def begin(self, boundary: m.DemoBoundary) -> bool:
        """Start (or end) of a demonstration: the resting states become places."""
        if boundary.edge == "end":
            return False
        changed = False
        marking: Counter[str] = Counter()
        for ch in boundary.states:
            place, created = self.net.place_for(ch.before)
            changed |= created
            marking[place.id] += 1
        demo = self.demonstrations.get(boundary.demo)
        if demo is None:
            self.demonstrations[boundary.demo] = {"name": boundary.demo, "initial_marking": dict(marking),
                                                  "motions": []}
            changed = True
        if dict(marking) != self.net.initial_marking:
            self.net.initial_marking = dict(marking)
            changed = True
        if changed:
            self._commit()
        return changed

    # ------------------------------------------------------------- steps 2-4
    def observe(self, event: m.MotionEvent) -> bool:
        key = (event.demo, event.index)
        if key in self.applied:
            return False
        if not any(ch.object == event.object for ch in event.changes):
            raise ValueError(f"motion event {event.demo}#{event.index}: moved object {event.object!r} "
                             "has no before/after state in the event")
        inputs: Counter[str] = Counter()
        outputs: Counter[str] = Counter()
        moved_change = None
        moved: tuple[str, str] | None = None
        for ch in event.changes:
            before, _ = self.net.place_for(ch.before)
            after, _ = self.net.place_for(ch.after)
            if ch.object == event.object:
                moved_change, moved = ch, (before.id, after.id)
            if ch.before != ch.after or ch.object == event.object:
                inputs[before.id] += 1
                outputs[after.id] += 1
        same_kind = [t for t in self.net.transitions.values() if t.kind == event.kind]
        match = next((t for t in same_kind if t.inputs == dict(inputs) and t.outputs == dict(outputs)), None)
        if match is None:
            label = describe_motion(moved_change.before, moved_change.after) if moved_change else event.kind
            t = self.net.add_transition(event.kind, inputs, outputs, label, moved)
            if same_kind:
                self.conflicts.append({
                    "demo": event.demo, "index": event.index, "kind": event.kind,
                    "existing": [x.id for x in same_kind], "variant": t.id,
                    "reason": "kind seen before with other input/output places; kept as a variant transition",
                })
                log.warning("motion kind %s seen with other places (demo %s #%d): new variant %s",
                            event.kind, event.demo, event.index, t.id)
            match = t
        self.applied.add(key)
        demo = self.demonstrations.setdefault(event.demo, {"name": event.demo, "initial_marking": {},
                                                            "motions": []})
        demo["motions"].append({"index": event.index, "object": event.object, "kind": event.kind,
                                "transition": match.id, "duration": event.duration})
        self._commit()
        return True

    def _commit(self) -> None:
        self.net.revision += 1
        if self.model_dir is not None:
            self.model.save()

    def learn(self, messages: list[m.MotionEvent | m.DemoBoundary]) -> PetriNet:
        """Apply a whole symbolic demonstration (tests, ``demonet.tools.testing``)."""
        for msg in messages:
            if isinstance(msg, m.DemoBoundary):
                self.begin(msg)
            else:
                self.observe(msg)
        return self.net
