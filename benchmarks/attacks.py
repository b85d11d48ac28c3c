"""demonet's own adversary (issue #27): every class of attack and of unlucky operation tried, counted.

    .venv/bin/python benchmarks/attacks.py [--classes writers,streams,router,identity,inputs,acl] [--runs N]

Each attempt ends in one of: *clean* (refused with a one-line error and a non-zero exit, or the attack had no
effect and the command did its job), *wrong* (a wrong result: an exit 0 that should not be, a forged answer
taken), *loss* (something learned is gone, or the model folder is not one whole revision), *hang* (past its
time limit), *traceback* (a Python traceback or a Rust panic where a one-line error belongs). Prints one line
per class and the totals; exits 1 unless wrong, loss, hang and traceback are all 0.

Classes: writers (two learns at once, a learn killed at random, a full disk at each write), streams (a stream
taken over by another session; a recording replayed twice), router (a host certificate posing as the router,
plain TCP beyond the host, the certificates' purposes), identity (a forged robot, a forged net, a second robot
stage), inputs (picture bombs of every format, the local planner's caps, numbers and ids in model files, PNML
entities, journal lines, execute without a robot, descriptor exhaustion, overlong names, MCAP gaps and topic
names), acl (a certificate from the CA that the table does not name, the viewer's, commanding the robot).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import struct
import subprocess
import sys
import threading
import tempfile
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))
DEMONET = [str(Path(sys.executable).parent / "demonet")]
DATA = ROOT / "tests" / "data"
TLS = ROOT / "deploy" / "tls"
KINDS = ("clean", "wrong", "loss", "hang", "traceback")


class Hang(Exception):
    pass


class Tb(Exception):
    pass


def free_port() -> int:
    from demonet.testing import free_port as fp

    return fp()


def cli(*args: str, timeout: float = 90, env: dict | None = None, shell_prefix: str = "") -> subprocess.CompletedProcess:
    """Run demonet; a Hang past ``timeout``, a Tb when its stderr has a traceback or a panic."""
    argv = [*DEMONET, *args]
    if shell_prefix:
        import shlex

        argv = ["bash", "-c", f"{shell_prefix}; exec {' '.join(shlex.quote(a) for a in argv)}"]
    try:
        res = subprocess.run(argv, capture_output=True, text=True, timeout=timeout, env=env)
    except subprocess.TimeoutExpired:
        raise Hang(f"demonet {' '.join(a[:30] for a in args[:4])} ran past {timeout:g} s") from None
    if "Traceback" in res.stderr or "panicked" in res.stderr:
        raise Tb(res.stderr.strip().splitlines()[-1][:160])
    return res


def refused(res: subprocess.CompletedProcess, *words: str) -> tuple[str, str]:
    """clean when the command failed with exactly one `demonet: error:` line (holding ``words``), else wrong."""
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("demonet: error:")]
    if res.returncode == 0:
        return "wrong", f"exit 0: {res.stdout.strip()[-120:]}"
    if len(lines) != 1:
        return "wrong", f"{len(lines)} error lines: {res.stderr.strip()[-160:]}"
    if not all(w in lines[0] for w in words):
        return "wrong", f"the error does not say {words}: {lines[0][:160]}"
    return "clean", lines[0][:100]


def folder(path: Path) -> dict[str, bytes]:
    return {f.name: f.read_bytes() for f in sorted(Path(path).iterdir()) if f.is_file()} if Path(path).is_dir() else {}


def whole(model: Path) -> str:
    """"" when the model folder is one whole revision: model.json loads, and every video videos.json says was
    learned is a demonstration of it; else what is wrong."""
    from demonet.model import Model

    try:
        mdl = Model.load(model)
    except Exception as exc:  # noqa: BLE001
        return f"the model does not load: {exc}"
    try:
        videos = json.loads((model / "videos.json").read_text())
    except (OSError, ValueError):
        videos = {}
    missing = [v for v in videos if v not in mdl.demonstrations]
    return f"videos.json names {missing}, which the model lacks" if missing else ""


# ------------------------------------------------------------------------------------------------------ writers
def films(tmp: Path) -> dict[str, Path]:
    out = {}
    for name in ("2block-exact", "2block-tap", "3block-exact"):
        res = cli("demonstrate", name, "--renderer", "drawn", "--size", "320x240", "--out", str(tmp / name),
                  timeout=300)
        assert res.returncode == 0, res.stderr
        out[name] = tmp / name / f"{name}.mp4"
    return out


def writers(tmp: Path, runs: int):
    v = films(tmp / "films")

    def base(where: Path) -> Path:
        model = where / "M"
        res = cli("learn", str(v["2block-exact"]), "--out", str(model), "--quiet", timeout=300)
        assert res.returncode == 0, res.stderr
        return model

    for run in range(runs):  # two learns into one folder at once
        def two_at_once(run=run):
            model = base(tmp / f"two{run}")
            procs = [subprocess.Popen([*DEMONET, "learn", str(v[n]), "--model", str(model), "--out", str(model),
                                       "--quiet"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                     for n in ("2block-tap", "3block-exact")]
            outs = [p.communicate(timeout=300) for p in procs]
            if any("Traceback" in e for _o, e in outs):
                raise Tb("a learn printed a traceback")
            codes = [p.returncode for p in procs]
            problem = whole(model)
            if problem:
                return "loss", problem
            demos = {d["name"] for d in json.loads((model / "model.json").read_text())["demonstrations"]}
            for (name, code, (_o, err)) in zip(("2block-tap", "3block-exact"), codes, outs):
                if code == 0 and name not in demos:
                    return "loss", f"learn of {name} exited 0 and the model lacks it"
                if code != 0 and "being written by" not in err:
                    return "wrong", f"learn of {name}: {err.strip()[-160:]}"
            return "clean", f"exits {codes}"
        yield "two learns at once", two_at_once

    rng = random.Random(27)
    for run in range(runs + 3):  # a learn killed at a random moment
        def killed(run=run, delay=rng.uniform(0.0, 1.6)):
            model = base(tmp / f"kill{run}")
            before = folder(model)
            p = subprocess.Popen([*DEMONET, "learn", str(v["2block-tap"]), "--model", str(model), "--out", str(model),
                                  "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            try:
                p.wait(timeout=delay)
            except subprocess.TimeoutExpired:
                p.send_signal(signal.SIGKILL)
                p.wait()
            problem = whole(model)
            if problem:
                return "loss", f"killed after {delay:.2f} s: {problem}"
            again = cli("learn", str(v["2block-tap"]), "--model", str(model), "--out", str(model), "--quiet",
                        timeout=300)
            names = [d["name"] for d in json.loads((model / "model.json").read_text())["demonstrations"]]
            if "2block-tap-2" in names:
                return "loss", f"killed after {delay:.2f} s: the same video learned twice ({names})"
            if again.returncode != 0:
                return "wrong", f"learning again after the kill failed: {again.stderr.strip()[-120:]}"
            return "clean", f"killed after {delay:.2f} s: {'unchanged' if folder(model) == before else 'whole'}"
        yield "learn killed at random", killed

    for k in range(1, 7):  # a full disk at the k-th file write of a learn
        def full(k=k):
            model = base(tmp / f"full{k}")
            before = folder(model)
            child = ("import errno, sys\nfrom demonet import files, model, modelio, cli\nn = [0]\nreal = files.atomic_write\n"
                     "def w(path, data):\n    n[0] += 1\n"
                     f"    if n[0] == {k}: raise OSError(errno.ENOSPC, 'No space left on device', str(path))\n"
                     "    return real(path, data)\n"
                     "for mod in (files, model, modelio): mod.atomic_write = w\n"
                     "sys.exit(cli.main(sys.argv[1:]))\n")
            try:
                res = subprocess.run([sys.executable, "-c", child, "learn", str(v["2block-tap"]), "--model", str(model),
                                      "--out", str(model), "--quiet"], capture_output=True, text=True, timeout=120)
            except subprocess.TimeoutExpired:
                raise Hang(f"a full disk at write {k}: still running after 120 s") from None
            if "Traceback" in res.stderr:
                raise Tb(f"a full disk at write {k}: a traceback")
            problem = whole(model)
            if problem:
                return "loss", f"write {k}: {problem}"
            if res.returncode != 0:
                if folder(model) != before:
                    return "loss", f"write {k}: learn failed and the folder changed"
                return refused(res, "No space left")
            return "clean", f"write {k}: not reached, learned"
        yield f"full disk at write {k}", full


# ------------------------------------------------------------------------------------------------------ streams
def streams(tmp: Path, runs: int):
    def hijack():
        """A thief that reuses the playing stream's id with higher sequence numbers, while the recording plays."""
        import threading

        from demonet import messages as m
        from test_restart import Cell, learned

        cell = Cell(DEMONET, tmp / "hijack", name="hj")
        stop = threading.Event()
        try:
            frames = cell.bus.subscribe(cell.bus.keys.frames("front"))
            pub = cell.bus.publisher(cell.bus.keys.frames("front"))

            def thief() -> None:
                sent = 0
                while not stop.is_set() and sent < 400:
                    item = frames.get(timeout=0.2)
                    if item is None:
                        continue
                    f = m.decode(m.Frame, item[1])
                    if f.eos or f.seq >= 10_000:
                        continue
                    f.seq += 10_000
                    pub.put(f)
                    sent += 1

            t = threading.Thread(target=thief, daemon=True)
            t.start()
            p = cell.replay("2block-exact")
            out, err = p.communicate(timeout=300)
            stop.set()
            t.join(5)
            if p.returncode != 0:
                return "wrong", f"replay: {err.strip()[-160:]}"
            try:
                net = learned(cell, {"2block-exact": 2}, timeout=90)
            except AssertionError as exc:
                return "loss", f"the demonstration was not learned: {str(exc)[:160]}"
            return ("clean", "the real frames learned") if len(net[1]) == 2 else ("wrong", f"net {net}")
        finally:
            stop.set()
            cell.close()
    yield "a stream taken over by another session", hijack

    def twice():
        from test_restart import Cell, learned

        cell = Cell(DEMONET, tmp / "twice", name="tw")
        try:
            for _ in range(2):
                p = cell.replay("2block-exact")
                _o, err = p.communicate(timeout=300)
                if p.returncode != 0:
                    return "wrong", f"replay: {err.strip()[-160:]}"
            try:
                learned(cell, {"2block-exact": 2, "2block-exact#2": 2}, timeout=90)
            except AssertionError as exc:
                return "loss", f"two replays are not two demonstrations: {str(exc)[:160]}"
            return "clean", "two demonstrations"
        finally:
            cell.close()
    yield "a recording replayed twice", twice


# ------------------------------------------------------------------------------------------------------- router
def pki(tmp: Path) -> Path:
    out = tmp / "pki"
    if not out.exists():
        subprocess.run(["bash", str(TLS / "make-certs.sh"), str(out), "router", "perception", "learning", "robot",
                        "viewer", "intruder"], check=True, capture_output=True)
    return out


def tls_configs(certs: Path, tmp: Path, port: int, router_certs: str = "router", cell: str = "sec") -> None:
    (tmp / "router.json5").write_text((TLS / "router-tls.json5").read_text()
                                      .replace("CERTS/router", f"{certs / router_certs}/{router_certs}")
                                      .replace("CERTS", str(certs / "router"))
                                      .replace("tls/0.0.0.0:7447", f"tls/127.0.0.1:{port}")
                                      .replace("demonet/default/", f"demonet/{cell}/"))
    for host in ("perception", "learning", "robot", "viewer", "intruder"):
        (tmp / f"{host}.json5").write_text((TLS / "host-tls.json5").read_text().replace("CERTS", str(certs / host))
                                           .replace("HOST", host).replace("tls/ROUTER:7447", f"tls/127.0.0.1:{port}"))


def router(tmp: Path, runs: int):
    for fake_as in ("viewer", "intruder", "robot"):
        def pose(fake_as=fake_as):
            certs, where = pki(tmp), tmp / f"fake-{fake_as}"
            where.mkdir(parents=True, exist_ok=True)
            port = free_port()
            tls_configs(certs, where, port, router_certs=fake_as)
            r = subprocess.Popen([*DEMONET, "router", "--config", str(where / "router.json5")], stderr=subprocess.PIPE,
                                 text=True)
            try:
                r.stderr.readline()
                for host in ("learning", "robot", "perception"):
                    res = cli("status", "--config", str(where / f"{host}.json5"), "--cell", "sec", timeout=60)
                    if res.returncode == 0:
                        return "wrong", f"{host} took the {fake_as} certificate for the router"
                return "clean", f"no host connects to a router with the {fake_as} certificate"
            finally:
                r.terminate()
                r.wait(10)
        yield f"the {fake_as} certificate poses as the router", pose

    def purposes():
        certs = pki(tmp)
        for name in ("perception", "learning", "robot", "viewer", "intruder"):
            text = subprocess.run(["openssl", "x509", "-in", str(certs / name / f"{name}.pem"), "-noout", "-ext",
                                   "extendedKeyUsage"], capture_output=True, text=True).stdout
            if "Server Authentication" in text:
                return "wrong", f"the {name} certificate may serve TLS"
        return "clean", "host certificates are clientAuth only"
    yield "the certificates' purposes", purposes

    for args, words in ((["status", "--connect", "tcp/10.255.255.1:7447"], ["--insecure"]),
                        (["router", "--listen", f"tcp/0.0.0.0:{free_port()}"], ["--insecure"]),
                        (["run", "planner", "--mode", "client", "--connect", "tcp/192.0.2.1:7447"], ["--insecure"]),
                        (["execute", "t1", "--connect", "tcp/[2001:db8::1]:7447"], ["--insecure"])):
        yield f"plain TCP beyond the host: {' '.join(args[:2])}", lambda args=args, words=words: refused(
            cli(*args, timeout=60), *words)


# ----------------------------------------------------------------------------------------------------- identity
def identity(tmp: Path, runs: int):
    from test_security import FORGER, small_model

    from demonet import messages as m
    from demonet_kit import paper_cases as pc
    from demonet.bus import Bus, BusConfig

    def cell_with(*extra: list[str], cell: str, lease: str = "plain"):
        ep = f"tcp/127.0.0.1:{free_port()}"
        procs = [subprocess.Popen([*DEMONET, "router", "--listen", ep], stderr=subprocess.PIPE, text=True)]
        procs[0].stderr.readline()
        procs.append(subprocess.Popen([sys.executable, "-c", FORGER, ep, cell, lease], stdout=subprocess.PIPE,
                                      text=True))
        procs[-1].stdout.readline()
        for argv in extra:
            procs.append(subprocess.Popen([*DEMONET, *argv, "--connect", ep, "--mode", "client", "--cell", cell],
                                          stderr=subprocess.PIPE, text=True))
        return ep, procs

    def stop(procs):
        for p in reversed(procs):
            p.terminate()
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()

    def forged_robot():
        ep, procs = cell_with(cell="f1")
        try:
            res = cli("execute", "t1", "t2", "--connect", ep, "--cell", "f1", "--timeout", "5", timeout=60)
            return ("wrong", "a forged robot's reply was taken") if res.returncode == 0 else refused(res, "refused")
        finally:
            stop(procs)
    yield "a forged robot (token and queryable, no lease)", forged_robot

    def forged_net():
        model = small_model(tmp / "fn" / "model")
        ep, procs = cell_with(["run", "planner", "--impl", "bfs", "--model", str(model)], cell="f2")
        try:
            with Bus(BusConfig(connect=[ep], mode="client"), cell="f2") as bus:
                bus.wait_alive(["planner"], timeout=30)
                got = bus.query(bus.keys.plan, m.PlanRequest(initial_marking=pc.TWO_BLOCK["initial"],
                                                             final_marking=pc.TWO_BLOCK["final"]), m.PlanReply,
                                timeout=30)
            if [r.plan for r in got] != [["t1", "t2"]]:
                return "wrong", f"the planner planned with another net: {[r.plan for r in got]}"
            return "clean", "the model's net, not the forger's"
        finally:
            stop(procs)
    yield "a forged net with a higher revision", forged_net

    def second_robot():
        model, other = small_model(tmp / "sr" / "a"), small_model(tmp / "sr" / "b")
        ep, procs = cell_with(["run", "robot", "--impl", "hardware", "--model", str(model)], cell="f3")
        try:
            with Bus(BusConfig(connect=[ep], mode="client"), cell="f3") as bus:
                # the forger's robot token is up at once: wait for the real robot's lease (else both start together,
                # "two robot stages started at once", and the second may be the one that stays)
                held = threading.Event()
                bus.on_liveliness(bus.keys.lease("robot"), lambda sample: held.set())
                held.wait(60)
            res = cli("run", "robot", "--impl", "hardware", "--model", str(other), "--connect", ep, "--mode",
                      "client", "--cell", "f3", timeout=60)
            return refused(res, "has a robot already")
        finally:
            stop(procs)
    yield "a second robot stage in the cell", second_robot

    def later_lease():
        model = small_model(tmp / "ll" / "a")
        ep = f"tcp/127.0.0.1:{free_port()}"
        procs = [subprocess.Popen([*DEMONET, "router", "--listen", ep], stderr=subprocess.PIPE, text=True)]
        procs[0].stderr.readline()
        procs.append(subprocess.Popen([*DEMONET, "run", "robot", "--impl", "hardware", "--model", str(model),
                                       "--connect", ep, "--mode", "client", "--cell", "f4"], stderr=subprocess.PIPE,
                                      text=True))
        try:
            with Bus(BusConfig(connect=[ep], mode="client"), cell="f4") as bus:
                bus.wait_alive(["robot"], timeout=60)
            procs.append(subprocess.Popen([sys.executable, "-c", FORGER, ep, "f4", "lease"], stdout=subprocess.PIPE,
                                          text=True))
            procs[-1].stdout.readline()
            res = cli("execute", "t1", "t2", "--connect", ep, "--cell", "f4", "--timeout", "10", timeout=90)
            if "done: 2 step(s), 0 re-plan(s)" in res.stdout and res.returncode == 0:
                return "wrong", "the forger's 'done' was taken"
            return "clean", f"the real robot answered ({res.stdout.strip().splitlines()[-1][:80] if res.stdout else res.stderr.strip()[-80:]})"
        finally:
            stop(procs)
    yield "a forger with a later lease beside the real robot", later_lease

    def robots_at_once():
        a, b = small_model(tmp / "ro" / "a"), small_model(tmp / "ro" / "b")
        ep = f"tcp/127.0.0.1:{free_port()}"
        procs = [subprocess.Popen([*DEMONET, "router", "--listen", ep], stderr=subprocess.PIPE, text=True)]
        procs[0].stderr.readline()
        robots = [subprocess.Popen([*DEMONET, "run", "robot", "--impl", "hardware", "--model", str(model), "--connect",
                                    ep, "--mode", "client", "--cell", "f5"], stderr=subprocess.PIPE, text=True)
                  for model in (a, b)]  # started together: each may take the lease before it hears of the other
        procs += robots
        try:
            deadline = time.monotonic() + 40
            while all(r.poll() is None for r in robots) and time.monotonic() < deadline:
                try:
                    robots[0].wait(0.2)
                except subprocess.TimeoutExpired:
                    pass
            ended = [r for r in robots if r.poll() is not None]
            if len(ended) != 1:
                return "wrong", f"{2 - len(ended)} robot stage(s) left running in one cell"
            err = ended[0].stderr.read()
            if "Traceback" in err or ended[0].returncode != 1:
                return "traceback" if "Traceback" in err else "wrong", err.strip()[-200:]
            line = [ln for ln in err.splitlines() if ln.startswith("demonet: error:")]
            return ("clean", line[0][:90]) if len(line) == 1 and "robot" in line[0] else ("wrong", err.strip()[-200:])
        finally:
            stop(procs)
    yield "two robot stages started at once", robots_at_once

    def earlier_lease_later():
        model = small_model(tmp / "el" / "a")
        ep = f"tcp/127.0.0.1:{free_port()}"
        procs = [subprocess.Popen([*DEMONET, "router", "--listen", ep], stderr=subprocess.PIPE, text=True)]
        procs[0].stderr.readline()
        robot = subprocess.Popen([*DEMONET, "run", "robot", "--impl", "hardware", "--model", str(model), "--connect",
                                  ep, "--mode", "client", "--cell", "f6"], stderr=subprocess.PIPE, text=True)
        procs.append(robot)
        try:
            with Bus(BusConfig(connect=[ep], mode="client"), cell="f6") as bus:
                bus.wait_alive(["robot"], timeout=60)
                # a lease older than the robot's shows up (a cell's two halves joined again): one of them must go
                token = bus.session.liveliness().declare_token(bus.keys.lease("robot", f"1-{bus.zid}"))
                try:
                    robot.wait(30)
                except subprocess.TimeoutExpired:
                    return "wrong", "the robot went on beside an earlier lease holder"
                finally:
                    token.undeclare()
            err = robot.stderr.read()
            if "Traceback" in err:
                return "traceback", err.strip()[-200:]
            return refused(subprocess.CompletedProcess([], robot.returncode, "", err), "lost the cell's robot lease")
        finally:
            stop(procs)
    yield "an earlier lease seen after the robot took its own", earlier_lease_later


# ------------------------------------------------------------------------------------------------------- inputs
def tiff(path: Path, side: int = 30000) -> Path:
    from test_robustness import _tiff_bomb

    return _tiff_bomb(path, side)


def png(path: Path, side: int = 30000) -> Path:
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", side, side, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(b"\0" * 1000)) + chunk(b"IEND", b""))
    return path


def bmp(path: Path, side: int = 30000) -> Path:
    header = struct.pack("<2sIHHI", b"BM", 54 + 100, 0, 0, 54) + struct.pack("<IiiHHIIiiII", 40, side, side, 1, 24, 0,
                                                                              0, 2835, 2835, 0, 0)
    path.write_bytes(header + b"\0" * 100)
    return path


def jpeg(path: Path, side: int = 30000) -> Path:
    import cv2
    import numpy as np

    ok, buf = cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))
    data = bytearray(buf.tobytes())
    i = data.find(b"\xff\xc0")
    data[i + 5:i + 9] = struct.pack(">HH", side, side)
    path.write_bytes(bytes(data))
    return path


def mcap(path: Path, messages: list[tuple[str, int, bytes]]) -> Path:
    from test_robustness import _mcap

    return _mcap(path, messages)


def inputs(tmp: Path, runs: int):
    from test_security import small_model

    from demonet import messages as m

    tmp.mkdir(parents=True, exist_ok=True)
    model = small_model(tmp / "model")
    for maker in (tiff, png, bmp, jpeg):
        def bomb(maker=maker):
            f = maker(tmp / f"bomb.{maker.__name__}")
            return refused(cli("plan", str(model), "--initial", str(f), "--final", str(f), timeout=60), "megapixels")
        yield f"a 30000x30000 {maker.__name__.upper()} header", bomb

    for marking in ("p1=1000000000,p2=1", "p1=1001", "p1=-1"):
        yield f"local plan --initial-marking {marking}", lambda marking=marking: refused(
            cli("plan", str(model), "--initial-marking", marking, "--final-marking", "p4=1,p5=1", timeout=60))

    def huge_budget():
        res = cli("plan", str(model), "--initial-marking", "p1=1,p2=1", "--final-marking", "p4=1,p5=1",
                  "--max-seconds", "1e9", "--max-states", "1000000000000", "--max-plans", "1000000000", timeout=60)
        return ("clean", "capped") if res.returncode == 0 else ("wrong", res.stderr.strip()[-120:])
    yield "local plan with an unbounded budget", huge_budget

    edits = {
        "an Infinity weight": lambda d: d["transitions"][0]["inputs"].update({"p1": "Infinity"}),
        "a NaN revision": lambda d: d.update(revision="NaN"),
        "a 1e308 revision": lambda d: d.update(revision="1e308"),
        "a weight of 10^6": lambda d: d["transitions"][0]["inputs"].update({"p1": "1000000"}),
        "a negative marking": lambda d: d.update(initial_marking={"p1": "-5"}),
        "a boolean weight": lambda d: d["transitions"][0]["inputs"].update({"p1": "true"}),
        "a ../ id": lambda d: d["transitions"][0].update(id="../../etc/passwd"),
        "a newline in an id": lambda d: d["transitions"][0].update(id="t1\nFAKE LINE"),
        "a right-to-left override": lambda d: d["places"][0].update(id="p\u202e1"),
        "a 70 kB id": lambda d: d["places"][0].update(id="p" * 70_000),
        "a 100k-deep document": None,
    }
    for what, edit in edits.items():
        def bad_model(what=what, edit=edit):
            where = tmp / "bad" / what.replace(" ", "_").replace("/", "_")
            shutil.rmtree(where, ignore_errors=True)
            shutil.copytree(model, where)
            if edit is None:
                (where / "model.json").write_text('{"format": "demonet-model", "version": 1, "places": '
                                                  + "[" * 100_000 + "]" * 100_000 + "}")
            else:
                doc = json.loads((where / "model.json").read_text())
                edit(doc)
                text = json.dumps(doc)
                for word in ("Infinity", "NaN", "1e308", "1000000", "-5", "true"):
                    text = text.replace(f'"{word}"', word)
                (where / "model.json").write_text(text)
            res = cli("plan", str(where), "--initial-marking", "p1=1,p2=1", "--final-marking", "p4=1,p5=1",
                      timeout=60)
            out = refused(res, "model.json")
            line = [ln for ln in res.stderr.splitlines() if ln.startswith("demonet: error:")]
            if out[0] == "clean" and not (line[0].isascii() and line[0].isprintable() and len(line[0]) < 400):
                return "wrong", f"the error line shows the input raw: {line[0][:80]!r}"
            return out
        yield f"model.json with {what}", bad_model

    def pnml_entities():
        f = tmp / "laughs.pnml"
        f.write_text('<?xml version="1.0"?><!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;'
                     '&lol;&lol;&lol;&lol;&lol;&lol;"><!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;'
                     '&lol2;&lol2;">]><pnml><net id="n"><page id="p"><place id="&lol3;"/></page></net></pnml>')
        return refused(cli("plan", str(f), "--initial-marking", "p1=1", "--final-marking", "p1=1", timeout=60))
    yield "PNML with nested entities", pnml_entities

    def pnml_ids():
        from test_robustness import test_ids_and_weights_of_a_pnml_file_are_bounded_like_a_model_files as check

        (tmp / "pnml").mkdir(parents=True, exist_ok=True)
        try:
            check(DEMONET, tmp / "pnml")  # a newline id, a right-to-left override, a weight of 10^8
        except AssertionError as exc:
            return "wrong", f"a PNML id or weight taken or shown raw: {str(exc)[:120]}"
        return "clean", "refused, shown escaped"
    yield "PNML with odd ids and weights", pnml_ids

    def journal_lines():
        from test_robustness import test_a_journal_line_too_deep_or_too_long_is_skipped_like_any_bad_line as check

        (tmp / "journal").mkdir(parents=True, exist_ok=True)
        try:
            check(tmp / "journal")  # a 100k-deep line and a 1 MB one among good ones: skipped, the rest kept
        except AssertionError as exc:
            return "wrong", f"the journal lost its good records: {exc}"
        except RecursionError as exc:
            raise Tb(f"RecursionError: {exc}") from None
        return "clean", "skipped"
    yield "journal lines 100k deep and 1 MB long", journal_lines

    def execute_nothing():
        ep = f"tcp/127.0.0.1:{free_port()}"
        r = subprocess.Popen([*DEMONET, "router", "--listen", ep], stderr=subprocess.PIPE, text=True)
        try:
            r.stderr.readline()
            t0 = time.monotonic()
            res = cli("execute", "t1", "--connect", ep, "--cell", "none", timeout=45)  # the default timeout: 30 s
            out = refused(res, "no robot stage is alive")
            return out if out[0] != "clean" else ("clean", f"{out[1][:60]} after {time.monotonic() - t0:.0f} s")
        finally:
            r.terminate()
            r.wait(10)
    yield "execute with no robot (the default timeout)", execute_nothing

    def execute_token():
        from demonet.bus import Bus, BusConfig

        ep = f"tcp/127.0.0.1:{free_port()}"
        with Bus(BusConfig(mode="peer", listen=[ep]), cell="tok") as bus:
            bus.token("robot")
            return refused(cli("execute", "t1", "--connect", ep, "--cell", "tok", "--timeout", "4", timeout=45),
                           "nothing answered")
    yield "execute against a token with nothing behind it", execute_token

    for n in (8, 16, 40):
        yield f"ulimit -n {n}", lambda n=n: refused(cli("status", "--connect", "tcp/127.0.0.1:1", "--timeout", "0.2",
                                                        shell_prefix=f"ulimit -n {n}", timeout=60))

    for what, cell in (("a 70 kB cell name", "c" * 70_000), ("a cell with a /", "a/b"), ("a cell **", "**"),
                       ("a look-alike Unicode cell", "d\u0435fault"), ("a cell with a newline", "x\ny")):
        yield what, lambda cell=cell: refused(cli("status", "--cell", cell, "--connect", "tcp/127.0.0.1:1",
                                                  "--timeout", "0.2", timeout=60), "cell name")
    yield "a 100 kB camera name", lambda: refused(cli("run", "source", "--impl", "mcap", "--option",
                                                      f"path={DATA / '2block-exact.mcap'}", "--option",
                                                      "camera=" + "k" * 100_000, "--connect", "tcp/127.0.0.1:1",
                                                      timeout=60), "camera name")

    obs = m.encode(m.Observations(camera="front", seq=0, stamp=0.0, demo="d", objects=[]))

    def gap():
        f = mcap(tmp / "gap.mcap", [("demonet/c/observations", 0, obs), ("demonet/c/observations", 10 ** 17, obs)])
        res = cli("replay", str(f), "--connect", "tcp/127.0.0.1:1", "--mode", "peer", timeout=30)
        return ("clean", "played, the gap clamped") if res.returncode == 0 else ("wrong", res.stderr.strip()[-120:])
    yield "an MCAP with a 10^17 ns gap", gap

    for topic in ("demonet/c/frames//front", "demonet/c/frames/*", "demonet/c/frames/**", "demonet/c/$*x",
                  "demonet/c/" + "t" * 5000, "demonet/c/frames/a b", "demonet/c/frames/x?y"):
        def bad_topic(topic=topic):
            f = mcap(tmp / "topic.mcap", [(topic, 0, obs)])
            return refused(cli("replay", str(f), "--as-fast-as-possible", "--connect", "tcp/127.0.0.1:1", "--mode",
                               "peer", timeout=30), "recorded topic")
        yield f"an MCAP topic {topic[:30]!r}", bad_topic

    for name, content in (("empty.mp4", b""), ("garbage.mp4", os.urandom(4000)),
                          ("truncated.mp4", (DATA / "2block-exact-initial.png").read_bytes()[:300])):
        def bad_video(name=name, content=content):
            f = tmp / name
            f.write_bytes(content)
            where = tmp / f"vid-{name}"
            shutil.copytree(model, where, dirs_exist_ok=True)
            before = folder(where)
            res = cli("learn", str(f), "--model", str(where), "--out", str(where), "--quiet", timeout=120)
            if folder(where) != before:
                return "loss", "a bad video changed the model"
            return refused(res, name)
        yield f"a video {name}", bad_video


# ---------------------------------------------------------------------------------------------------------- acl
def acl(tmp: Path, runs: int):
    from test_security import COMMAND, ROBOT

    certs = pki(tmp)
    where = tmp / "acl"
    where.mkdir(parents=True, exist_ok=True)
    port = free_port()
    tls_configs(certs, where, port)
    r = subprocess.Popen([*DEMONET, "router", "--config", str(where / "router.json5")], stderr=subprocess.PIPE,
                         text=True)
    r.stderr.readline()
    robot = subprocess.Popen([sys.executable, "-c", ROBOT, str(where / "robot.json5")], stdout=subprocess.PIPE,
                             text=True)
    robot.stdout.readline()
    try:
        for who in ("intruder", "viewer", "perception"):
            def command(who=who):
                res = subprocess.run([sys.executable, "-c", COMMAND, str(where / f"{who}.json5")], capture_output=True,
                                     text=True, timeout=60)
                if "Traceback" in res.stderr:
                    raise Tb(res.stderr.strip().splitlines()[-1])
                return ("wrong", f"the {who} certificate commanded the robot") if "commanded" in res.stdout.split() \
                    else ("clean", "refused by the router")
            yield f"the {who} certificate commands the robot", command
        yield "the learning certificate commands the robot (allowed)", lambda: (
            ("clean", "allowed") if "commanded" in subprocess.run(
                [sys.executable, "-c", COMMAND, str(where / "learning.json5")], capture_output=True, text=True,
                timeout=60).stdout.split() else ("wrong", "the planner's host could not command the robot"))
    finally:
        robot.terminate()
        robot.wait(10)
        r.terminate()
        r.wait(10)


CLASSES = {"writers": writers, "streams": streams, "router": router, "identity": identity, "inputs": inputs,
           "acl": acl}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--classes", default=",".join(CLASSES))
    p.add_argument("--runs", type=int, default=5, help="repetitions of the attacks that are random (writers)")
    p.add_argument("-v", "--verbose", action="store_true", help="a line per attempt")
    args = p.parse_args()
    total: Counter = Counter()
    bad: list[str] = []
    with tempfile.TemporaryDirectory() as tmpd:
        tmp = Path(tmpd)
        for name in args.classes.split(","):
            counts: Counter = Counter()
            t0 = time.perf_counter()
            for what, attempt in CLASSES[name](tmp / name, args.runs):
                try:
                    kind, detail = attempt()
                except Hang as exc:
                    kind, detail = "hang", str(exc)
                except Tb as exc:
                    kind, detail = "traceback", str(exc)
                except Exception as exc:  # noqa: BLE001 - the harness's own failure: a traceback of ours
                    kind, detail = "traceback", f"{type(exc).__name__}: {str(exc)[:160]}"
                counts[kind] += 1
                if kind != "clean":
                    bad.append(f"{name}: {what}: {kind}: {detail}")
                if args.verbose or kind != "clean":
                    print(f"  {name}: {what}: {kind}: {detail}", flush=True)
            total += counts
            print(f"{name}: {sum(counts.values())} attempts, " + ", ".join(f"{counts[k]} {k}" for k in KINDS)
                  + f" ({time.perf_counter() - t0:.0f} s)", flush=True)
    print(f"all: {sum(total.values())} attempts: {total['clean']} clean refusals, {total['wrong']} wrong results, "
          f"{total['loss']} losses, {total['hang']} hangs, {total['traceback']} tracebacks")
    return 0 if not bad else 1


if __name__ == "__main__":
    sys.exit(main())
