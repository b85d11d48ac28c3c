"""The wire format, from the message types themselves: the reference docs/wire.md and the JSON Schemas
shipped in the package (``demonet/schemas/<key>.json``) are generated from here (``python -m
demonet.wire``; a test fails when either is out of date), and ``demonet schema [KEY]`` prints a key's
JSON Schema. A client in any language that speaks zenoh and MessagePack needs nothing else."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import msgspec

from . import messages as m

# key below demonet/<cell>/, how it is used, what travels (request type, reply type for queries), QoS
KEYS: list[tuple[str, str, Any, Any, str]] = [
    ("frames/<camera>", "put", m.Frame, None,
     "RELIABLE; live cameras DROP under congestion (their end-of-demonstration marks BLOCK); files and recordings "
     "BLOCK, with credit from observations"),
    ("observations", "put", m.Observations, None, "RELIABLE + BLOCK"),
    ("observations/log", "query", None, m.ObservationsLog, "the vision stage answers with its recent starts, "
     "motions and ends of demonstrations"),
    ("motions", "put", m.MotionMsg, None, "RELIABLE + BLOCK"),
    ("motions/log", "query", None, m.MotionLog, "the motion stage answers with every motion message it sent"),
    ("net", "put and query", m.NetMsg, m.NetMsg, "put after every change; a query (no payload) gets the latest"),
    ("plan", "query", m.PlanRequest, m.PlanReply, "the planner host answers"),
    ("robot/execute", "query", m.ExecuteRequest, m.ExecuteReply, "the robot stage answers (the core executor)"),
    ("plans", "put", m.PlanReply, None, "RELIABLE + BLOCK; the planner host (or `demonet plan --cell`) puts every "
     "plan it answers with, for watchers"),
    ("robot/steps", "put", m.StepEvent, None, "RELIABLE + BLOCK; the robot stage (or `demonet imitate --cell`) puts "
     "each step, re-plan and end of a run, for watchers"),
    ("robot/hw/trajectory", "query", m.HwTrajectory, m.HwAck, "the hardware bridge answers the hardware stub"),
    ("launch/<host>", "query", None, m.LaunchStatus, "`demonet launch` answers with its stages' states, given-up "
     "ones included (`demonet status` asks)"),
    ("alive/<stage>", "liveliness token", None, None, "one per running stage; gone when it stops or dies"),
]


def name_of(kind: Any) -> str:
    return "MotionMsg" if kind is m.MotionMsg else kind.__name__


def schema(key: str) -> dict[str, Any]:
    """The JSON Schema of what travels on ``key`` (below the cell; ``frames/front`` matches ``frames/<camera>``)."""
    for k, _use, req, rep, _qos in KEYS:
        pattern = k.split("<")[0]
        if key == k or (("<" in k) and key.startswith(pattern)) or key == k.split("/<")[0]:
            kinds = [t for t in (req, rep) if t is not None]
            if not kinds:
                raise ValueError(f"nothing but a liveliness token travels on {k}")
            if len(kinds) == 2 and kinds[0] is not kinds[1]:
                return {"request": msgspec.json.schema(kinds[0]), "reply": msgspec.json.schema(kinds[1])}
            return msgspec.json.schema(kinds[0])
    raise ValueError(f"no such key {key!r}; keys: {', '.join(k for k, *_ in KEYS)}")


def _type(t: Any) -> str:
    if isinstance(t, msgspec.inspect.StructType):
        return f"`{t.cls.__name__}`" + (" (array)" if t.array_like else "")
    if isinstance(t, msgspec.inspect.ListType):
        return f"list of {_type(t.item_type)}"
    if isinstance(t, msgspec.inspect.DictType):
        return f"map {_type(t.key_type)} -> {_type(t.value_type)}"
    if isinstance(t, msgspec.inspect.UnionType):
        return " or ".join(_type(x) for x in t.types)
    if isinstance(t, msgspec.inspect.TupleType):
        return "array [" + ", ".join(_type(x) for x in t.item_types) + "]"
    if isinstance(t, msgspec.inspect.LiteralType):
        return " or ".join(json.dumps(v) for v in t.values)
    return {"StrType": "string", "IntType": "int", "FloatType": "float", "BoolType": "bool",
            "BytesType": "binary (MessagePack bin)", "NoneType": "nil", "AnyType": "any"}.get(type(t).__name__,
                                                                                             type(t).__name__)


def _structs() -> list[type]:
    seen: list[type] = []

    def visit(t: Any) -> None:
        if isinstance(t, msgspec.inspect.StructType):
            if t.cls not in seen:
                seen.append(t.cls)
                for f in t.fields:
                    visit(f.type)
        for attr in ("item_type", "key_type", "value_type"):
            if hasattr(t, attr):
                visit(getattr(t, attr))
        for x in getattr(t, "types", ()) + getattr(t, "item_types", ()):
            visit(x)

    for _k, _u, req, rep, _q in KEYS:
        for kind in (req, rep):
            if kind is not None:
                visit(msgspec.inspect.type_info(kind))
    return seen


def markdown() -> str:
    out = ["# The wire format", "",
           "Generated from `demonet.messages` by `python -m demonet.wire` (a test fails when this file is out of",
           "date). Every key is below `demonet/<cell>/`. Payloads are MessagePack maps (msgspec structs);",
           f"this is schema version **{m.SCHEMA}**.", "",
           "**Rules.** Every top-level message has a `type` field (the tag below) and a `schema` field (the",
           f"version, {m.SCHEMA}); a receiver rejects a message with another version or an unknown field. Structs",
           "marked *(array)* travel as MessagePack arrays of their fields in order, not maps (`TrajectoryPoint`,",
           "`NetArc`). Images are MessagePack binary. A query's answer is an ordinary reply carrying the reply",
           "type, with `ok=false` and `error` when the request was understood but failed (no plan, a step not",
           "done); a request that could not be decoded, or a plugin that raised, gets a zenoh *error reply* whose",
           "payload is one line of plain text.", "",
           "**Encodings.** Every put, query payload and reply carries the zenoh encoding",
           f"`{m.ENCODING_PREFIX}<Type>/<version>` (`{m.encoding_of(m.Frame)}`, "
           f"`{m.encoding_of(m.MotionEvent)}`, ...): the",
           "message's type and schema version, readable before decoding. Error replies are `text/plain`. There",
           "are no attachments.", "",
           "**Schemas.** Each key's JSON Schema (the MessagePack map decoded, binary fields as bytes) ships in",
           "the package as `demonet/schemas/<key>.json` (`/` and `<camera>` as `_`: `frames_camera.json`,",
           "`robot_execute.json`; a query key's file has `request` and `reply`), and `demonet schema KEY`",
           "prints it.", "",
           "## Keys", "", "| key | use | payload | reply | QoS / who |", "|---|---|---|---|---|"]
    for k, use, req, rep, qos in KEYS:
        out.append(f"| `{k}` | {use} | {f'`{name_of(req)}`' if req is not None else '—'} | "
                   f"{f'`{name_of(rep)}`' if rep is not None else '—'} | {qos} |")
    out += ["", "`MotionMsg` is `MotionEvent` or `DemoBoundary`, told apart by `type`.", "", "## Messages", ""]
    for cls in _structs():
        info = msgspec.inspect.type_info(cls)
        tag = f" — `type`: `{json.dumps(info.tag)[1:-1]}`" if info.tag is not None else ""
        out += [f"### `{cls.__name__}`{tag}" + (" (array)" if info.array_like else ""), ""]
        doc = (cls.__doc__ or "").strip().split("\n\n")[0].replace("\n", " ")
        if doc and not doc.startswith(("A base class", "Structs")):
            out += [" ".join(doc.split()), ""]
        out += ["| field | type | default |", "|---|---|---|"]
        for f in info.fields:
            default = "required" if f.required else json.dumps(f.default if f.default is not msgspec.NODEFAULT
                                                                else f.default_factory(), default=str)
            out.append(f"| `{f.encode_name}` | {_type(f.type)} | {default} |")
        out.append("")
    return "\n".join(out)


def schema_files() -> dict[str, str]:
    """The shipped schema files: file name -> text (see the module's docstring)."""
    out = {}
    for k, _use, req, rep, _qos in KEYS:
        if req is None and rep is None:
            continue
        name = k.replace("<", "").replace(">", "").replace("/", "_") + ".json"
        out[name] = json.dumps(schema(k.split("/<")[0] if "<" in k else k), indent=1, sort_keys=True) + "\n"
    return out


SCHEMA_DIR = Path(__file__).resolve().parent / "schemas"
DOC = Path(__file__).resolve().parents[2] / "docs" / "wire.md"


def write() -> None:
    """Write docs/wire.md (in a source tree) and the package's schema files."""
    SCHEMA_DIR.mkdir(exist_ok=True)
    for old in SCHEMA_DIR.glob("*.json"):
        old.unlink()
    for name, text in schema_files().items():
        (SCHEMA_DIR / name).write_text(text)
    if DOC.parent.is_dir():
        DOC.write_text(markdown())


if __name__ == "__main__":
    if sys.argv[1:] == ["--stdout"]:
        sys.stdout.write(markdown())
    else:
        write()
