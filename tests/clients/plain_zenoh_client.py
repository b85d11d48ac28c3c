"""A client of a demonet cell written as a third party would: zenoh, a generic MessagePack decoder and the
JSON Schemas demonet ships — nothing imported from demonet.

    python plain_zenoh_client.py ENDPOINT CELL SCHEMA_DIR

Listens on ENDPOINT, subscribes to every key of the cell, prints ``ready``; decodes and checks every
sample until a line arrives on stdin and the stream's end has come (a frame with ``eos``, the motion
stage's end-of-demonstration boundary: a slow client may still be behind), then prints one JSON line: per key, how many samples, their
encodings, and every problem found (a sample that does not decode, does not match its key's schema, or
whose encoding does not name its message)."""

import json
import sys
import threading
from pathlib import Path

import jsonschema
import msgpack
import zenoh


def tags_of(schema, name):
    """The ``type`` tags the schema gives the message called ``name`` (its ``title``), wherever it is."""
    if isinstance(schema, dict):
        if schema.get("title") == name and "type" in schema.get("properties", {}):
            return schema["properties"]["type"].get("enum", [])
        for value in schema.values():
            found = tags_of(value, name)
            if found:
                return found
    elif isinstance(schema, list):
        for value in schema:
            found = tags_of(value, name)
            if found:
                return found
    return []


def schema_file(below_cell: str) -> str:
    """``frames/front`` -> ``frames_camera.json``, ``robot/steps`` -> ``robot_steps.json``."""
    if below_cell.startswith("frames/"):
        return "frames_camera.json"
    return below_cell.replace("/", "_") + ".json"


def main() -> int:
    endpoint, cell, schema_dir = sys.argv[1:4]
    schemas = {p.name: json.loads(p.read_text()) for p in Path(schema_dir).glob("*.json")}
    prefix = f"demonet/{cell}/"
    seen: dict[str, dict] = {}
    lock = threading.Lock()
    ends = {"frames": threading.Event(), "motions": threading.Event()}

    received = []

    def on_sample(sample):  # zenoh's thread: only keep it (a slow callback holds the sender up)
        key = str(sample.key_expr)[len(prefix):]
        payload = sample.payload.to_bytes()
        received.append((key, str(sample.encoding), payload))
        if key.startswith("frames/") and payload and msgpack.unpackb(payload).get("eos") is True:
            ends["frames"].set()
        if key == "motions" and msgpack.unpackb(payload).get("edge") == "end":
            ends["motions"].set()

    def check(key, encoding, payload):
        kind = "frames/<camera>" if key.startswith("frames/") else key
        problems = []
        try:
            doc = msgpack.unpackb(payload, raw=False)
        except Exception as exc:
            doc, problems = None, [f"{key}: not MessagePack: {exc}"]
        schema = schemas.get(schema_file(key))
        if schema is None:
            problems.append(f"{key}: no schema file {schema_file(key)}")
        elif doc is not None:
            try:
                # the decoded MessagePack as it is: binary is bytes, which the schemas leave untyped
                jsonschema.Draft7Validator(schema).validate(doc)
            except jsonschema.ValidationError as exc:
                problems.append(f"{key}: does not match its schema: {exc.message}")
        if doc is not None and isinstance(doc, dict):
            # the encoding names the message type (its "type" tag, CamelCase) and the schema version
            want = "application/msgpack;demonet."
            name, _, version = encoding[len(want):].partition("/")
            tags = tags_of(schema or {}, name)
            if not encoding.startswith(want) or version != str(doc.get("schema")) or doc.get("type") not in tags:
                problems.append(f"{key}: encoding {encoding!r} does not name the message {doc.get('type')!r} "
                                f"and its version")
        with lock:
            entry = seen.setdefault(kind, {"count": 0, "encodings": [], "types": [], "problems": []})
            entry["count"] += 1
            if encoding not in entry["encodings"]:
                entry["encodings"].append(encoding)
            if isinstance(doc, dict) and doc.get("type") not in entry["types"]:
                entry["types"].append(doc.get("type"))
            entry["problems"] += problems[:3]

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", json.dumps([endpoint]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    session = zenoh.open(conf)
    try:
        sub = session.declare_subscriber(f"{prefix}**", on_sample)
        print("ready", flush=True)
        sys.stdin.readline()
        for name, ended in ends.items():
            if not ended.wait(120):
                print(f"no end of the stream on {name}", file=sys.stderr)
        sub.undeclare()
    finally:
        session.close()
    for item in received:
        check(*item)
    with lock:
        print(json.dumps({"keys": seen, "imported_demonet": any(m.startswith("demonet") for m in sys.modules)}),
              flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
