"""A cell on three hosts: network namespaces joined by veth pairs (perception | learning+router | robot).

The hosts' stages are zenoh *clients* of the router: the hosts reach each other only through the
learning host (no IP forwarding), and peers would try to mesh with each other directly.

perception (10.210.N.1) --veth-- learning (10.210.N.2, 10.210.M.2, the router) --veth-- robot (10.210.M.1)

Needs root and `ip netns` (CI runs as root here); skipped with the reason otherwise.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from demonet_kit import paper_cases as pc

DATA = Path(__file__).parent / "data"
EXE = str(Path(sys.executable).parent / "demonet")
PORT = 7447


def sh(*cmd: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(list(cmd), capture_output=True, text=True, check=check)


def netns_available() -> str:
    if os.geteuid() != 0:
        return "network namespaces need root"
    name = f"dnprobe{os.getpid()}"
    res = sh("ip", "netns", "add", name, check=False)
    if res.returncode != 0:
        return f"cannot create a network namespace: {res.stderr.strip()}"
    sh("ip", "netns", "del", name, check=False)
    return ""


REASON = netns_available()
pytestmark = [pytest.mark.netns, pytest.mark.skipif(bool(REASON), reason=REASON or "ok")]


class Cell:
    """Three namespaces, two links, a router and stages; everything torn down at the end."""

    def __init__(self, tmp: Path):
        self.tag = f"{os.getpid() % 10000}"
        n = 100 + os.getpid() % 50
        self.ns = {h: f"dn{h[0]}{self.tag}" for h in ("perception", "learning", "robot")}
        self.ip = {"perception": f"10.210.{n}.1", "learning-p": f"10.210.{n}.2",
                   "robot": f"10.210.{n + 100}.1", "learning-r": f"10.210.{n + 100}.2"}
        self.link_p = f"vp{self.tag}"
        self.tmp = tmp
        self.procs: list[subprocess.Popen] = []
        for ns in self.ns.values():
            sh("ip", "netns", "add", ns)
            sh("ip", "-n", ns, "link", "set", "lo", "up")
        for host, other, addr, addr_l in (("perception", "p", self.ip["perception"], self.ip["learning-p"]),
                                          ("robot", "r", self.ip["robot"], self.ip["learning-r"])):
            a, b = f"v{other}{self.tag}", f"w{other}{self.tag}"
            sh("ip", "link", "add", a, "type", "veth", "peer", "name", b)
            sh("ip", "link", "set", a, "netns", self.ns[host])
            sh("ip", "link", "set", b, "netns", self.ns["learning"])
            sh("ip", "-n", self.ns[host], "addr", "add", f"{addr}/24", "dev", a)
            sh("ip", "-n", self.ns["learning"], "addr", "add", f"{addr_l}/24", "dev", b)
            sh("ip", "-n", self.ns[host], "link", "set", a, "up")
            sh("ip", "-n", self.ns["learning"], "link", "set", b, "up")
        self.router_p = f"tcp/{self.ip['learning-p']}:{PORT}"
        self.router_r = f"tcp/{self.ip['learning-r']}:{PORT}"

    def run(self, host: str, *args: str, log: str | None = None) -> subprocess.Popen:
        out = open(self.tmp / (log or f"{host}-{len(self.procs)}.log"), "w")
        p = subprocess.Popen(["ip", "netns", "exec", self.ns[host], *args], stdout=out, stderr=subprocess.STDOUT)
        self.procs.append(p)
        return p

    def call(self, host: str, *args: str, timeout: float = 120) -> subprocess.CompletedProcess:
        return subprocess.run(["ip", "netns", "exec", self.ns[host], *args], capture_output=True, text=True,
                              timeout=timeout)

    def close(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in self.procs:
            try:
                p.wait(8)
            except subprocess.TimeoutExpired:
                p.kill()
        for ns in self.ns.values():
            for pid in sh("ip", "netns", "pids", ns, check=False).stdout.split():
                try:
                    os.kill(int(pid), signal.SIGKILL)
                except ProcessLookupError:
                    pass
            sh("ip", "netns", "del", ns, check=False)

    # --- the cell's parts -------------------------------------------------------------------
    def learning_host(self, cell: str, model: Path) -> subprocess.Popen:
        doc = {"cell": cell, "router": {"listen": [f"tcp/0.0.0.0:{PORT}"]},
               "bus": {"connect": [f"tcp/127.0.0.1:{PORT}"]}, "model": str(model),
               "restart": {"max": 10, "window": 60, "backoff": 0.3},
               "stages": [{"stage": "motion", "impl": "dmp-ap"}, {"stage": "learner", "impl": "paper"},
                          {"stage": "planner", "impl": "dfs-tree"}]}
        path = self.tmp / f"learning-{cell}.yaml"
        path.write_text(json.dumps(doc))
        return self.run("learning", EXE, "launch", str(path), log=f"launch-{cell}.log")

    def perception_host(self, cell: str, model: Path) -> subprocess.Popen:
        return self.run("perception", EXE, "run", "vision", "--impl", "som", "--cell", cell, "--connect",
                        self.router_p, "--mode", "client", "--model", str(model), log=f"vision-{cell}.log")

    def wait_alive(self, cell: str, stages: list[str], timeout: float = 40) -> None:
        deadline = time.monotonic() + timeout
        seen = ""
        while time.monotonic() < deadline:
            res = self.call("robot", EXE, "status", "--cell", cell, "--connect", self.router_r, "--mode", "client",
                            "--json", timeout=30)
            if res.returncode == 0:
                seen = json.loads(res.stdout)["alive"]
                if set(stages) <= set(seen):
                    return
            time.sleep(0.3)
        raise AssertionError(f"stages alive in {cell}: {seen}; wanted {stages}; logs in {self.tmp}")

    def replay(self, cell: str, name: str) -> subprocess.CompletedProcess:
        return self.call("perception", EXE, "replay", str(DATA / f"{name}.mcap"), "--frames-only", "--cell", cell,
                         "--connect", self.router_p, "--mode", "client", timeout=180)

    def plan_from_robot_host(self, cell: str, initial: dict, final: dict, places: int, timeout: float = 30) -> dict:
        script = f"""
import json, time
from demonet import messages as m
from demonet.bus import Bus, BusConfig
with Bus(BusConfig(mode="client", connect=["{self.router_r}"]), cell="{cell}") as bus:
    bus.wait_connected(5)
    deadline = time.monotonic() + {timeout}
    out = {{}}
    while time.monotonic() < deadline:
        nets = bus.query(bus.keys.net, None, m.NetMsg, timeout=3)
        if nets and len(nets[0].places) >= {places}:
            r = bus.query(bus.keys.plan, m.PlanRequest(initial_marking={initial!r}, final_marking={final!r}),
                          m.PlanReply, timeout=5)
            if r and r[0].ok:
                out = {{"places": len(nets[0].places), "transitions": len(nets[0].transitions),
                       "plan": r[0].plan, "shortest": r[0].shortest_plans}}
                break
        time.sleep(0.3)
print(json.dumps(out))
"""
        res = self.call("robot", sys.executable, "-c", script, timeout=timeout + 30)
        assert res.returncode == 0, res.stderr
        return json.loads(res.stdout.strip().splitlines()[-1])


@pytest.fixture
def cell3(tmp_path, monkeypatch):
    # the hosts here talk plain TCP across the namespaces on purpose (the TLS test below aside): said so
    monkeypatch.setenv("DEMONET_INSECURE", "1")
    c = Cell(tmp_path)
    yield c
    c.close()


def start_cell(c: Cell, cell: str):
    c.learning_host(cell, c.tmp / f"learn-{cell}")
    c.wait_alive(cell, ["motion", "learner", "planner"])  # the router is up: clients may connect
    c.perception_host(cell, c.tmp / f"perc-{cell}")
    c.wait_alive(cell, ["motion", "learner", "planner", "vision"])


def structure(model: Path) -> tuple:
    doc = json.loads((model / "model.json").read_text())
    return ([(p["id"], p["location"], p["relation"]) for p in doc["places"]],
            [(t["id"], t["inputs"], t["outputs"]) for t in doc["transitions"]])


def test_the_cell_learns_both_tasks_across_three_hosts_and_the_planner_host_answers(cell3):
    for cell, demos, case, places in (("two", ["2block-exact"], pc.TWO_BLOCK, 5),
                                      ("three", ["3block-exact", "3block-other"], pc.THREE_BLOCK, 9)):
        start_cell(cell3, cell)
        for d in demos:
            res = cell3.replay(cell, d)
            assert res.returncode == 0, res.stderr
        got = cell3.plan_from_robot_host(cell, case["initial"], case["final"], places)
        assert got.get("places") == places and got.get("plan") == case["plan"], (got, cell3.tmp)
        if cell == "three":
            assert got["shortest"] == case["shortest_plans"] and got["transitions"] == 3


def log_says(path: Path, text: str, times: int = 1, timeout: float = 60) -> None:
    """Wait until a process's log has said ``text`` (``times`` times): the event a step waits on."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and path.read_text(errors="replace").count(text) >= times:
            return
        time.sleep(0.02)
    raise AssertionError(f"{path} never said {text!r} {times} time(s) within {timeout:g} s")


def motions_learned(model: Path, n: int, timeout: float = 120) -> None:
    """Wait until the learner has saved ``n`` motions of the demonstration (its model.json: the event the
    fault is timed on)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            doc = json.loads((model / "model.json").read_text())
            if sum(len(d["motions"]) for d in doc["demonstrations"]) >= n:
                return
        except (OSError, ValueError, KeyError):
            pass
        time.sleep(0.02)
    raise AssertionError(f"the learner saved fewer than {n} motions in {timeout:g} s ({model})")


def test_a_link_cut_for_three_seconds_loses_no_motion_event(cell3):
    start_cell(cell3, "cut")
    replay = subprocess.Popen(["ip", "netns", "exec", cell3.ns["perception"], EXE, "replay",
                               str(DATA / "3block-exact.mcap"), "--frames-only", "--cell", "cut", "--connect",
                               cell3.router_p, "--mode", "client"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    motions_learned(cell3.tmp / "learn-cut", 1)  # mid-demonstration: after the first motion, before the last
    sh("ip", "-n", cell3.ns["perception"], "link", "set", cell3.link_p, "down")
    time.sleep(3.0)
    sh("ip", "-n", cell3.ns["perception"], "link", "set", cell3.link_p, "up")
    out, err = replay.communicate(timeout=180)
    assert replay.returncode == 0, err
    got = cell3.plan_from_robot_host("cut", pc.THREE_BLOCK["initial"], pc.THREE_BLOCK["final"], 9)
    assert got.get("places") == 9 and got.get("transitions") == 3, (got, cell3.tmp)
    doc = json.loads((cell3.tmp / "learn-cut" / "model.json").read_text())
    assert [len(d["motions"]) for d in doc["demonstrations"]] == [3]


def test_a_learner_killed_mid_demonstration_is_restarted_and_ends_with_the_same_net(cell3, tmp_path):
    start_cell(cell3, "kill")
    replay = subprocess.Popen(["ip", "netns", "exec", cell3.ns["perception"], EXE, "replay",
                               str(DATA / "3block-exact.mcap"), "--frames-only", "--cell", "kill", "--connect",
                               cell3.router_p, "--mode", "client"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    motions_learned(cell3.tmp / "learn-kill", 1)  # after the first motion, before the last
    pids = sh("pgrep", "-f", "demonet run learner --cell kill", check=False).stdout.split()
    assert pids
    for pid in pids:
        os.kill(int(pid), signal.SIGKILL)
    out, err = replay.communicate(timeout=180)
    assert replay.returncode == 0, err
    got = cell3.plan_from_robot_host("kill", pc.THREE_BLOCK["initial"], pc.THREE_BLOCK["final"], 9)
    assert got.get("plan") == pc.THREE_BLOCK["plan"], (got, cell3.tmp)
    assert "restarting" in (cell3.tmp / "launch-kill.log").read_text()
    from demonet.record import McapSource
    from demonet.stage import LearnerRunner

    # the same stream without the fault, embedded
    from demonet.bus import Bus, BusConfig
    from demonet.plugins import manager
    from demonet.stage import MotionRunner, SourceRunner, VisionRunner

    ref = tmp_path / "ref"
    with Bus(BusConfig(), cell="ref") as bus:
        pm = manager()
        rs = [VisionRunner(bus, pm.create("vision", "som", {"model_dir": str(ref)}), token=False),
              MotionRunner(bus, pm.create("motion", "dmp-ap", {}), model_dir=str(ref), token=False),
              LearnerRunner(bus, pm.create("learner", "paper", {"model_dir": str(ref)}), model_dir=str(ref),
                            token=False)]
        for r in rs:
            r.start()
        src = SourceRunner(bus, McapSource({"path": str(DATA / "3block-exact.mcap")}), token=False)
        src.start()
        src.finished.wait(120)
        assert rs[2].wait_demo_end("3block-exact", 60)
        for r in rs:
            r.stop()
    assert structure(cell3.tmp / "learn-kill") == structure(ref)


def test_the_router_restarted_the_stages_reconnect_by_themselves(cell3):
    start_cell(cell3, "rr")
    pids = sh("pgrep", "-f", f"demonet router --listen tcp/0.0.0.0:{PORT}", check=False).stdout.split()
    assert pids
    for pid in pids:
        os.kill(int(pid), signal.SIGKILL)  # the launch file starts it again
    log_says(cell3.tmp / "launch-rr.log", "started router", times=2)
    cell3.wait_alive("rr", ["motion", "learner", "planner", "vision"], timeout=60)
    res = cell3.replay("rr", "2block-exact")
    assert res.returncode == 0, res.stderr
    got = cell3.plan_from_robot_host("rr", pc.TWO_BLOCK["initial"], pc.TWO_BLOCK["final"], 5)
    assert got.get("plan") == ["t1", "t2"], (got, cell3.tmp)


def test_tls_and_the_acl_across_the_hosts(cell3, tmp_path):
    from test_security import COMMAND, ROBOT, TLS

    certs = tmp_path / "certs"
    res = sh("bash", str(TLS / "make-certs.sh"), str(certs), "--router-name", cell3.ip["learning-r"], "--router-name",
             cell3.ip["learning-p"], "router", "learning", "robot", "intruder", check=False)  # the names hosts dial
    if res.returncode != 0:
        pytest.skip(f"openssl could not make the development certificates: {res.stderr.strip()}")
    port = PORT + 1
    (tmp_path / "router.json5").write_text((TLS / "router-tls.json5").read_text().replace("CERTS", str(certs / "router"))
                                           .replace("tls/0.0.0.0:7447", f"tls/0.0.0.0:{port}")
                                           .replace("demonet/default/", "demonet/sec/"))
    hosts = {"learning": ("learning", "127.0.0.1"), "robot": ("robot", cell3.ip["learning-r"]),
             "intruder": ("perception", cell3.ip["learning-p"])}
    for name, (_ns, addr) in hosts.items():
        (tmp_path / f"{name}.json5").write_text((TLS / "host-tls.json5").read_text().replace("CERTS", str(certs / name))
                                                .replace("HOST", name).replace("tls/ROUTER:7447", f"tls/{addr}:{port}"))
    cell3.run("learning", EXE, "router", "--config", str(tmp_path / "router.json5"), log="tls-router.log")
    log_says(cell3.tmp / "tls-router.log", "listening")  # the router says so once its endpoints are open
    # the perception host without a certificate: no session at all
    for ep in (f"tls/{cell3.ip['learning-p']}:{port}", f"tcp/{cell3.ip['learning-p']}:{port}"):
        res = cell3.call("perception", EXE, "status", "--mode", "client", "--connect", ep, "--cell", "sec", timeout=60)
        assert res.returncode != 0 and "cannot open a zenoh session" in res.stderr, ep
    robot = cell3.run("robot", sys.executable, "-c", ROBOT, str(tmp_path / "robot.json5"), log="tls-robot.log")
    log_says(tmp_path / "tls-robot.log", "ready", timeout=20)
    assert robot.poll() is None
    out = {}
    for name in ("learning", "intruder"):
        res = cell3.call(hosts[name][0], sys.executable, "-c", COMMAND, str(tmp_path / f"{name}.json5"), timeout=60)
        assert res.returncode == 0, res.stderr
        out[name] = res.stdout.split()
    assert out["learning"] == ["alive", "commanded"]   # the planner's host commands the robot across hosts
    assert out["intruder"] == ["no-robot", "refused"]     # a certificate-holding host that is not the planner's
