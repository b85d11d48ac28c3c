"""Mutual TLS and access control with deploy/tls/: no certificate, no connection; a certificate-holding
host other than the planner's cannot command the robot."""

import subprocess
import sys
from pathlib import Path

import pytest

from demonet.testing import free_port

ROOT = Path(__file__).resolve().parent.parent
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
