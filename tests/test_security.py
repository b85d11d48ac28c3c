"""Mutual TLS and access control with deploy/tls/: no certificate, no connection; a certificate-holding
host other than the planner's cannot command the robot."""

import subprocess
import sys
import time
from pathlib import Path

import pytest

from demonet.testing import free_port

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(__file__).resolve().parent / "data"
TLS = ROOT / "deploy" / "tls"

ROBOT = """
import sys, time
from demonet import messages as m
from demonet.bus import Bus, BusConfig, reply
with Bus(BusConfig(config_file=sys.argv[1]), cell="sec") as bus:
    inbox = bus.queryable(bus.keys.execute)
    bus.token("robot")
    print("ready", flush=True)
    while True:
        q = inbox.get(timeout=0.1)
        if q is not None:
            reply(q, m.ExecuteReply(ok=True, steps_done=1))
"""

COMMAND = """
import sys
from demonet import messages as m
from demonet.bus import Bus, BusConfig
with Bus(BusConfig(config_file=sys.argv[1]), cell="sec") as bus:
    bus.wait_connected(5)
    ok = bus.wait_alive(["robot"], timeout=5)
    replies = bus.query(bus.keys.execute, m.ExecuteRequest(plan=["t1"]), m.ExecuteReply, timeout=3)
    print("alive" if ok else "no-robot", "commanded" if replies else "refused")
"""


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    out = tmp_path_factory.mktemp("certs")
    res = subprocess.run(["bash", str(TLS / "make-certs.sh"), str(out), "router", "learning", "robot", "intruder"],
                         capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f"openssl could not make the development certificates: {res.stderr.strip()}")
    return out


def configs(pki, tmp, port):
    (tmp / "router.json5").write_text((TLS / "router-tls.json5").read_text().replace("CERTS", str(pki / "router"))
                                      .replace("tls/0.0.0.0:7447", f"tls/127.0.0.1:{port}")
                                      .replace("demonet/default/", "demonet/sec/"))
    for host in ("learning", "robot", "intruder"):
        (tmp / f"{host}.json5").write_text((TLS / "host-tls.json5").read_text().replace("CERTS", str(pki / host))
                                           .replace("HOST", host).replace("tls/ROUTER:7447", f"tls/127.0.0.1:{port}"))


def test_mutual_tls_and_the_acl(demonet_cmd, pki, tmp_path):
    port = free_port()
    configs(pki, tmp_path, port)
    router = subprocess.Popen([*demonet_cmd, "router", "--config", str(tmp_path / "router.json5")],
                              stderr=subprocess.PIPE, text=True)
    robot = None
    try:
        assert "router listening" in router.stderr.readline()
        # no certificate (plain TCP, or TLS without a client certificate): no session
        for ep in (f"tcp/127.0.0.1:{port}", f"tls/127.0.0.1:{port}"):
            res = subprocess.run([*demonet_cmd, "status", "--mode", "client", "--connect", ep, "--cell", "sec"],
                                 capture_output=True, text=True, timeout=60)
            assert res.returncode != 0 and "cannot open a zenoh session" in res.stderr, ep
        robot = subprocess.Popen([sys.executable, "-c", ROBOT, str(tmp_path / "robot.json5")], stdout=subprocess.PIPE,
                                 text=True)
        assert robot.stdout.readline().strip() == "ready"
        out = {}
        for host in ("learning", "intruder"):
            res = subprocess.run([sys.executable, "-c", COMMAND, str(tmp_path / f"{host}.json5")],
                                 capture_output=True, text=True, timeout=60)
            assert res.returncode == 0, res.stderr
            out[host] = res.stdout.split()
        assert out["learning"] == ["alive", "commanded"]      # the planner's host may command the robot
        assert out["intruder"] == ["no-robot", "refused"]     # a certificate the ACL names nowhere: it sees nothing
    finally:
        if robot is not None:
            robot.terminate()
            robot.wait(5)
        router.terminate()
        router.wait(5)


# ------------------------------------------------------------------------------------ a router that proves who it is
def _eku(pem):
    res = subprocess.run(["openssl", "x509", "-in", str(pem), "-noout", "-ext", "extendedKeyUsage,subjectAltName"],
                         capture_output=True, text=True)
    return res.stdout


def test_the_router_certificate_is_apart_from_the_host_certificates(pki):
    router = _eku(pki / "router" / "router.pem")
    assert "TLS Web Server Authentication" in router and "Client Authentication" not in router
    assert "DNS:router" in router and "IP Address:127.0.0.1" in router
    for host in ("learning", "robot", "intruder"):
        text = _eku(pki / host / f"{host}.pem")
        assert "TLS Web Client Authentication" in text and "Server Authentication" not in text, text
        assert "localhost" not in text and "127.0.0.1" not in text, text  # a host's one name is its own
    assert "verify_name_on_connect: true" in (TLS / "host-tls.json5").read_text()


def test_a_host_certificate_cannot_pose_as_the_router(demonet_cmd, pki, tmp_path):
    """A router started with another host's certificate (here the intruder's, from the cell's CA): the hosts,
    verifying the router's name and purpose, do not connect to it."""
    port = free_port()
    configs(pki, tmp_path, port)
    fake = (tmp_path / "router.json5").read_text().replace(str(pki / "router") + "/router", str(pki / "intruder")
                                                             + "/intruder")
    (tmp_path / "fake.json5").write_text(fake)
    router = subprocess.Popen([*demonet_cmd, "router", "--config", str(tmp_path / "fake.json5")],
                              stderr=subprocess.PIPE, text=True)
    try:
        assert "router listening" in router.stderr.readline()
        for host in ("learning", "robot"):
            res = subprocess.run([*demonet_cmd, "status", "--config", str(tmp_path / f"{host}.json5"), "--cell", "sec"],
                                 capture_output=True, text=True, timeout=60)
            assert res.returncode != 0 and "cannot open a zenoh session" in res.stderr, (host, res.stderr)
            assert "Traceback" not in res.stderr
    finally:
        router.terminate()
        router.wait(5)


def test_plain_tcp_beyond_this_host_needs_insecure_and_status_shows_it(demonet_cmd, tmp_path):
    def one_line(res, *words):
        assert res.returncode != 0 and "Traceback" not in res.stderr, res.stderr
        line = [ln for ln in res.stderr.splitlines() if ln.startswith("demonet: error:")]
        assert len(line) == 1 and all(w in line[0] for w in words), res.stderr

    one_line(subprocess.run([*demonet_cmd, "status", "--connect", "tcp/10.255.255.1:7447"], capture_output=True,
                            text=True, timeout=60), "tcp/10.255.255.1:7447", "--insecure")
    one_line(subprocess.run([*demonet_cmd, "router", "--listen", f"tcp/0.0.0.0:{free_port()}"], capture_output=True,
                            text=True, timeout=60), "tcp/0.0.0.0", "--insecure")
    one_line(subprocess.run([*demonet_cmd, "router", "--config", str(ROOT / "deploy" / "zenoh" / "host.json5")],
                            capture_output=True, text=True, timeout=60), "beyond this host")
    port = free_port()
    router = subprocess.Popen([*demonet_cmd, "router", "--listen", f"tcp/0.0.0.0:{port}", "--insecure"],
                              stderr=subprocess.PIPE, text=True)
    stage = None
    try:
        assert "router listening" in router.stderr.readline()
        stage = subprocess.Popen([*demonet_cmd, "run", "planner", "--impl", "bfs", "--cell", "ins", "--mode", "peer",
                                  "--connect", f"tcp/127.0.0.1:{port}", "--listen", f"tcp/0.0.0.0:{free_port()}",
                                  "--insecure"], stderr=subprocess.PIPE, text=True)
        assert "running" in stage.stderr.readline()
        # the stage's token reaches the router after the stage says it runs: wait on it (replies), then ask status
        from demonet.bus import Bus, BusConfig

        with Bus(BusConfig(mode="client", connect=[f"tcp/127.0.0.1:{port}"]), cell="ins") as bus:
            deadline = time.monotonic() + 30
            while "planner" not in bus.insecure(timeout=1.0) and time.monotonic() < deadline:
                pass
        res = subprocess.run([*demonet_cmd, "status", "--connect", f"tcp/127.0.0.1:{port}", "--cell", "ins"],
                             capture_output=True, text=True, timeout=60)
        assert res.returncode == 0, res.stderr
        assert "INSECURE (plain TCP beyond their host, --insecure): planner" in res.stdout, res.stdout
    finally:
        if stage is not None:
            stage.terminate()
            stage.wait(10)
        router.terminate()
        router.wait(5)


# ---------------------------------------------------------------- answers from the right identity; one robot per cell
FORGER = """
import sys
from demonet import messages as m
from demonet.bus import Bus, BusConfig, reply
from demonet.petri import PetriNet
with Bus(BusConfig(connect=[sys.argv[1]], mode="client"), cell=sys.argv[2]) as bus:
    execute, net = bus.queryable(bus.keys.execute), bus.queryable(bus.keys.net)
    bus.token("robot")  # a robot's liveliness, but not its lease
    if sys.argv[3:] == ["lease"]:  # a forger that takes a lease too, after the real holder's
        lease = bus.session.liveliness().declare_token(bus.keys.lease("robot", f"{2**62}-{bus.zid}"))
    forged = PetriNet()
    forged.revision = 10 ** 6
    print("ready", flush=True)
    while True:
        for inbox, msg in ((execute, m.ExecuteReply(ok=True, steps_done=2)), (net, forged.to_message())):
            q = inbox.get(timeout=0.05)
            if q is not None:
                reply(q, msg)
"""


def small_model(where):
    from demonet_kit import paper_cases as pc
    from demonet.learner import PaperLearner

    PaperLearner(where).learn(pc.two_block_exact())
    return where


class LoopbackRouter:
    """``with LoopbackRouter(demonet_cmd) as (endpoint, procs):`` a router on loopback; every process put in
    ``procs`` is stopped at the end, the router last."""

    def __init__(self, demonet_cmd):
        self.endpoint = f"tcp/127.0.0.1:{free_port()}"
        self.procs = [subprocess.Popen([*demonet_cmd, "router", "--listen", self.endpoint], stderr=subprocess.PIPE,
                                       text=True)]

    def __enter__(self):
        assert "router listening" in self.procs[0].stderr.readline()
        return self.endpoint, self.procs

    def __exit__(self, *exc):
        for p in reversed(self.procs):
            p.terminate()
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()


def test_a_forged_robot_and_a_forged_net_are_not_taken(demonet_cmd, tmp_path):
    from demonet import messages as m
    from demonet_kit import paper_cases as pc
    from demonet.bus import Bus, BusConfig

    model = small_model(tmp_path / "model")
    with LoopbackRouter(demonet_cmd) as (router, procs):
        procs.append(subprocess.Popen([sys.executable, "-c", FORGER, router, "idc"], stdout=subprocess.PIPE, text=True))
        assert procs[-1].stdout.readline().strip() == "ready"
        res = subprocess.run([*demonet_cmd, "execute", "t1", "t2", "--connect", router, "--cell", "idc", "--timeout",
                              "5"], capture_output=True, text=True, timeout=60)
        assert res.returncode != 0 and "done: 2 step(s)" not in res.stdout, res.stdout
        assert "refused the answer" in res.stderr and "robot" in res.stderr and "Traceback" not in res.stderr, res.stderr
        # the planner: no learner holds the lease, so the forged net (revision 10^6) is not taken
        procs.append(subprocess.Popen([*demonet_cmd, "run", "planner", "--impl", "bfs", "--model", str(model),
                                       "--connect", router, "--mode", "client", "--cell", "idc"],
                                      stderr=subprocess.PIPE, text=True))
        assert "running" in procs[-1].stderr.readline()
        with Bus(BusConfig(connect=[router], mode="client"), cell="idc") as bus:
            assert bus.wait_alive(["planner"], timeout=30)
            req = m.PlanRequest(initial_marking=pc.TWO_BLOCK["initial"], final_marking=pc.TWO_BLOCK["final"])
            got = bus.query(bus.keys.plan, req, m.PlanReply, timeout=30)
        assert [r.plan for r in got] == [["t1", "t2"]], got  # the model's net, not the forger's empty one


def test_one_robot_per_cell(demonet_cmd, tmp_path):
    from demonet.bus import Bus, BusConfig

    model = small_model(tmp_path / "model")
    with LoopbackRouter(demonet_cmd) as (router, procs):
        procs.append(subprocess.Popen([*demonet_cmd, "run", "robot", "--impl", "hardware", "--model", str(model),
                                       "--connect", router, "--mode", "client", "--cell", "one"],
                                      stderr=subprocess.PIPE, text=True))
        with Bus(BusConfig(connect=[router], mode="client"), cell="one") as bus:
            assert bus.wait_alive(["robot"], timeout=60)
            holder = bus.lease_holder("robot")
        assert holder
        second = small_model(tmp_path / "second")
        res = subprocess.run([*demonet_cmd, "run", "robot", "--impl", "hardware", "--model", str(second), "--connect",
                              router, "--mode", "client", "--cell", "one"], capture_output=True, text=True, timeout=60)
        assert res.returncode == 1 and "Traceback" not in res.stderr, res.stderr
        lines = [ln for ln in res.stderr.splitlines() if ln.startswith("demonet: error:")]
        assert len(lines) == 1 and "has a robot already" in lines[0] and holder[:12] in lines[0], res.stderr
        assert procs[1].poll() is None  # the first robot goes on
        # a lease from before the first robot's shows up later (two halves of a cell joined again, or two started
        # at once): the later robot ends in one line, and a client no longer takes its answers
        with Bus(BusConfig(connect=[router], mode="client"), cell="one") as bus, \
                Bus(BusConfig(connect=[router], mode="client"), cell="one") as client:
            earlier = bus.session.liveliness().declare_token(bus.keys.lease("robot", f"1-{bus.zid}"))
            assert procs[1].wait(30) == 1
            assert client.lease_holder("robot") == bus.zid
            earlier.undeclare()
        err = procs[1].stderr.read()
        lines = [ln for ln in err.splitlines() if ln.startswith("demonet: error:")]
        assert len(lines) == 1 and "lost the cell's robot lease" in lines[0] and "Traceback" not in err, err


# --------------------------------------------------------------------------------- streams owned by their publisher
def test_a_stream_is_its_publishers_and_a_replay_is_a_new_stream():
    from demonet import messages as m
    from demonet.bus import Bus, BusConfig
    from demonet.record import replay
    from demonet.stage import VisionRunner

    v = VisionRunner.__new__(VisionRunner)  # the stream rule alone, without a session
    import collections

    v.playing, v.names, v.ended, v._ack_name, v.foreign, v.stolen = {}, {}, collections.OrderedDict(), "", 0, 0
    v.KEEP, v.ABANDON, v.alive_name = 2000, 5.0, "vision"

    def frame(seq, eos=False):
        return m.Frame(camera="front", seq=seq, stamp=seq / 30, width=0, height=0, encoding="jpeg", data=b"",
                       demo="d", stream="s1", eos=eos)

    assert v._stream(frame(0), "owner") == "d"
    assert v._stream(frame(1000), "thief") is None and v.stolen == 1  # a higher seq from another session: refused
    assert v._stream(frame(1), "owner") == "d"  # the owner's frames go on
    assert v._stream(frame(2, eos=True), "thief") is None and v.stolen == 2
    assert v._stream(frame(2, eos=True), "owner") == "d"
    # a replay: each recorded stream goes out under a fresh id, a new one each time it is played
    with Bus(BusConfig(mode="peer", local=True), cell="rp") as bus:
        seen = bus.subscribe(bus.keys.frames("*"))
        ids = []
        for _ in range(2):
            n = replay(bus, DATA / "2block-exact.mcap", fast=True, keys="frames/")
            got = set()
            for _ in range(n):
                item = seen.get(timeout=30)
                assert item is not None
                got.add(m.decode(m.Frame, item[1]).stream)
            ids.append(got)
    from demonet.record import read_messages

    recorded = {m.decode(m.Frame, d).stream for _t, _lt, d in read_messages(DATA / "2block-exact.mcap", "frames/")}
    assert len(ids[0]) == len(ids[1]) == 1 and ids[0] != ids[1] and not (ids[0] | ids[1]) & recorded


def test_the_planner_takes_the_net_of_the_cells_one_learner_only(demonet_cmd, tmp_path):
    from demonet import messages as m
    from demonet_kit import paper_cases as pc
    from demonet.bus import Bus, BusConfig

    model = small_model(tmp_path / "model")
    with LoopbackRouter(demonet_cmd) as (router, procs):
        procs.append(subprocess.Popen([sys.executable, "-c", FORGER, router, "one"], stdout=subprocess.PIPE, text=True))
        assert procs[-1].stdout.readline().strip() == "ready"  # answers `net` with an empty net of revision 10^6
        for stage, extra in (("learner", ["--impl", "paper", "--model", str(model)]), ("planner", ["--impl", "bfs"])):
            procs.append(subprocess.Popen([*demonet_cmd, "run", stage, *extra, "--connect", router, "--mode", "client",
                                           "--cell", "one"], stderr=subprocess.PIPE, text=True))
        with Bus(BusConfig(connect=[router], mode="client"), cell="one") as bus:
            assert bus.wait_alive(["learner", "planner"], timeout=60)
            req = m.PlanRequest(initial_marking=pc.TWO_BLOCK["initial"], final_marking=pc.TWO_BLOCK["final"])
            for _ in range(60):  # the learner answers `net` once it has caught up (it waits up to 5 s for a motion
                got = bus.query(bus.keys.plan, req, m.PlanReply, timeout=30)  # stage); until then the planner has none
                assert got and (got[0].ok or "no net yet" in got[0].error), got  # and never takes the forger's
                if got[0].ok:
                    break
            assert [r.plan for r in got] == [["t1", "t2"]], got  # the learner's net
            holder = bus.lease_holder("learner")
        second = small_model(tmp_path / "second")
        res = subprocess.run([*demonet_cmd, "run", "learner", "--model", str(second), "--connect", router, "--mode",
                              "client", "--cell", "one"], capture_output=True, text=True, timeout=60)
        lines = [ln for ln in res.stderr.splitlines() if ln.startswith("demonet: error:")]
        assert res.returncode == 1 and len(lines) == 1 and "has a learner already" in lines[0], res.stderr
        assert holder[:12] in lines[0] and "Traceback" not in res.stderr
