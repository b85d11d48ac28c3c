"""The wire format as a third party meets it: a client with only zenoh, msgpack and the shipped JSON Schemas."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from demonet import messages as m
from demonet.testing import free_port
from demonet.wire import SCHEMA_DIR

CLIENT = Path(__file__).resolve().parent / "clients" / "plain_zenoh_client.py"


def test_every_message_names_its_type_and_version_in_its_zenoh_encoding(demonet_bus):
    got = []
    ready = __import__("threading").Event()

    def on_sample(sample):
        got.append(str(sample.encoding))
        ready.set()

    demonet_bus.on_sample(demonet_bus.keys.motions, on_sample)
    pub = demonet_bus.publisher(demonet_bus.keys.motions)
    pub.put(m.DemoBoundary(demo="d", edge="start"))
    assert ready.wait(5)
    assert got == ["application/msgpack;demonet.DemoBoundary/1"] == [m.encoding_of(m.DemoBoundary)]


def test_a_learn_decodes_with_only_zenoh_msgpack_and_the_shipped_schemas(demonet_cmd, paper_videos, tmp_path):
    """Every sample of every key during `demonet learn --connect`, decoded by a client importing nothing
    from demonet, matches its key's shipped schema and carries an encoding naming its message."""
    ep, cell = f"tcp/127.0.0.1:{free_port()}", f"w{free_port()}"
    client = subprocess.Popen([sys.executable, str(CLIENT), ep, cell, str(SCHEMA_DIR)], stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert client.stdout.readline().strip() == "ready", client.stderr.read()
        video = paper_videos["2block-exact"] / "2block-exact.mp4"
        res = subprocess.run([*demonet_cmd, "learn", str(video), "--out", str(tmp_path / "m"), "--quiet",
                              "--connect", ep, "--cell", cell], capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr
        out, err = client.communicate("done\n", timeout=30)
    finally:
        if client.poll() is None:
            client.kill()
    assert client.returncode == 0, err
    report = json.loads(out.strip().splitlines()[-1])
    assert report["imported_demonet"] is False
    keys = report["keys"]
    assert {"frames/<camera>", "observations", "motions", "net"} <= set(keys), keys.keys()
    for key, entry in keys.items():
        assert entry["problems"] == [], (key, entry["problems"])
        assert entry["count"] > 0
    assert set(keys["motions"]["types"]) == {"demo", "motion"}
    assert set(keys["motions"]["encodings"]) == {m.encoding_of(m.DemoBoundary), m.encoding_of(m.MotionEvent)}
    assert keys["net"]["encodings"] == [m.encoding_of(m.NetMsg)]


def channel_schemas():
    """Every JSON channel's schema a recording or `demonet view` gives (name -> schema)."""
    from demonet.record import KEY_TYPES, RAW_SCHEMA
    from demonet.view import ALIVE_SCHEMA
    from demonet.wire import json_schema

    out = {f"demonet.{name}": json_schema(kind, "channel", title=f"demonet.{name}") for _p, kind, name in KEY_TYPES}
    out["demonet.Raw"] = json.loads(RAW_SCHEMA[2])
    out["demonet.Alive"] = ALIVE_SCHEMA
    return out


def foxglove_problems(schema, path="", top=True):
    """What Foxglove Studio's (1.x) and Lichtblick's JSON-Schema reader (parseJsonSchema) would refuse: it
    takes an object with properties, each field one JSON type (no $ref, anyOf, oneOf but of numbers, null or
    tuple keywords), arrays of one item type but arrays, and contentEncoding base64 only on a string field."""
    out = []
    if top and "$schema" not in schema:
        out.append("no $schema")
    if schema.get("type") != "object":
        return out + [f"{path or 'top'}: type {schema.get('type')!r}, not \"object\""]
    if not isinstance(schema.get("properties"), dict):
        return out + [f"{path or 'top'}: no properties"]
    for name, field in schema["properties"].items():
        where = f"{path}.{name}".lstrip(".")
        banned = {"$ref", "anyOf", "allOf", "prefixItems", "$defs", "discriminator"} & set(field)
        if banned or "oneOf" in field:
            out.append(f"{where}: {sorted(banned | ({'oneOf'} & set(field)))}")
            continue
        kind = field.get("type")
        if kind not in ("boolean", "string", "number", "integer", "object", "array"):
            out.append(f"{where}: type {kind!r}")
        elif kind == "string" and field.get("contentEncoding") not in (None, "base64"):
            out.append(f"{where}: contentEncoding {field['contentEncoding']!r}")
        elif kind == "object":
            out += foxglove_problems(field, where, top=False)
        elif kind == "array":
            items = field.get("items")
            if not isinstance(items, dict) or items.get("type") not in ("boolean", "string", "number", "integer",
                                                                          "object"):
                out.append(f"{where}: items {items!r}")
            elif items["type"] == "object":
                out += foxglove_problems(items, where + "[]", top=False)
            elif items.get("contentEncoding") is not None:
                out.append(f"{where}: items with contentEncoding")
    return out


def test_every_channel_schema_is_in_the_dialect_foxglove_and_lichtblick_read():
    import jsonschema

    schemas = channel_schemas()
    assert {"demonet.Frame", "demonet.Observations", "demonet.MotionMsg", "demonet.NetMsg"} <= set(schemas)
    for name, schema in schemas.items():
        assert foxglove_problems(schema) == [], name
        jsonschema.Draft7Validator.check_schema(schema)
    frame = schemas["demonet.Frame"]["properties"]["data"]
    assert frame == {"type": "string", "contentEncoding": "base64"}  # as the JSON channel carries it
    # and the reader's check is no formality: msgspec's own schemas fail it
    import msgspec

    assert foxglove_problems(msgspec.json.schema(m.Observations))


def test_recorded_messages_convert_to_the_channel_json_and_back_and_match_both_schemas():
    """Every message of the shipped recordings: its channel JSON matches the channel's schema and converts back
    to the message, field for field; the MessagePack as it travelled, decoded by a generic decoder, matches the
    key's shipped wire schema (binary as bytes)."""
    import jsonschema
    import msgpack
    import msgspec

    from demonet.record import read_messages, type_of
    from demonet.wire import from_channel, json_schema, to_channel

    wire = {p.name: json.loads(p.read_text()) for p in SCHEMA_DIR.glob("*.json")}
    seen = set()
    for name in ("2block-exact", "3block-exact"):
        for topic, _t, data in read_messages(Path(__file__).parent / "data" / f"{name}.mcap"):
            kind = type_of(topic)
            msg = m.decode(kind, data)
            doc = to_channel(msg, kind)
            jsonschema.validate(json.loads(doc), json_schema(kind, "channel"))
            assert from_channel(doc, kind) == msg
            file = "frames_camera.json" if topic.startswith("frames/") else topic.replace("/", "_") + ".json"
            jsonschema.Draft7Validator(wire[file]).validate(msgpack.unpackb(data))
            seen.add(type(msg).__name__)
    assert {"Frame", "Observations", "MotionEvent", "DemoBoundary", "NetMsg"} <= seen
    # the shapes the channel dialect changes, and JSON of recordings made before it (the wire's shapes)
    net = m.NetMsg(revision=1, places=[], transitions=[m.NetTransition(id="t1", kind="k", label="l",
                                                                       inputs=[m.NetArc("p1", 1)], outputs=[])])
    reply = m.PlanReply(ok=True, shortest_plans=[["t1", "t2"], ["t3"]])
    for msg in (net, reply, m.StepEvent(robot="r", index=0, replan=["t1"]), m.StepEvent(robot="r", index=1)):
        kind = type(msg)
        doc = json.loads(to_channel(msg, kind))
        jsonschema.validate(doc, json_schema(kind, "channel"))
        assert from_channel(to_channel(msg, kind), kind) == msg == from_channel(msgspec.json.encode(msg), kind)
    assert json.loads(to_channel(net, m.NetMsg))["transitions"][0]["inputs"] == [{"place": "p1", "weight": 1}]
    assert json.loads(to_channel(reply, m.PlanReply))["shortest_plans"][1] == {"values": ["t3"]}


def npm_tool(package, tmp_path_factory):
    """``package`` installed with npm into a cache folder (once); the folder for NODE_PATH."""
    import os
    import shutil

    if shutil.which("node") is None or shutil.which("npm") is None:
        pytest.skip("needs node and npm (Debian: apt-get install nodejs npm)")
    cache = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "demonet" / "npm"
    name = package.rsplit("@", 1)[0]
    if not (cache / "node_modules" / name).is_dir():
        cache.mkdir(parents=True, exist_ok=True)
        res = subprocess.run(["npm", "install", "--prefix", str(cache), "--no-audit", "--no-fund", package],
                             capture_output=True, text=True, timeout=300)
        assert res.returncode == 0, res.stderr
    return cache / "node_modules"


def test_every_schema_compiles_in_ajvs_strict_mode(tmp_path_factory):
    """The shipped wire schemas and every channel's schema, compiled by ajv 8 with every strict option an error
    (unknown keywords, union types, tuples without bounds, ...)."""
    import os

    node_path = npm_tool("ajv@8", tmp_path_factory)
    docs = {f"wire:{p.name}": json.loads(p.read_text()) for p in SCHEMA_DIR.glob("*.json")}
    docs.update({f"channel:{k}": v for k, v in channel_schemas().items()})
    res = subprocess.run(["node", str(Path(__file__).parent / "tools" / "ajv_strict.js"), "-"], input=json.dumps(docs),
                         capture_output=True, text=True, timeout=60, env={**os.environ, "NODE_PATH": str(node_path)})
    assert res.returncode == 0, res.stderr
    result = json.loads(res.stdout)
    assert len(result) == len(docs) and {k: v for k, v in result.items() if v is not None} == {}
