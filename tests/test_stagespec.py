"""Each stage is declared once (demonet.interfaces.STAGE_SPECS): its protocol, hook, runner, the types its
methods return and which may take long; the tables the core used to keep beside each other come from it."""

import inspect

import pytest

from demonet import guard, hookspecs, interfaces, launch, stage
from demonet.contract.stages import Method, StageSpec, patient, returns
from demonet.interfaces import PROTOCOLS, SPECS, STAGE_SPECS, STAGES


def test_the_stages_protocols_runners_and_guard_tables_come_from_the_declarations():
    assert STAGES == tuple(s.name for s in STAGE_SPECS) == launch.STAGE_NAMES
    assert PROTOCOLS == {s.name: s.protocol for s in STAGE_SPECS}
    assert list(stage.RUNNERS) == list(STAGES)
    for s in STAGE_SPECS:
        assert stage.RUNNERS[s.name].stage == s.name, s.runner  # the runner is the stage's own
        assert issubclass(stage.RUNNERS[s.name], stage.StageRunner)
    assert guard.RETURNS == returns(STAGE_SPECS) and guard.PATIENT == patient(STAGE_SPECS)
    assert guard.RETURNS["planner"]["plan"] is interfaces.PlanReply and ("planner", "plan") in guard.PATIENT
    assert ("vision", "process") not in guard.PATIENT


def test_every_declared_stage_has_its_hook_specification_and_every_implementations_hook_a_stage():
    specs = {name for name, fn in inspect.getmembers(hookspecs, inspect.isfunction)
             if getattr(fn, "demonet_spec", None) is not None}
    declared = {s.hook for s in STAGE_SPECS}
    assert declared <= specs
    assert {h for h in specs if h.endswith("_implementations")} == declared


def test_every_method_the_core_checks_is_one_of_its_stages_protocol():
    for s in STAGE_SPECS:
        for method in s.methods:
            assert callable(getattr(s.protocol, method.name, None)), (s.name, method.name)


def test_a_method_declared_patient_or_typed_is_checked_so(caplog):
    """The declaration is what the guard does: a vision whose process returns the wrong type is named."""
    from demonet.guard import Guarded, PluginError

    class Bad:
        def process(self, frame):
            return {"not": "observations"}

    impl = interfaces.Implementation(name="bad", stage="vision", factory=lambda o: Bad(), distribution="t",
                                     version="0")
    with pytest.raises(PluginError, match="returned dict from process, not Observations"):
        Guarded(Bad(), impl).process(None)


def test_a_stage_spec_names_its_hook_and_loads_its_runner():
    spec = StageSpec("planner", interfaces.Planner, "demonet.stage:PlannerRunner", (Method("plan", patient=True),))
    assert spec.hook == "demonet_planner_implementations"
    assert spec.load_runner() is stage.PlannerRunner
    assert returns((spec,)) == {"planner": {"plan": None}} and patient((spec,)) == {("planner", "plan")}
    assert SPECS["robot"].protocol is interfaces.Robot
