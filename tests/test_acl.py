"""The cell's default-deny access control (demonet.acl), tried per identity x key x operation over mutual TLS
on loopback: every operation the table allows gets through, every other one — including wildcards that
widen, and everything a certificate from the cell's CA with an unnamed identity tries — is denied.

The router runs in the test's process (its own session's traffic is local, so it is the oracle: it sees what
passes its access control). Nothing waits on time to prove a denial: each identity's operations are
followed by a sentinel the test's own allow rules let through, on the same link, in order (a put by a query
to the router; a subscription or queryable by one on the sentinel key, which the router's publisher or
querier sees matched), so by the time the sentinel arrives anything allowed before it has arrived too."""

import json
import subprocess
import threading
import time
from pathlib import Path

import pytest
import zenoh

from demonet import acl
from demonet.testing import free_port

ROOT = Path(__file__).resolve().parent.parent
TLS = ROOT / "deploy" / "tls"
CELL = "acl"
IDENTITIES = [*acl.ROLES, "intruder"]  # the intruder's certificate is from the cell's CA, its name in no rule
KEYS = ["frames/front", "observations", "observations/log", "motions", "motions/log", "net", "plan", "plans", "robot/execute",
        "robot/steps", "robot/hw/trajectory", "launch/learning", "launch/*", "**", "robot/**", "alive/robot", "alive/vision", "alive/learner",
        "lease/robot/1-x", "lease/learner/1-x", "lease/**"]
OPS = ["put", "subscribe", "queryable", "query", "token", "liveliness"]
# what the test's own sentinels need, for every identity (only in the test's router config)
SENTINELS = {"publish": ["test/mark"], "subscribe": ["test/mark"], "answer": ["test/mark"], "ask": ["test/ping"], "token": ["test/mark"]}


def allowed(who: str, op: str, key: str) -> bool:
    """What the table says, read independently of how demonet.acl turns it into rules."""
    roles = acl.ROLES.get(who, {})
    role = {"put": "publish", "subscribe": "subscribe", "queryable": "answer", "query": "ask", "token": "token",
            "liveliness": "watch"}[op]
    patterns = [k.replace("<camera>", "front") for k in roles.get(role, [])]
    return any(includes(p, key) for p in patterns)


def includes(pattern: str, key: str) -> bool:
    """Does the key expression ``pattern`` include ``key`` (which may have wildcards too)? ``*``: one chunk,
    ``**``: any rest (as the test's keys use them)."""
    p, k = pattern.split("/"), key.split("/")
    for i, chunk in enumerate(p):
        if chunk == "**":
            return True
        if i >= len(k) or k[i] == "**" or (k[i] == "*" and chunk != "*") or (chunk not in ("*", k[i])):
            return False
    return len(k) == len(p)


@pytest.fixture(scope="module")
def pki(tmp_path_factory):
    out = tmp_path_factory.mktemp("pki")
    res = subprocess.run(["bash", str(TLS / "make-certs.sh"), str(out), "router", *IDENTITIES],
                         capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f"openssl could not make the development certificates: {res.stderr.strip()}")
    return out


def client_config(pki, who, port):
    text = (TLS / "host-tls.json5").read_text().replace("CERTS", str(pki / who)).replace("HOST", who)
    return zenoh.Config.from_json5(text.replace("tls/ROUTER:7447", f"tls/127.0.0.1:{port}"))


@pytest.fixture(scope="module")
def router(pki):
    port = free_port()
    conf = acl.router_config(CELL, listen=f"tls/127.0.0.1:{port}", certs=str(pki / "router"),
                             extra={who: SENTINELS for who in IDENTITIES})
    session = zenoh.open(zenoh.Config.from_json5(json.dumps(conf)))
    try:
        yield session, port
    finally:
        session.close()


def full(key):
    return f"demonet/{CELL}/{key}"


def test_the_generated_router_config_and_the_docs_table_are_up_to_date():
    assert (TLS / "router-tls.json5").read_text() == acl.router_config_text(), "python -m demonet.acl"
    doc = (ROOT / "docs" / "deploy.md").read_text()
    assert acl.markdown_table() in doc, "docs/deploy.md: paste `demonet acl --table`"
    rules = acl.access_control("c")["rules"]
    assert acl.access_control("c")["default_permission"] == "deny" and all(r["permission"] == "allow" for r in rules)


def test_a_host_without_a_certificate_gets_no_session(router):
    _session, port = router
    for ep in (f"tls/127.0.0.1:{port}", f"tcp/127.0.0.1:{port}"):
        conf = zenoh.Config()
        conf.insert_json5("mode", '"client"')
        conf.insert_json5("connect/endpoints", json.dumps([ep]))
        conf.insert_json5("scouting/multicast/enabled", "false")
        conf.insert_json5("connect/timeout_ms", "2000")
        with pytest.raises(zenoh.ZError):
            zenoh.open(conf).close()


@pytest.mark.parametrize("who", IDENTITIES)
def test_each_identity_may_do_exactly_what_the_table_allows(router, pki, who):
    rsession, port = router
    got_puts, got_tokens = [], []
    pinged = threading.Event()
    marked = threading.Event()
    # exact keys, as the cell's subscribers declare them (a client is told of a subscription only when the
    # access control lets the declaration out to it, and a wildcard one never is)
    oracle = [rsession.declare_subscriber(full(k), lambda s: got_puts.append(str(s.key_expr)))
              for k in KEYS if "*" not in k]
    oracle.append(rsession.declare_subscriber(full("test/mark"), lambda s: None))  # declared last: the sentinel
    subs = []

    def on_ping(query):
        query.reply(query.key_expr, b"pong")
        query.drop()
        pinged.set()

    subs.append(rsession.declare_queryable(full("test/ping"), on_ping))

    def on_token(sample):
        got_tokens.append(str(sample.key_expr))
        if str(sample.key_expr) == full("test/mark"):
            marked.set()

    subs.append(rsession.liveliness().declare_subscriber(full("**"), on_token))
    outcome = {}
    client = zenoh.open(client_config(pki, who, port))
    try:
        # --- put: once the client knows the router's subscribers (its publisher on the sentinel, declared after
        # them, is matched), each key, then a ping; the router sees a put iff it passed
        pubs = {k: client.declare_publisher(full(k), congestion_control=zenoh.CongestionControl.BLOCK)  # (never
                for k in KEYS if "*" not in k}  # dropped on a loaded machine: a put that passed arrives)
        wait_matched(client.declare_publisher(full("test/mark")))
        for k, pub in pubs.items():
            if allowed(who, "put", k):  # the declarations may reach the client after the sentinel's (a loaded
                wait_matched(pub, what=f"the router's subscriber on {k}")  # machine): known before the put
            pub.put(b"x")
        assert client.get(full("test/ping"), timeout=10) and pinged.wait(10)
        deadline = time.monotonic() + 10  # a put that passed may be handed over after the ping's query
        while time.monotonic() < deadline and not all(full(k) in got_puts for k in pubs if allowed(who, "put", k)):
            client.get(full("test/ping"), timeout=1)  # (a round trip: wait on replies)
        for k in KEYS:
            if "*" not in k:
                outcome[("put", k)] = full(k) in got_puts
        for o in oracle:  # (its own subscribers would match the router's publishers below)
            o.undeclare()
        # --- token: each alive key, then the sentinel token
        tokens = [client.liveliness().declare_token(full(k)) for k in KEYS if "*" not in k]
        mark = client.liveliness().declare_token(full("test/mark"))
        assert marked.wait(10)
        for k in KEYS:
            if "*" not in k:
                outcome[("token", k)] = full(k) in got_tokens
        for r in tokens + [mark]:
            r.undeclare()
        # --- subscribe: declare on each key, then on the sentinel; once the router's publisher on the
        # sentinel is matched, every earlier declaration that passed is in the router's tables
        received = []
        csubs = [client.declare_subscriber(full(k), lambda s, k=k: received.append(k)) for k in KEYS]
        csubs.append(client.declare_subscriber(full("test/mark"), lambda s: received.append("test/mark")))
        wait_matched(rsession.declare_publisher(full("test/mark")))
        for k in KEYS:
            pub = rsession.declare_publisher(full(k.replace("**", "x/y").replace("robot/x/y", "robot/x")))
            outcome[("subscribe", k)] = pub.matching_status.matching
            pub.undeclare()
        for r in csubs:
            r.undeclare()
        # --- queryable: the same, seen by the router's querier
        cq = [client.declare_queryable(full(k), lambda q: (q.reply(q.key_expr, b"r"), q.drop())) for k in KEYS]
        cq.append(client.declare_queryable(full("test/mark"), lambda q: (q.reply(q.key_expr, b"r"), q.drop())))
        wait_matched(rsession.declare_querier(full("test/mark")))
        for k in KEYS:
            key = full(k.replace("**", "x/y").replace("robot/x/y", "robot/x"))
            outcome[("queryable", k)] = any(r.ok is not None for r in rsession.get(key, timeout=5))
        for r in cq:  # (a queryable of its own would answer its own queries below, locally)
            r.undeclare()
        # --- query: the router answers every key; the client gets an answer iff its query passed
        answer = rsession.declare_queryable(full("**"), lambda q: (q.reply(q.key_expr, b"a"), q.drop()))
        for k in KEYS:
            outcome[("query", k)] = any(r.ok is not None for r in client.get(full(k), timeout=5))
        answer.undeclare()
        # --- liveliness: who is alive (the router holds a token)
        probe = rsession.liveliness().declare_token(full("alive/probe"))
        for k in ("alive/**", "**"):
            outcome[("liveliness", k)] = any(r.ok is not None for r in client.liveliness().get(full(k), timeout=5))
        probe.undeclare()
    finally:
        client.close()
        for s in subs:
            s.undeclare()
    wrong = {}
    for (op, k), got in outcome.items():
        want = allowed(who, op, k)
        if op == "query" and "*" in k:
            want = k in acl.ROLES.get(who, {}).get("ask", [])  # a wildcard query: only a rule with that wildcard
        if got != want:
            wrong[(op, k)] = got
    assert not wrong, f"{who}: got (True: passed) where the table says otherwise: {wrong}"
    if who == "intruder":
        assert not any(outcome.values()), outcome


def wait_matched(entity, timeout=10.0, what="the sentinel"):
    done = threading.Event()
    listener = entity.declare_matching_listener(lambda status: status.matching and done.set())
    try:
        if not entity.matching_status.matching:
            assert done.wait(timeout), f"{what} never matched"
    finally:
        listener.undeclare()
