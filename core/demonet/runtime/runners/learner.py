"""The learner stage's runner: motion messages in; the net out after every change (saved first), and on query."""

from __future__ import annotations

import logging
import threading
from typing import Any

import zenoh

from demonet.contract import messages as m
from demonet.runtime.bus import Bus, reply
from .base import StageRunner

log = logging.getLogger("demonet.stage")


class LearnerRunner(StageRunner):
    """Motion messages in; the net out after every change (saved first), and on query."""

    stage = "learner"

    def __init__(self, bus: Bus, obj: Any, *, model_dir: str | None = None, on_change: Any = None, **kw: Any):
        """``model_dir``: the model folder it learns into (None: none); ``on_change(learner)``: called after
        every change of the net, before the cell hears of it."""
        self.model_dir = model_dir
        self.on_change = on_change
        self.ended: list[str] = []
        self.ended_cv = threading.Condition()
        super().__init__(bus, obj, **kw)

    @classmethod
    def wiring(cls, *, impl: str, model: str | None, options: Any, stages: Any) -> dict[str, Any]:
        return {"model_dir": model} if model else {}

    def wire(self) -> None:
        # the lease (a stage of the cell, not a thread of `learn`): one learner per cell, whose net planners take
        self.pub = self.pubs["net"]
        self.expected: dict[str, int] = {}

    def run(self) -> None:
        """A stage of its own, at start: what was sent while it was not there (once the motion stage's
        token says its log can be asked for), then the loop."""
        if self.on_its_own and self.wait_stage("motion", timeout=5.0):
            for _ in range(3):
                if self.stop_event.is_set() or self.catch_up(timeout=1.0):
                    break
        super().run()

    def catch_up(self, timeout: float = 2.0) -> bool:
        """Apply every motion message in the motion stage's log (learning is idempotent)."""
        logs = self.ask("motion_log", m.MotionLog, timeout=timeout)
        if not logs:
            return False
        changed = False
        for msg in max(logs, key=lambda lg: len(lg.messages)).messages:
            changed |= self._apply(msg)
        if changed:
            self._changed()
        return True

    def _changed(self) -> None:
        """The net changed (and the learner saved it): tell the plugins, then the cell."""
        if self.on_change is not None:
            self.on_change(self.obj)
        self.notify("demonet_net_changed", net=self.obj.net, model_dir=self.model_dir)
        self.pub.put(self.obj.net.to_message())

    def _apply(self, msg: Any) -> bool:
        if isinstance(msg, m.DemoBoundary):
            changed = self.obj.begin(msg)
            if msg.edge == "start":
                self.expected[msg.demo] = 0
            return changed
        changed = self.obj.observe(msg)
        self.expected[msg.demo] = max(self.expected.get(msg.demo, 0), msg.index + 1)
        return changed

    def handle(self, key: str, payload: bytes) -> None:
        msg = m.decode(m.MotionMsg, payload)
        have = self.expected.get(msg.demo, 0)
        if (isinstance(msg, m.MotionEvent) and msg.index > have) or (
                isinstance(msg, m.DemoBoundary) and msg.edge == "end" and msg.motions > have):
            self.catch_up()  # a gap: events were lost on the way (a cut link, a restart)
        changed = self._apply(msg)
        if changed:
            self._changed()
        if isinstance(msg, m.DemoBoundary) and msg.edge == "end":
            with self.ended_cv:
                self.ended.append(msg.demo)
                self.ended_cv.notify_all()

    def handle_query(self, query: zenoh.Query) -> None:
        reply(query, self.obj.net.to_message())

    def failed(self) -> None:
        with self.ended_cv:  # whoever waits for a demonstration's end hears of it at once (a full disk)
            self.ended_cv.notify_all()

    def wait_demo_end(self, demo: str, timeout: float) -> bool:
        """True once the learner has seen ``demo`` end; False after ``timeout``, or as soon as an item raised."""
        errors = self.errors
        with self.ended_cv:
            return self.ended_cv.wait_for(lambda: demo in self.ended or self.errors > errors, timeout) \
                and demo in self.ended
