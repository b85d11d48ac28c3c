"""The guard (demonet.runtime.guard): every call the core makes into a stage object, checked against its
stage's declaration. A plugin that raises or returns the wrong type is named; what a protocol may raise
passes; a slow call is named once; everything else reads and writes through."""

import logging

import pytest

from demonet.contract import messages as m
from demonet.contract.interfaces import Implementation, OutsideNet, World
from demonet.domain.petri import PlanningError
from demonet.runtime import guard
from demonet.runtime.guard import Guarded, PluginError, PluginInputError


def impl(stage: str, provides=()) -> Implementation:
    return Implementation("x", lambda o: None, stage=stage, distribution="demonet-x", version="9.9",
                          provides=provides)


def frame() -> m.Frame:
    return m.Frame(camera="front", seq=0, stamp=0.0, width=1, height=1, encoding="bgr8", data=b"\0\0\0")


class Vision:
    def __init__(self, answer):
        self.answer = answer
        self.threshold = 1

    def process(self, f):
        if isinstance(self.answer, Exception):
            raise self.answer
        return self.answer


def test_a_stage_that_raises_is_named_with_its_distribution():
    v = Guarded(Vision(ZeroDivisionError("division by zero")), impl("vision"))
    with pytest.raises(PluginError, match=r"vision 'x' \(demonet-x 9.9\) raised ZeroDivisionError in process"):
        v.process(frame())


def test_a_wrong_return_type_is_named_and_the_right_one_passes():
    with pytest.raises(PluginError, match="returned str from process, not Observations"):
        Guarded(Vision("not observations"), impl("vision")).process(frame())
    obs = m.Observations(camera="front", seq=0, stamp=0.0, objects=[])
    assert Guarded(Vision(obs), impl("vision")).process(frame()) is obs


def test_bad_input_stays_a_value_error_with_the_implementation_named():
    with pytest.raises(PluginInputError, match=r"vision 'x' \(demonet-x 9.9\): no blocks in the picture") as exc:
        Guarded(Vision(ValueError("no blocks in the picture")), impl("vision")).process(frame())
    assert isinstance(exc.value, ValueError)


def test_what_a_protocol_may_raise_passes_unchanged():
    class Planner:
        def plan(self, *a, **k):
            raise PlanningError("p9 is unreachable")

    class Robot:
        def execute_step(self, step):
            raise AssertionError("not called")

        def observe(self):
            raise OutsideNet("the red block is in no place")

    with pytest.raises(PlanningError, match="p9 is unreachable"):
        Guarded(Planner(), impl("planner")).plan(None, {}, {})
    with pytest.raises(OutsideNet, match="in no place"):
        Guarded(Robot(), impl("robot")).observe()


def test_a_slow_call_is_named_once_and_a_patient_one_never(monkeypatch, caplog):
    """Named once a method; a first call (which may warm up: a model loaded, a library imported) only beyond
    the longer ``FIRST_SLOW``."""
    obs = m.Observations(camera="front", seq=0, stamp=0.0, objects=[])
    monkeypatch.setattr(guard, "SLOW", -1.0)  # every call is slower than that
    v = Guarded(Vision(obs), impl("vision"))
    with caplog.at_level(logging.WARNING, logger="demonet.plugins"):
        v.process(frame())
        assert not caplog.records
        v.process(frame())
        v.process(frame())
    assert sum("in process (a stage call should take well under a second)" in r.message for r in caplog.records) == 1
    caplog.clear()
    monkeypatch.setattr(guard, "FIRST_SLOW", -1.0)  # and a first call slower than its limit too
    with caplog.at_level(logging.WARNING, logger="demonet.plugins"):
        Guarded(Vision(obs), impl("vision")).process(frame())
    assert sum("in process (a stage call" in r.message for r in caplog.records) == 1
    assert ("planner", "plan") in guard.PATIENT and ("vision", "process") not in guard.PATIENT


def test_attributes_read_and_write_through_and_capabilities_are_the_declared_ones():
    inner = Vision(None)
    v = Guarded(inner, impl("robot", provides=(World,)))
    assert v.threshold == 1
    v.threshold = 5
    assert inner.threshold == 5 and v.wrapped is inner
    assert v.provides == (World,)
    assert "robot 'x' (demonet-x 9.9)" in repr(v)
