"""The motion stage's runner: observations in; demonstration boundaries and motion events out, logged first."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import zenoh

from demonet.contract import messages as m
from demonet.runtime.bus import Bus, reply
from demonet.domain.motionlog import MotionLogFile, Record
from .base import StageRunner

log = logging.getLogger("demonet.stage")


class MotionRunner(StageRunner):
    """Observations in; demo boundaries and motion events (with their kind) out.

    Everything it sends is in its log first (:mod:`demonet.domain.motionlog`, ``motions.log`` in the model folder),
    with the observation it came from; a restarted motion stage rebuilds from it what it had (the motion
    numbers of each demonstration, which observations it has turned into messages), asks the vision stage
    for what it reported meanwhile (``observations/log``) and goes on: an observation seen again (a stream
    sent again, or caught up twice) is not turned into a message again."""

    stage = "motion"

    LOG = "motions.log"

    def __init__(self, bus: Bus, obj: Any, *, model_dir: str | None = None, **kw: Any):
        """``model_dir``: where its log is kept (None: nowhere, a thread that starts afresh)."""
        self.model_dir = Path(model_dir) if model_dir else None
        self.file = MotionLogFile(self.model_dir / self.LOG) if self.model_dir is not None else None
        self.records: list[Any] = list(self.file.records) if self.file is not None else []
        self.counts: dict[str, int] = {}
        self.done: set[tuple[str, int]] = set()
        for r in self.records:
            msg = r.message
            if r.seq >= 0:
                self.done.add((r.demo, r.seq))
            if isinstance(msg, m.MotionEvent):
                self.counts[msg.demo] = max(self.counts.get(msg.demo, 0), msg.index + 1)
        super().__init__(bus, obj, **kw)

    @property
    def log(self) -> list[Any]:
        """Every motion message sent, in order."""
        return [r.message for r in self.records]

    @classmethod
    def wiring(cls, *, impl: str, model: str | None, options: Any, stages: Any) -> dict[str, Any]:
        return {"model_dir": model} if model else {}

    def wire(self) -> None:
        self.pub = self.pubs["motions"]

    def run(self) -> None:
        """First what the vision reported while this stage was not there (a stage of its own, restarted,
        may have missed some; in order, before anything that arrives now), then the loop."""
        try:
            if self.on_its_own and self.wait_stage("vision", timeout=5.0):
                for _ in range(3):
                    if self.stop_event.is_set() or self.catch_up(timeout=1.0):
                        break
            super().run()
        finally:
            if self.file is not None:
                self.file.close()

    def catch_up(self, timeout: float = 2.0) -> bool:
        logs = self.ask("observation_log", m.ObservationsLog, timeout=timeout)
        if not logs:
            return False
        for obs in max(logs, key=lambda lg: len(lg.observations)).observations:
            self._observe(obs)
        return True

    def _send(self, msg: Any, obs: m.Observations) -> None:
        """Log (first, so that what was sent can always be recovered), then publish."""
        rec = Record(obs.demo, obs.seq, msg)
        if self.file is not None:
            self.file.append(rec)
        self.records.append(rec)
        self.pub.put(msg)

    def handle_query(self, query: zenoh.Query) -> None:
        reply(query, m.MotionLog(messages=self.log))

    def handle(self, key: str, payload: bytes) -> None:
        self._observe(m.decode(m.Observations, payload))

    def _observe(self, obs: m.Observations) -> None:
        if obs.initial is None and obs.segment is None and not obs.eos:
            return
        if (obs.demo, obs.seq) in self.done:
            return  # already turned into messages (seen again: a stream sent again, or a catch-up)
        self.done.add((obs.demo, obs.seq))
        if obs.initial is not None:
            self.counts[obs.demo] = 0
            self._send(m.DemoBoundary(demo=obs.demo, edge="start", states=obs.initial), obs)
        if obs.segment is not None:
            index = self.counts.get(obs.demo, 0)
            self.counts[obs.demo] = index + 1
            event = self.obj.identify(obs.segment, obs.demo, index)
            if self.model_dir is not None:
                self.obj.save(self.model_dir)
            self._send(event, obs)
        if obs.eos:
            self._send(m.DemoBoundary(demo=obs.demo, edge="end", motions=self.counts.get(obs.demo, 0)), obs)
