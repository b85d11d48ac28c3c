"""The bus (demonet.runtime.bus): one zenoh session bound to a cell, on loopback, real zenoh. Typed puts
and their sources, queries with ok, error, malformed and refused replies, bounded inboxes, liveliness
tokens as they come and go, key checks, and a session closed once."""

import threading

import pytest
import zenoh

from demonet.contract import messages as m
from demonet.runtime.bus import Bus, BusConfig, Inbox, check_key, reply, reply_error
from demonet.tools.testing import free_port


def motion(i: int) -> m.MotionEvent:
    return m.MotionEvent(demo="d", index=i, object="red", kind="k0",
                         changes=[m.ObjectChange("red", m.State("L", "none"), m.State("C", "none"))])


@pytest.fixture
def pair():
    """Two sessions of one cell: a listening peer and one that connects to it."""
    ep = f"tcp/127.0.0.1:{free_port()}"
    cell = f"bus{free_port()}"
    with Bus(BusConfig(mode="peer", listen=[ep]), cell=cell) as a, Bus(BusConfig(connect=[ep]), cell=cell) as b:
        assert b.wait_connected(10)
        yield a, b


def test_a_typed_put_arrives_decoded_with_the_session_that_sent_it(pair):
    a, b = pair
    inbox = a.subscribe(a.keys.motions, with_source=True)
    pub = b.publisher(b.keys.motions)
    assert pub.wait_matched(10)
    for i in range(3):
        pub.put(motion(i))
    got = [inbox.get(10) for _ in range(3)]
    assert all(g is not None for g in got)
    assert [m.decode(m.MotionEvent, payload).index for _, payload, _ in got] == [0, 1, 2]
    assert {src for _, _, src in got} == {b.zid} and {key for key, _, _ in got} == {a.keys.motions}


def test_a_query_gets_ok_replies_decoded_and_error_malformed_and_refused_ones_apart(pair):
    a, b = pair
    queries = a.queryable(a.keys.plan)
    answers = [lambda q: reply(q, m.PlanReply(ok=True, plan=["t1", "t2"])),
               lambda q: reply_error(q, "no plan: p9 is unreachable"),
               lambda q: (q.reply(q.key_expr, b"\x01not msgpack of a PlanReply"), q.drop())]

    def serve():
        for answer in answers:
            item = queries.get(10)
            assert item is not None
            assert m.decode(m.PlanRequest, item.payload.to_bytes()).final_marking == {"p4": 1}
            answer(item)

    t = threading.Thread(target=serve)
    t.start()
    ask = m.PlanRequest(initial_marking={"p1": 1}, final_marking={"p4": 1})
    assert b.wait_queryable(b.keys.plan, 10)  # else the first query may go out before b knows of a's queryable
    ok, errors = b.query_replies(b.keys.plan, ask, m.PlanReply, timeout=10)
    assert [r.plan for r in ok] == [["t1", "t2"]] and errors == []
    ok, errors = b.query_replies(b.keys.plan, ask, m.PlanReply, timeout=10)
    assert ok == [] and errors == ["no plan: p9 is unreachable"]
    ok, errors = b.query_replies(b.keys.plan, ask, m.PlanReply, timeout=10)
    assert ok == [] and len(errors) == 1 and errors[0].startswith("not a valid PlanReply")
    t.join(10)
    # a reply from a session the asker does not accept is dropped and counted, whatever it says
    threading.Thread(target=lambda: reply(queries.get(10), m.PlanReply(ok=True, plan=["t9"]))).start()
    ok, errors = b.query_replies(b.keys.plan, ask, m.PlanReply, timeout=10, accept=lambda zid: zid != a.zid)
    assert ok == [] and errors == [] and b.refused_replies == 1 and b.refused_from == {a.zid}


def test_a_token_is_seen_as_it_comes_and_goes(pair):
    a, b = pair
    assert "learner" not in a.alive(timeout=0.5)
    b.token("learner")
    assert a.wait_alive(["learner"], timeout=10)
    assert "learner" in a.alive(timeout=2)
    gone = threading.Event()
    a.on_liveliness(a.keys.alive("learner"), lambda s: gone.set() if s.kind == zenoh.SampleKind.DELETE else None)
    b.release(b._resources[-1])  # the token: undeclared, as when its stage ends
    assert gone.wait(10)
    assert "learner" not in a.alive(timeout=1)


def test_an_inbox_is_bounded_and_counts_what_it_drops():
    inbox = Inbox(limit=5)
    for i in range(8):
        inbox.put(("k", bytes([i])))
    assert len(inbox) == 5 and inbox.overflowed == 3
    assert [inbox.get(0)[1] for _ in range(5)] == [bytes([i]) for i in range(5)]  # the first ones kept, in order
    ring = Inbox(ring=3, precious=lambda item: item[1] == b"eos")
    for item in (b"eos", b"1", b"2", b"3", b"4"):
        ring.put(("k", item))
    assert [ring.get(0)[1] for _ in range(3)] == [b"eos", b"3", b"4"]
    assert ring.get(0.01) is None and inbox.get(0.01) is None


@pytest.mark.parametrize("key, why", [("demonet/c/frames//front", "empty"), ("demonet/c/*", "wildcard"),
                                      ("demonet/c/" + "x" * 5000, "long"), ("", "empty")])
def test_a_key_that_is_no_exact_key_is_refused_in_one_line(key, why):
    with pytest.raises(ValueError) as exc:
        check_key(key)
    assert "\n" not in str(exc.value)
    assert check_key("demonet/c/frames/*", wildcards=True) == "demonet/c/frames/*"


def test_waiting_for_a_queryable_sees_it_declared_and_times_out_without_one(pair):
    a, b = pair
    assert not b.wait_queryable(b.keys.plan, 0.3)
    a.queryable(a.keys.plan)
    assert b.wait_queryable(b.keys.plan, 10)


def test_a_lease_held_is_lost_to_an_earlier_holder_seen_later(pair):
    a, b = pair
    lost = []
    got = threading.Event()
    b.lease("robot", on_lost=lambda why: (lost.append(why), got.set()))
    seen = threading.Event()
    a.on_liveliness(a.keys.lease("robot"), lambda s: b.zid in str(s.key_expr) and seen.set())
    assert seen.wait(10) and a.lease_holder("robot", timeout=2) == b.zid
    # a's lease from before b's (two halves of a cell joined again): b hears of it and gives way
    earlier = a.session.liveliness().declare_token(a.keys.lease("robot", f"{1}-{a.zid}"))  # kept: a dropped one goes
    assert got.wait(10)
    assert len(lost) == 1 and "lost the cell's robot lease" in lost[0] and a.zid[:12] in lost[0]
    assert b.lease_holder("robot", timeout=2) == a.zid  # the earlier one is the one clients take
    with pytest.raises(Exception) as exc:  # and one taking it after both is refused as before
        b.lease("robot", wait=0.3)
    assert "has a robot already" in str(exc.value)
    earlier.undeclare()


def test_a_bus_closes_once_and_every_declaration_with_it(demonet_endpoint):
    bus = Bus(BusConfig(mode="peer", listen=[demonet_endpoint]), cell="closing")
    bus.subscribe(bus.keys.motions)
    bus.queryable(bus.keys.plan)
    bus.token("planner")
    assert len(bus._resources) == 3
    bus.close()
    bus.close()  # a second close is nothing
    assert bus._resources == [] and bus._closed
