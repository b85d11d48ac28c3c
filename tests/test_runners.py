"""The stages' runners (demonet.runtime.runners): wired from their stage's declaration, typed options with one
set of defaults parsed once (a bad value is one line), an end-of-stream frame told apart by its own mark."""

from __future__ import annotations

import pytest

from demonet import messages as m
from demonet.bus import Inbox, Keys
from demonet.contract.keyspace import KEYSPACE
from demonet.interfaces import SPECS, STAGE_SPECS, Budget
from demonet.runtime.runners import (LIMITS, RUNNERS, PlannerOptions, RobotOptions, SourceOptions, StageRunner,
                                     capped, end_of_stream)


class Recorder:
    """A bus that records what a runner declares on it (no session: the wiring alone)."""

    def __init__(self) -> None:
        self.keys = Keys("wiring")
        self.did: dict[str, list[str]] = {"subscribe": [], "answer": [], "publish": [], "lease": []}

    def subscribe(self, key, inbox=None, *, with_source=False):
        self.did["subscribe"].append(key)

    def on_sample(self, key, callback):
        self.did["subscribe"].append(key)

    def queryable(self, key, inbox=None):
        self.did["answer"].append(key)

    def publisher(self, key, *, frames=False, marks=False):
        if key not in self.did["publish"]:
            self.did["publish"].append(key)
        return object()

    def lease(self, role, wait=3.0, on_lost=None):
        self.did["lease"].append(role)

    def on_liveliness(self, key, callback):
        pass

    def watch_lease(self, role):
        from demonet.runtime.bus import LeaseWatch

        return LeaseWatch(self, role)


class Obj:
    live = False


def declared(runner_cls, **kw) -> dict[str, list[str]]:
    bus = Recorder()
    runner_cls(bus, Obj(), **kw).setup()
    return {role: [bus.keys.find(k)[0].name for k in keys] if role != "lease" else keys
            for role, keys in bus.did.items()}


@pytest.mark.parametrize("stage", [s.name for s in STAGE_SPECS])
def test_each_runner_declares_the_keys_and_lease_its_stages_declaration_names(stage):
    spec = SPECS[stage]
    got = declared(RUNNERS[stage])  # a stage of the cell (its token): it holds its stage's lease
    assert got == {"subscribe": list(spec.subscribes), "answer": list(spec.answers),
                   "publish": list(spec.publishes), "lease": [spec.lease] * bool(spec.lease)}


def test_a_thread_of_a_command_holds_no_learner_lease_and_the_robot_always_holds_its_own():
    assert declared(RUNNERS["learner"], token=False)["lease"] == []
    assert declared(RUNNERS["robot"], token=False)["lease"] == ["robot"]


def test_what_a_stage_is_wired_to_is_what_the_access_control_lets_its_host_do():
    """The declaration's keys are the key-space's, and the identity that runs the stage (its token) may do on
    each what the runner does: the router's access control and the runners are one story."""
    roles = {"subscribes": "subscribe", "answers": "answer", "publishes": "publish", "asks": "ask"}
    for spec in STAGE_SPECS:
        host = next(i for i in KEYSPACE.identities if spec.name in i.tokens)
        for field, role in roles.items():
            for name in getattr(spec, field):
                assert host.name in getattr(KEYSPACE[name], role), (spec.name, role, name)
        if spec.lease:
            assert spec.lease in host.leases


def test_a_runner_asks_only_what_its_declaration_says_it_asks(demonet_bus):
    from demonet.stage import MotionRunner

    runner = MotionRunner(demonet_bus, Obj(), token=False)
    assert runner.ask("observation_log", m.ObservationsLog, timeout=0.2) == []  # no vision on this bus
    with pytest.raises(ValueError, match="does not say it asks 'net'"):
        runner.ask("net", m.NetMsg, timeout=0.2)


def test_a_runner_is_its_stages_and_every_stage_has_one():
    assert list(RUNNERS) == [s.name for s in STAGE_SPECS]
    for name, cls in RUNNERS.items():
        assert issubclass(cls, StageRunner) and cls.stage == name
        assert SPECS[name].runner == f"{cls.__module__}:{cls.__name__}"
        assert cls.__module__ == f"demonet.runtime.runners.{name}"  # one module a runner


# ------------------------------------------------------------------------------------------ options
def test_options_are_parsed_once_from_the_command_lines_strings_with_one_set_of_defaults():
    from demonet.commands.common import parse_options

    given = parse_options(["cap_seconds=5", "workers=3", "model_dir=/m", "colour_space=lab"])  # the last two
    opts = PlannerOptions.parse(given)  # are the stage object's: not the runner's
    assert (opts.cap_seconds, opts.workers, opts.cap_states, opts.max_pending) == (5.0, 3, 2_000_000, 16)
    assert PlannerOptions.parse({}) == PlannerOptions() == LIMITS
    assert SourceOptions.parse({"camera": "top"}).window == SourceOptions().window == 8
    assert SourceOptions.parse(parse_options(["camera=2"])).camera == "2"  # a name, though it reads as a number
    assert RobotOptions.parse({"planner": "bfs", "max_replans": "2"}) == RobotOptions(planner="bfs", max_replans=2)


@pytest.mark.parametrize("bad, line", [({"workers": "many"}, "option workers='many': expected an integer"),
                                       ({"workers": 0}, "option workers=0: expected an integer >= 1"),
                                       ({"cap_seconds": "fast"}, "option cap_seconds='fast': expected a number"),
                                       ({"cap_plans": -1}, "option cap_plans=-1: expected an integer >= 1")])
def test_a_bad_option_is_one_line_naming_it(bad, line):
    with pytest.raises(ValueError) as err:
        PlannerOptions.parse(bad)
    assert str(err.value).startswith(line) and "\n" not in str(err.value)


def test_a_runner_built_in_code_changes_its_options_checked_as_parsed_ones_are(demonet_bus):
    from demonet.stage import SourceRunner

    runner = SourceRunner(demonet_bus, Obj(), token=False, camera="top")
    assert runner.options == SourceOptions(camera="top") and runner.camera == "top" and runner.window == 8
    with pytest.raises(TypeError, match="no option 'windw'"):
        SourceRunner(demonet_bus, Obj(), token=False, windw=4)
    with pytest.raises(ValueError, match="option window=0"):
        SourceRunner(demonet_bus, Obj(), token=False, window=0)


def test_demonet_run_says_a_bad_option_in_one_line_before_it_opens_a_session(capsys):
    from demonet.cli import main

    assert main(["run", "planner", "--impl", "bfs", "--option", "workers=many"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["demonet: error: option workers='many': expected an integer, got str"]


def test_the_planners_caps_are_the_hosts_a_request_never_raises_them():
    caps = PlannerOptions(cap_seconds=2.0, cap_states=10, cap_plans=3).caps
    got = capped(Budget(max_states=10 ** 9, max_seconds=1e9, max_plans=10 ** 9), caps)
    assert (got.max_states, got.max_seconds, got.max_plans) == (10, 2.0, 3)
    low = capped(Budget(max_states=5, max_seconds=1.0, max_plans=1), caps)
    assert (low.max_states, low.max_seconds, low.max_plans) == (5, 1.0, 1)  # less than the caps: as asked


def test_the_planner_stage_plans_within_its_options_caps(demonet_bus):
    from demonet.stage import PlannerRunner

    class Spy:
        def plan(self, net, initial, final, budget):
            self.budget = budget
            return m.PlanReply(ok=True)

    spy = Spy()
    runner = PlannerRunner(demonet_bus, spy, net=object(), token=False, options=PlannerOptions.parse(
        {"cap_states": "100", "cap_seconds": "1.5"}))
    runner._fetch_net = lambda: None  # no learner on this bus: the net it was given
    runner._plan(m.PlanRequest(initial_marking={"p1": 1}, final_marking={"p2": 1}, max_states=10 ** 9,
                               max_seconds=1e9, max_plans=2))
    assert (spy.budget.max_states, spy.budget.max_seconds, spy.budget.max_plans) == (100, 1.5, 2)
    runner.stop()


# ------------------------------------------------------------------------------------ end of stream
def frame(seq: int, data: bytes, eos: bool = False) -> tuple[str, bytes, str]:
    msg = m.Frame(camera="front", seq=seq, stamp=0.0, width=1, height=1, encoding="jpeg", data=data, eos=eos)
    return ("demonet/c/frames/front", m.encode(msg), "")


def test_the_vision_ring_keeps_an_end_of_stream_frame_by_its_mark_not_its_size():
    """A tiny frame is no end of stream, and an end of stream is one whatever its size: the ring drops the
    oldest frames, never the mark."""
    ring = Inbox(ring=2, precious=end_of_stream)
    small, mark, big_mark = frame(0, b"x" * 10), frame(1, b"", eos=True), frame(2, b"y" * 4096, eos=True)
    assert not end_of_stream(small) and end_of_stream(mark) and end_of_stream(big_mark)
    assert not end_of_stream(("k", b"\x93not a frame", ""))
    for item in (small, mark, frame(3, b"z" * 10), big_mark, frame(4, b"w" * 5000)):
        ring.put(item)
    kept = [ring.get(timeout=0) for _ in range(len(ring))]
    assert kept == [mark, big_mark]  # two marks in a ring of two: every plain frame dropped, small or not


def test_a_launch_file_with_a_bad_option_is_refused_in_one_line_when_it_is_read(tmp_path):
    from demonet.launch import LaunchError, load_launch

    good = tmp_path / "good.yaml"
    good.write_text("stages:\n  - {stage: planner, impl: bfs, options: {cap_seconds: 5, workers: 3}}\n")
    assert load_launch(good)["stages"][0]["options"] == {"cap_seconds": 5, "workers": 3}
    bad = tmp_path / "bad.yaml"
    bad.write_text("stages:\n  - {stage: planner, impl: bfs, name: planner-2, options: {workers: many}}\n")
    with pytest.raises(LaunchError) as err:
        load_launch(bad)
    assert str(err.value) == f"{bad}: stage 1 (planner-2): option workers='many': expected an integer, got str"


def test_demonet_run_gives_a_runner_its_parsed_options_and_what_it_builds_from_them(tmp_path):
    from demonet.plugins import manager
    from demonet.stage import PlannerRunner, RobotRunner

    got = RobotRunner.host_options(impl="any", model=str(tmp_path), options={"planner": "bfs", "max_replans": 1,
                                                                             "model_dir": str(tmp_path)},
                                   stages=manager())
    assert got["options"] == RobotOptions(planner="bfs", max_replans=1) and got["model_dir"] == str(tmp_path)
    assert type(got["planner"].wrapped) is type(manager().create("planner", "bfs", {}).wrapped)  # the option's
    assert "net" not in got  # no model.json in the folder: it answers "no model"
    got = PlannerRunner.host_options(impl="bfs", model=None, options={"max_pending": 0}, stages=manager())
    assert got == {"options": PlannerOptions(max_pending=0), "planner_name": "bfs"}
