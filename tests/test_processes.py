"""Stages as separate processes over a `demonet router` on loopback (real zenoh, no mocks)."""

import signal
import subprocess
import sys
import threading
import time

import pytest
import zenoh

from demonet import messages as m
from demonet_kit import paper_cases as pc
from demonet.bus import Bus, BusConfig
from demonet.testing import free_port


def spawn(cmd, *args):
    return subprocess.Popen([*cmd, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.fixture
def router(demonet_cmd):
    ep = f"tcp/127.0.0.1:{free_port()}"
    proc = spawn(demonet_cmd, "router", "--listen", ep)
    yield ep
    proc.terminate()
    proc.wait(5)


@pytest.fixture
def cell():
    return f"c{free_port()}"


def stage(demonet_cmd, router, cell, *args):
    return spawn(demonet_cmd, "run", *args, "--connect", router, "--cell", cell)


def stop_all(*procs):
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(5)
        except subprocess.TimeoutExpired:
            p.kill()


def plan_query(bus, initial, final, timeout=5.0):
    replies = bus.query(bus.keys.plan, m.PlanRequest(initial_marking=initial, final_marking=final),
                        m.PlanReply, timeout=timeout)
    return replies[0] if replies else None


def test_learner_and_planner_processes_exchange_typed_messages(demonet_cmd, router, cell, tmp_path):
    learner = stage(demonet_cmd, router, cell, "learner", "--model", str(tmp_path / "model"))
    planner = stage(demonet_cmd, router, cell, "planner", "--impl", "bfs")
    try:
        with Bus(BusConfig(connect=[router]), cell=cell) as bus:
            assert bus.wait_alive(["learner", "planner"], timeout=15), bus.alive()
            nets = bus.subscribe(bus.keys.net)  # the learner's net as it changes (before the motions go out)
            pub = bus.publisher(bus.keys.motions)
            for msg in pc.two_block_exact():
                pub.put(msg)
            places = 0
            while places < 5:  # the learner has learned the demonstration: the planner asks it for that net
                item = nets.get(timeout=15)
                assert item is not None, f"no net of 5 places from the learner (the last had {places})"
                places = len(m.decode(m.NetMsg, item[1]).places)
            reply = plan_query(bus, pc.TWO_BLOCK["initial"], pc.TWO_BLOCK["final"], timeout=30)
            assert reply is not None and reply.ok, reply
            assert reply.plan == ["t1", "t2"] and reply.planner == "bfs"
            assert (tmp_path / "model" / "model.json").exists()
    finally:
        stop_all(learner, planner)


def test_a_killed_stage_disappears_from_status(demonet_cmd, router, cell):
    learner = stage(demonet_cmd, router, cell, "learner")
    try:
        with Bus(BusConfig(connect=[router]), cell=cell) as bus:
            assert bus.wait_alive(["learner"], timeout=15)
            out = subprocess.run([*demonet_cmd, "status", "--connect", router, "--cell", cell],
                                 capture_output=True, text=True, timeout=20)
            assert "learner" in out.stdout
            gone = threading.Event()  # the router drops a killed session's token: a liveliness DELETE

            def on_token(sample):
                if sample.kind == zenoh.SampleKind.DELETE and bus.keys.alive_name(str(sample.key_expr)) == "learner":
                    gone.set()

            watch = bus.session.liveliness().declare_subscriber(bus.keys.alive(), on_token)
            learner.kill()
            learner.wait(5)
            assert gone.wait(10) or "learner" not in bus.alive(), "the killed learner's token stayed"
            watch.undeclare()
            out = subprocess.run([*demonet_cmd, "status", "--connect", router, "--cell", cell],
                                 capture_output=True, text=True, timeout=20)
            assert "learner" not in out.stdout and "no stage alive" in out.stdout
    finally:
        stop_all(learner)


def test_malformed_payloads_are_dropped_and_the_stage_answers_the_next_message(demonet_cmd, router, cell, tmp_path):
    from demonet.learner import PaperLearner

    lr = PaperLearner(tmp_path / "m")
    lr.learn(pc.two_block_exact())
    planner = stage(demonet_cmd, router, cell, "planner", "--impl", "astar", "--model", str(tmp_path / "m"))
    learner = stage(demonet_cmd, router, cell, "learner", "--model", str(tmp_path / "m"))
    try:
        with Bus(BusConfig(connect=[router]), cell=cell) as bus:
            assert bus.wait_alive(["planner", "learner"], timeout=15)
            motions = bus.publisher(bus.keys.motions)
            for junk in (b"", b"\x00\xff garbage", m.encode(m.PlanRequest(initial_marking={}, final_marking={})),
                         m.encode(m.NetMsg(revision=1, places=[], transitions=[]))[:-3]):
                motions.put_bytes(junk)
                bus.session.put(bus.keys.net, junk)
                list(bus.session.get(bus.keys.plan, payload=junk, timeout=3))
            reply = plan_query(bus, pc.TWO_BLOCK["initial"], pc.TWO_BLOCK["final"])
            assert reply is not None and reply.ok and reply.plan == ["t1", "t2"]
            nets = bus.query(bus.keys.net, None, m.NetMsg, timeout=5)
            assert nets and len(nets[0].places) == 5
            assert planner.poll() is None and learner.poll() is None
    finally:
        stop_all(planner, learner)


def test_sigterm_stops_a_stage_cleanly_within_two_seconds(demonet_cmd, router, cell):
    planner = stage(demonet_cmd, router, cell, "planner", "--impl", "dfs-tree")
    with Bus(BusConfig(connect=[router]), cell=cell) as bus:
        assert bus.wait_alive(["planner"], timeout=15)
    planner.send_signal(signal.SIGTERM)
    code = planner.wait(timeout=2.0)  # raises if it is still running after 2 s
    err = planner.stderr.read()
    assert code == 0 and "Traceback" not in err, err
    with Bus(BusConfig(connect=[router]), cell=cell) as bus:
        assert "planner" not in bus.alive()  # its liveliness token went with it


def test_unknown_implementation_lists_the_installed_ones(demonet_cmd):
    out = subprocess.run([*demonet_cmd, "run", "planner", "--impl", "nosuch"], capture_output=True, text=True,
                         timeout=30)
    assert out.returncode != 0
    assert "installed planners: astar, bfs, cost, dfs-tree" in out.stderr  # cost: examples/planner_cost
    assert "Traceback" not in out.stderr


def test_plugins_lists_the_five_plugin_distributions(demonet_cmd):
    out = subprocess.run([*demonet_cmd, "plugins"], capture_output=True, text=True, timeout=30)
    for dist in ("demonet-vision-som", "demonet-motion-dmp-ap", "demonet-planner-reach",
                 "demonet-robot-dmcontrol", "demonet-robot-hardware"):
        assert dist in out.stdout


def test_the_launcher_exits_non_zero_when_it_gives_up_on_a_stage(demonet_cmd, tmp_path):
    """A learner that crash-loops on a damaged model.json: the launcher gives up, stops the rest, and exits 1,
    so that systemd's Restart=on-failure restarts the host (it used to keep running and exit 0)."""
    import json
    import re

    model = tmp_path / "model"
    model.mkdir()
    (model / "model.json").write_text("{damaged")
    router = f"tcp/127.0.0.1:{free_port()}"
    doc = {"cell": "giveup", "router": {"listen": [router]}, "bus": {"connect": [router]}, "model": str(model),
           "restart": {"max": 2, "window": 60, "backoff": 0.05},
           "stages": [{"stage": "learner", "impl": "paper"}, {"stage": "planner", "impl": "bfs"}]}
    (tmp_path / "cell.yaml").write_text(json.dumps(doc))
    res = subprocess.run([*demonet_cmd, "launch", str(tmp_path / "cell.yaml")], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 1, res.stderr[-2000:]
    assert "giving up" in res.stderr
    # the service manager starts it again (here with the model mended): `status` says what was given up on
    (model / "model.json").unlink()
    again = subprocess.Popen([*demonet_cmd, "launch", str(tmp_path / "cell.yaml")], stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        with Bus(BusConfig(connect=[router]), cell="giveup") as bus:
            assert bus.wait_alive(["learner", "planner", "launch-cell"], timeout=60)  # its token: status is up
            got = bus.query(bus.keys.launch("*"), None, m.LaunchStatus, timeout=10)
            assert got and got[0].host == "cell"
        out = subprocess.run([*demonet_cmd, "status", "--connect", router, "--cell", "giveup", "--json"],
                             capture_output=True, text=True, timeout=60)
    finally:
        again.terminate()
        again.wait(15)
    doc = json.loads(out.stdout)
    gave_up = re.search(r"launch: (\w+) exited .* giving up", res.stderr).group(1)  # learner or planner: both
    assert [g["stage"] for g in doc["given_up"]] == [gave_up] and "given up" in doc["given_up"][0]["message"]
    assert {s["name"]: s["state"] for s in doc["launches"][0]["stages"]} == {"router": "running",
                                                                             "learner": "running",
                                                                             "planner": "running"}


def shuffle_net(places=6):
    """Tokens passed round a ring of places: with many tokens, far more markings than any budget."""
    from demonet.messages import State
    from demonet.petri import PetriNet

    net = PetriNet()
    ids = [net.place_for(State(f"L{i}", "none"))[0].id for i in range(places)]
    for i in range(places):
        net.add_transition(f"pass{i}", {ids[i]: 1}, {ids[(i + 1) % places]: 1}, f"pass {i}")
    return net, ids


def test_the_planner_host_caps_budgets_and_answers_while_a_long_search_runs(demonet_cmd, router, cell, tmp_path):
    """Limits are the server's: a request asking 10^9 s and 10^12 states gets the host's cap (2 s here), a
    marking of 10^18 tokens is refused, and a small request sent while the long one runs is answered first."""
    import threading

    from demonet.model import Model

    net, ids = shuffle_net()
    Model(net=net).save(tmp_path / "m")
    planner = stage(demonet_cmd, router, cell, "planner", "--impl", "bfs", "--model", str(tmp_path / "m"),
                    "--option", "cap_seconds=2")
    try:
        with Bus(BusConfig(connect=[router]), cell=cell) as bus:
            assert bus.wait_alive(["planner"], timeout=30)
            huge = bus.query(bus.keys.plan, m.PlanRequest(initial_marking={ids[0]: 10**18},
                                                          final_marking={ids[1]: 10**18}), m.PlanReply, timeout=10)
            assert huge and not huge[0].ok and "refused" in huge[0].error and "tokens a place" in huge[0].error
            done, replies = [], {}
            # sent in this order on one session, so the planner host gets the long one first
            handlers = {name: bus.session.get(bus.keys.plan, payload=m.encode(req), timeout=60) for name, req in (
                ("long", m.PlanRequest(initial_marking={ids[0]: 200}, final_marking={ids[1]: 201}, max_seconds=1e9,
                                       max_states=10**12)),
                ("small", m.PlanRequest(initial_marking={ids[0]: 1}, final_marking={ids[1]: 1})))}

            def read(name):
                replies[name] = [m.decode(m.PlanReply, r.ok.payload.to_bytes()) for r in handlers[name] if r.ok]
                done.append(name)

            threads = [threading.Thread(target=read, args=(name,)) for name in handlers]
            for t in threads:
                t.start()
            for t in threads:
                t.join(60)
    finally:
        stop_all(planner)
    assert done == ["small", "long"], done  # the small one was answered while the long one searched
    assert replies["small"][0].ok and replies["small"][0].plan == ["t1"]
    assert not replies["long"][0].ok and "time budget of 2 s" in replies["long"][0].error, replies["long"][0]


SIGNAL_WHILE_WAITING = """
import os, signal, threading
from demonet.commands.common import catch_signals
stop = threading.Event()
catch_signals(stop)
with stop._cond:  # the main thread inside the event's lock, as it is for a moment in every stop.wait(...)
    os.kill(os.getpid(), signal.SIGTERM)
    for _ in range(1000):  # (the handler runs between these bytecodes)
        pass
assert stop.wait(10), "the signal never set stop"
print("stopped")
"""


def test_a_signal_landing_while_the_main_thread_waits_on_stop_stops_it_and_never_hangs():
    """SIGTERM's handler takes no lock: the event's lock is held by the main thread for a moment in every
    wait on it, and a handler that set the event itself hung there for good (a router that never exited)."""
    res = subprocess.run([sys.executable, "-c", SIGNAL_WHILE_WAITING], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0 and "stopped" in res.stdout, res.stderr
