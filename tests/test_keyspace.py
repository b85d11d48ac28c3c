"""The key-space is declared once (demonet.contract.keyspace): a key added there is a key of the bus, a row of
the wire reference, a rule of the router's access control and a type of the recorder, with no other edit;
docs/wire.md is the declaration's; liveliness names are parsed and formed from their declared forms."""

import re
from pathlib import Path

import pytest

from demonet import acl, messages as m, record, wire
from demonet.bus import Bus, BusConfig, Keys
from demonet.contract.keyspace import (ALIVE_FORMS, KEYSPACE, ROLES, STAGES, AliveName, Identity, Key, KeySpace,
                                       alive_name, parse_alive)
from demonet.testing import free_port

ROOT = Path(__file__).resolve().parent.parent

# one key more, declared as any key is: a gripper's state, put by the robot host, read by the learning host
GRIPPER = Key("gripper", "robot/gripper/<camera>", "put", m.StepEvent, recorded=True,
              note="RELIABLE + BLOCK; the gripper's state", publish=("robot",), subscribe=("learning",))
MORE = KEYSPACE.with_key(GRIPPER, before="alive")


def test_a_key_declared_once_is_a_bus_key_an_acl_rule_a_recorded_type_and_a_row_of_the_wire_docs():
    keys = Keys("c", MORE)
    assert keys.gripper("front") == "demonet/c/robot/gripper/front"
    assert keys.gripper() == "demonet/c/robot/gripper/*"  # every camera's
    assert not hasattr(Keys("c"), "gripper")  # the declared key-space has no such key
    with pytest.raises(ValueError):
        keys.gripper("a/b")

    roles = MORE.roles()
    assert "robot/gripper/<camera>" in roles["robot"]["publish"]
    assert "robot/gripper/<camera>" in roles["learning"]["subscribe"]
    assert "robot/gripper/<camera>" not in str(acl.ROLES)
    rules = acl.access_control("c", ["front", "side"], roles=roles)["rules"]
    put = next(r for r in rules if r["id"] == "robot-publish-ingress")
    assert {"demonet/c/robot/gripper/front", "demonet/c/robot/gripper/side"} <= set(put["key_exprs"])
    assert "`robot/gripper/<camera>`" in acl.markdown_table(roles)

    assert ("robot/gripper/<camera>", m.StepEvent, "StepEvent") in record.key_types(MORE)
    assert record.type_of("demonet/c/robot/gripper/front", MORE) is m.StepEvent
    assert record.type_of("demonet/c/robot/gripper/front") is None

    doc = wire.markdown(MORE)
    row = next(line for line in doc.splitlines() if line.startswith("| `robot/gripper/<camera>` |"))
    assert row.split(" | ")[1:4] == ["put", "`StepEvent`", "—"]
    assert "publish: robot; subscribe: learning" in row
    assert "robot/gripper" not in wire.markdown()
    assert "robot_gripper_camera.json" in wire.schema_files(MORE)
    assert wire.schema("robot/gripper/front", MORE)["title"] == "StepEvent"


def test_a_recorder_on_a_bus_of_that_key_space_records_the_new_key_as_its_type(demonet_endpoint, tmp_path):
    """End to end: a message put on the added key is recorded as JSON of its type and read back as it was."""
    cell = f"ks{free_port()}"
    out = tmp_path / "rec.mcap"
    step = m.StepEvent(robot="arm", index=3, transition="t1")
    with Bus(BusConfig(mode="peer", listen=[demonet_endpoint]), cell=cell, space=MORE) as bus:
        rec = record.Recorder(bus, out, foxglove=False)
        pub = bus.publisher(bus.keys.gripper("front"))
        assert pub.wait_matched(5.0)  # the recorder's subscriber
        pub.put(step)
        assert rec.wait_received(1, timeout=10)
        rec.close()
    got = list(record.read_messages(out, space=MORE))
    assert [(t, m.decode(m.StepEvent, d)) for t, _lt, d in got] == [("robot/gripper/front", step)]
    from mcap.reader import make_reader

    with open(out, "rb") as fh:
        schemas = {s.name for s in make_reader(fh).get_summary().schemas.values()}
    assert schemas == {"demonet.StepEvent"}  # not demonet.Raw: the recorder knew the key's type


def test_docs_wire_md_is_the_declarations():
    doc = (ROOT / "docs" / "wire.md").read_text()
    assert doc == wire.markdown(), "docs/wire.md is out of date: python -m demonet.wire"
    keys_part, forms_part = doc.split("## Keys", 1)[1].split("## Messages", 1)[0].split("**Liveliness names.**")
    row = r"^\| `([^`]+)` \| ([^|]+) \|"
    assert re.findall(row, keys_part, re.M) == [(k.pattern, k.use) for k in KEYSPACE.keys]
    assert [form for form, _kind in re.findall(row, forms_part, re.M)] == [f.form for f in ALIVE_FORMS]


def test_docs_architecture_names_only_declared_keys():
    """docs/architecture.md has no key table of its own: every key of a cell it names is a declared one (or a
    channel the recorder derives)."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    named = set(re.findall(r"demonet/<cell>/([A-Za-z_<>/-]+[A-Za-z>])", text))
    assert named, "the test reads the keys it names"
    for below in named:
        concrete = re.sub(r"<[a-z]+>", "x", below)
        assert KEYSPACE.find(concrete) or concrete.endswith(record.DERIVED) or concrete == "alive", below


def test_the_access_control_is_the_declarations_and_every_role_is_a_router_rule():
    assert acl.ROLES == KEYSPACE.roles()
    assert set(acl.MESSAGES) == set(ROLES)  # every role a key can give has its router messages
    assert {r for roles in acl.ROLES.values() for r in roles} == set(ROLES)
    # the router config shipped is generated from it (and docs/deploy.md shows it: tests/test_acl.py)
    assert (ROOT / "deploy" / "tls" / "router-tls.json5").read_text() == acl.router_config_text()


def test_a_declaration_that_names_an_unknown_identity_or_repeats_a_key_is_refused():
    with pytest.raises(ValueError, match="no declared identity"):
        KEYSPACE.with_key(Key("x", "x", "put", m.StepEvent, publish=("nobody",)))
    with pytest.raises(ValueError, match="two keys"):
        KEYSPACE.with_key(Key("x", "net", "put", m.NetMsg))
    with pytest.raises(ValueError, match="no parameter"):
        Key("x", "x/<colour>", "put", m.StepEvent)
    with pytest.raises(ValueError, match="liveliness"):
        Key("x", "x", "liveliness token", m.StepEvent)
    with pytest.raises(ValueError, match="none of the forms"):
        KeySpace(keys=(), identities=(Identity("h", tokens=("no such!name",)),))


@pytest.mark.parametrize("name, kind, part", [
    ("vision", "stage", {"stage": "vision"}), ("vision-2", "stage", {"stage": "vision", "instance": "2"}),
    ("learner", "stage", {"stage": "learner"}), ("learn-vision", "learn", {"stage": "vision"}),
    ("launch-robot", "launch", {"host": "robot"}), ("launch-vision", "launch", {"host": "vision"}),
    ("hw-bridge", "bridge", {}), ("plan", "command", {"command": "plan"}), ("visionary", "other", {}),
])
def test_liveliness_names_are_read_by_their_declared_forms_and_made_again(name, kind, part):
    got = parse_alive(name)
    assert got == AliveName(name, kind, **part)
    if kind != "other":
        assert alive_name(kind, **part) == name
    assert got.is_stage("vision") == (name in ("vision", "vision-2"))  # not learn's thread, not a prefix


def test_every_identitys_token_and_stage_has_a_form_and_a_bad_name_is_refused():
    for ident in KEYSPACE.identities:
        assert all(parse_alive(t).kind != "other" for t in ident.tokens)
    assert [parse_alive(s).kind for s in STAGES] == ["stage"] * len(STAGES)
    with pytest.raises(ValueError):
        alive_name("learn", stage="nope")
    with pytest.raises(ValueError):
        alive_name("launch")


def test_a_bus_reads_liveliness_names_through_the_declaration(demonet_bus):
    """Tokens on alive/ and insecure/ are read back as names, and a stage runner waits for a stage by its
    structured name (``vision-2`` is a vision; ``learn-vision`` is not a vision stage of the cell)."""
    from demonet.stage import StageRunner

    live = demonet_bus.session.liveliness()
    tokens = [live.declare_token(demonet_bus.keys.alive(n)) for n in ("learn-vision", "vision-2", "launch-h")]
    tokens.append(live.declare_token(demonet_bus.keys.insecure("motion")))
    try:
        assert demonet_bus.wait_alive(["learn-vision", "vision-2", "launch-h"], timeout=5)
        assert demonet_bus.alive() == ["launch-h", "learn-vision", "vision-2"]
        assert demonet_bus.insecure() == ["motion"]
        runner = StageRunner(demonet_bus, object(), token=False)
        assert runner.wait_stage("vision", timeout=5)
    finally:
        for t in tokens:
            t.undeclare()


def test_a_thread_of_learn_catches_up_from_no_one_while_a_stage_of_the_cell_does(demonet_bus):
    """Catching up (a motion stage from the vision's log, a learner from the motion's) is for a stage of the
    cell that may have been restarted, read from its structured name: not for ``learn-motion``, a thread of
    ``demonet learn --connect`` that would otherwise take another vision's demonstrations into its model."""
    from demonet.stage import MotionRunner

    def runner(name, token=True):
        return MotionRunner(demonet_bus, object(), name=name, token=token)

    assert runner("motion").on_its_own and runner("motion-2").on_its_own and runner("mine").on_its_own
    assert not runner("learn-motion").on_its_own
    assert not runner("motion", token=False).on_its_own
