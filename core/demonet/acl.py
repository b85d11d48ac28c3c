"""The cell's access control: default deny, and per certificate identity exactly the traffic its stages need.

:data:`ROLES` is the one table: for each host identity (the common name of its certificate from the cell's CA),
what it does on which key below ``demonet/<cell>/``. :func:`access_control` turns it into the zenoh router's
``access_control`` section (``default_permission: deny``; rules on exact keys, so a declaration with a
wildcard that widens — ``demonet/<cell>/**`` — matches no allow rule and is denied; zenoh does not count a
superset as a match); ``demonet acl --cell C`` prints it, deploy/tls/router-tls.json5 carries it for the cell
``default``, and docs/deploy.md shows the table (tests check both are generated from here).

What each role lets through, at the router (ingress: from the host; egress: to it):

* ``publish``: ``put`` in; ``declare_subscriber`` out (it may learn who listens);
* ``subscribe``: ``declare_subscriber`` in; ``put`` out;
* ``answer`` (a queryable): ``declare_queryable`` in, ``query`` out, ``reply`` in;
* ``ask`` (a querier): ``query`` in, ``reply`` out, ``declare_queryable`` out;
* ``token``: ``liveliness_token`` in;
* ``watch`` (who is alive): ``declare_liveliness_subscriber`` and ``liveliness_query`` in, ``liveliness_token`` out.

A certificate from the cell's CA with any other name gets nothing; so does a host without one (mutual TLS).
"""

from __future__ import annotations

import json
import sys
from typing import Any

# identity -> role -> keys below demonet/<cell>/ ("frames/<camera>" for every camera named)
ROLES: dict[str, dict[str, list[str]]] = {
    "perception": {  # the camera source (or `demonet replay`) and the vision
        "publish": ["frames/<camera>", "observations"],
        "subscribe": ["frames/<camera>", "observations"],  # the vision reads frames; a source its credit
        "answer": ["observations/log", "launch/perception"],  # what the vision reported, for a motion stage
        "token": ["alive/vision", "alive/source", "alive/launch-perception"],
        "watch": ["alive/**"],  # a source sends a stream again to a vision that came back
    },
    "learning": {  # the motion stage, the learner and the planner (and the router)
        "publish": ["motions", "net", "plans"],
        "subscribe": ["observations", "motions"],
        "answer": ["motions/log", "net", "plan", "launch/learning"],
        "ask": ["observations/log", "motions/log", "net", "robot/execute"],  # catching up; the planner's net;
        "token": ["alive/motion", "alive/learner", "alive/planner", "alive/launch-learning",
                  "lease/learner/*"],  # the cell's one learner: the planner takes a net from it only
        "watch": ["alive/**", "lease/**"],
    },
    "robot": {  # the robot stage, and the hardware bridge beside it
        "publish": ["robot/steps"],
        "answer": ["robot/execute", "robot/hw/trajectory", "launch/robot"],
        "ask": ["robot/hw/trajectory", "plan", "net"],
        "token": ["alive/robot", "alive/hw-bridge", "alive/launch-robot",
                  "lease/robot/*"],  # the cell's one robot: a client takes an execution reply from it only
        "watch": ["alive/**", "lease/**"],
    },
    "viewer": {  # `demonet view`, `record`, `status`: reads everything, sends nothing
        "subscribe": ["**"],
        "ask": ["launch/*"],  # each host's launch: what runs, what was given up on
        "watch": ["alive/**", "lease/**"],
    },
}

MESSAGES: dict[str, list[tuple[str, str]]] = {  # role -> (flow, message)
    "publish": [("ingress", "put"), ("egress", "declare_subscriber")],
    "subscribe": [("ingress", "declare_subscriber"), ("egress", "put")],
    "answer": [("ingress", "declare_queryable"), ("egress", "query"), ("ingress", "reply")],
    "ask": [("ingress", "query"), ("egress", "reply"), ("egress", "declare_queryable")],
    "token": [("ingress", "liveliness_token")],
    "watch": [("ingress", "declare_liveliness_subscriber"), ("ingress", "liveliness_query"),
              ("egress", "liveliness_token")],
}


def keys(cell: str, key: str, cameras: list[str]) -> list[str]:
    below = [key.replace("<camera>", c) for c in cameras] if "<camera>" in key else [key]
    return [f"demonet/{cell}/{k}" for k in below]


def access_control(cell: str = "default", cameras: list[str] | None = None,
                   extra: dict[str, dict[str, list[str]]] | None = None) -> dict[str, Any]:
    """The router's ``access_control`` section for ``cell`` (``extra``: more identity -> role -> keys, e.g. a
    test's own)."""
    cameras = cameras or ["front"]
    table: dict[str, dict[str, list[str]]] = {}
    for source in (ROLES, extra or {}):
        for who, roles in source.items():
            for role, ks in roles.items():
                table.setdefault(who, {}).setdefault(role, []).extend(ks)
    rules, subjects, policies = [], [], []
    for who, roles in table.items():
        subjects.append({"id": who, "cert_common_names": [who]})
        ids = []
        for role, ks in roles.items():
            full = sorted({k for key in ks for k in keys(cell, key, cameras)})
            for flow in ("ingress", "egress"):
                msgs = [msg for f, msg in MESSAGES[role] if f == flow]
                if msgs:
                    rid = f"{who}-{role}-{flow}"
                    rules.append({"id": rid, "permission": "allow", "flows": [flow], "messages": msgs,
                                  "key_exprs": full})
                    ids.append(rid)
        policies.append({"id": who, "rules": ids, "subjects": [who]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


HEADER = """// The cell's router over mutual TLS with default-deny access control, generated by demonet.acl for the
// cell "default" (`demonet acl --cell C` for another; the table is in docs/deploy.md). Replace CERTS with
// the router's certificate folder from deploy/tls/make-certs.sh.
"""


def router_config(cell: str = "default", cameras: list[str] | None = None, listen: str = "tls/0.0.0.0:7447",
                  certs: str = "CERTS", extra: dict[str, dict[str, list[str]]] | None = None) -> dict[str, Any]:
    """The whole zenoh config of the cell's router: TLS listener, mutual TLS, :func:`access_control`."""
    return {
        "mode": "router",
        "listen": {"endpoints": [listen]},
        "scouting": {"multicast": {"enabled": False}},
        "transport": {"link": {"tls": {
            "root_ca_certificate": f"{certs}/ca.pem", "listen_private_key": f"{certs}/router.key",
            "listen_certificate": f"{certs}/router.pem", "enable_mtls": True, "verify_name_on_connect": False}}},
        "access_control": access_control(cell, cameras, extra),
    }


def router_config_text(cell: str = "default", cameras: list[str] | None = None) -> str:
    return HEADER + json.dumps(router_config(cell, cameras), indent=1) + "\n"


def markdown_table() -> str:
    """The table docs/deploy.md shows: identity x key x allowed operations."""
    every = []
    for roles in ROLES.values():
        for ks in roles.values():
            every += [k for k in ks if k not in every]
    out = ["| key below `demonet/<cell>/` | " + " | ".join(f"`{w}`" for w in ROLES) + " |",
           "|---|" + "---|" * len(ROLES)]
    for k in every:
        cells = [", ".join(role for role, ks in ROLES[w].items() if k in ks) or "—" for w in ROLES]
        out.append(f"| `{k}` | " + " | ".join(cells) + " |")
    return "\n".join(out)


if __name__ == "__main__":  # python -m demonet.acl: rewrite deploy/tls/router-tls.json5
    from pathlib import Path

    path = Path(__file__).resolve().parents[2] / "deploy" / "tls" / "router-tls.json5"
    path.write_text(router_config_text())
    sys.stdout.write(markdown_table() + "\n")
