"""The wire format, from the message types themselves: the reference docs/wire.md and the JSON Schemas
shipped in the package (``demonet/schemas/<key>.json``) are generated from here (``python -m
demonet.contract.wire``; a test fails when either is out of date), and ``demonet schema [KEY]`` prints a key's
JSON Schema. A client in any language that speaks zenoh and MessagePack needs nothing else.

Two JSON Schema dialects come from the same types, both draft-07 with ``$schema`` declared, every
object inline (no ``$ref``) and strict-mode valid for ajv:

* **wire** (:func:`json_schema` ``dialect="wire"``, the shipped files): the MessagePack map exactly as it
  travels: ``nil`` where a field may be absent (``anyOf`` with ``null``), an array-like struct as a
  fixed-length array, a tagged union as ``oneOf``, binary as MessagePack bin (``contentEncoding``
  ``binary``, no JSON type: a generic decoder gives bytes);
* **channel** (``dialect="channel"``, what recordings and ``demonet view`` give each JSON channel): the
  dialect Foxglove's and Lichtblick's JSON-Schema readers take, a flat object at the top, one JSON type
  per field, no ``$ref``, ``anyOf``/``oneOf``, ``null`` or tuple keywords: a field that is nil is left
  out, an array-like struct is an object, a list of lists is a list of ``{"values": [...]}``, a tagged
  union is one object with the fields of every member, binary is base64 text (``contentEncoding``
  ``base64``). :func:`to_channel` and :func:`from_channel` convert a message to and from that JSON,
  losslessly.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import msgspec

from . import messages as m
from .keyspace import COMMANDS as COMMANDS_OF, KEYSPACE, STAGES as STAGES_OF, KeySpace

# key below demonet/<cell>/, how it is used, what travels (request type, reply type for queries), QoS: from the
# key-space's one declaration (demonet.contract.keyspace)
def keys_of(space: KeySpace = KEYSPACE) -> list[tuple[str, str, Any, Any, str]]:
    return [(k.pattern, k.use, k.payload, k.reply, k.note) for k in space.keys]


KEYS = keys_of()


def name_of(kind: Any) -> str:
    return "MotionMsg" if kind is m.MotionMsg else kind.__name__


DRAFT = "http://json-schema.org/draft-07/schema#"
WRAP = "values"  # the channel dialect's name for the inner list of a list of lists


def _doc(cls: Any) -> str:
    doc = (cls.__doc__ or "").strip().split("\n\n")[0]
    return "" if doc.startswith(("A base class", "Structs")) else " ".join(doc.split())


def _members(t: Any) -> list[Any]:
    """The struct types of a union of structs (a tagged union such as MotionMsg), else []."""
    if isinstance(t, msgspec.inspect.UnionType):
        structs = [x for x in t.types if isinstance(x, msgspec.inspect.StructType)]
        if len(structs) > 1 and len(structs) == len(t.types):
            return structs
    return []


def _nullable(t: Any) -> Any | None:
    """``X`` of ``X | None`` (None if ``t`` is no such union)."""
    if isinstance(t, msgspec.inspect.UnionType):
        rest = [x for x in t.types if not isinstance(x, msgspec.inspect.NoneType)]
        if len(rest) == 1 and len(rest) < len(t.types):
            return rest[0]
    return None


def _default(f: Any) -> Any:
    return f.default if f.default is not msgspec.NODEFAULT else f.default_factory()


def _fields(info: Any, dialect: str) -> dict[str, Any]:
    props, required = {}, []
    for f in info.fields:
        sub = _schema_of(f.type, dialect)
        if info.tag_field is not None and f.encode_name == info.tag_field:
            pass
        elif not f.required and not isinstance(_default(f), bytes) and _default(f) is not None:
            sub = {**sub, "default": _default(f)}
        props[f.encode_name] = sub
        if f.required:
            required.append(f.encode_name)
    if info.tag_field is not None:
        props = {info.tag_field: {"type": "string", "enum": [info.tag]}, **props}
        required.insert(0, info.tag_field)
    return {"properties": props, "required": required}


def _struct(info: Any, dialect: str) -> dict[str, Any]:
    out: dict[str, Any] = {"title": info.cls.__name__}
    if _doc(info.cls):
        out["description"] = _doc(info.cls)
    fields = _fields(info, dialect)
    if dialect == "wire" and info.array_like:
        items = [fields["properties"][f.encode_name] for f in info.fields]
        return {**out, "type": "array", "items": items, "minItems": len(items), "maxItems": len(items),
                "additionalItems": False}
    return {**out, "type": "object", "properties": fields["properties"], "required": fields["required"],
            "additionalProperties": False}


def _merged(members: list[Any], dialect: str) -> dict[str, Any]:
    """One object with the fields of every member of a tagged union (the channel dialect has no oneOf)."""
    props: dict[str, Any] = {}
    required: set[str] | None = None
    for info in members:
        fields = _fields(info, dialect)
        for name, sub in fields["properties"].items():
            if name == info.tag_field:
                tags = props.get(name, {"type": "string", "enum": []})["enum"] + [info.tag]
                props[name] = {"type": "string", "enum": tags}
            elif name in props and props[name] != sub:
                raise TypeError(f"{name} differs between the members of a union: no flat schema")
            else:
                props[name] = sub
        required = set(fields["required"]) if required is None else required & set(fields["required"])
    names = " or ".join(info.cls.__name__ for info in members)
    return {"title": names, "description": f"{names}, told apart by `{members[0].tag_field}`",
            "type": "object", "properties": props, "required": [n for n in props if n in (required or set())],
            "additionalProperties": False}


def _schema_of(t: Any, dialect: str) -> dict[str, Any]:
    I = msgspec.inspect
    if isinstance(t, I.StructType):
        return _struct(t, dialect)
    members = _members(t)
    if members:
        if dialect == "wire":
            return {"oneOf": [_struct(x, dialect) for x in members]}
        return _merged(members, dialect)
    inner = _nullable(t)
    if inner is not None:  # the channel dialect leaves a nil field out
        return {"anyOf": [_schema_of(inner, dialect), {"type": "null"}]} if dialect == "wire" else \
            _schema_of(inner, dialect)
    if isinstance(t, I.ListType):
        item = _schema_of(t.item_type, dialect)
        if dialect == "channel" and item.get("type") == "array":
            item = {"type": "object", "properties": {WRAP: item}, "required": [WRAP], "additionalProperties": False}
        return {"type": "array", "items": item}
    if isinstance(t, I.TupleType):
        items = [_schema_of(x, dialect) for x in t.item_types]
        n = len(items)
        if all(x == items[0] for x in items):
            return {"type": "array", "items": items[0], "minItems": n, "maxItems": n}
        if dialect == "channel":
            raise TypeError("a tuple of mixed types has no flat schema")
        return {"type": "array", "items": items, "minItems": n, "maxItems": n, "additionalItems": False}
    if isinstance(t, I.DictType):
        return {"type": "object", "properties": {}, "additionalProperties": _schema_of(t.value_type, dialect)}
    if isinstance(t, I.LiteralType):
        return {"type": "string", "enum": list(t.values)}
    if isinstance(t, I.BytesType):
        if dialect == "wire":
            return {"contentEncoding": "binary", "description": "MessagePack bin (raw bytes)"}
        return {"type": "string", "contentEncoding": "base64"}
    simple = {"StrType": "string", "IntType": "integer", "FloatType": "number", "BoolType": "boolean"}
    if type(t).__name__ in simple:
        return {"type": simple[type(t).__name__]}
    raise TypeError(f"no JSON Schema for {t}")


def json_schema(kind: Any, dialect: str = "wire", title: str | None = None) -> dict[str, Any]:
    """The draft-07 JSON Schema of a message type (see the module's docstring for the two dialects)."""
    if dialect not in ("wire", "channel"):
        raise ValueError(f"no dialect {dialect!r} (wire, channel)")
    out = _schema_of(msgspec.inspect.type_info(kind), dialect)
    if title is not None:
        out["title"] = title
    return {"$schema": DRAFT, **out}


def _to_doc(value: Any, t: Any) -> Any:
    """msgspec's builtins of a value of type ``t`` -> the channel dialect's JSON value."""
    I = msgspec.inspect
    if value is None:
        return None
    members = _members(t)
    if members:
        tag = value.get(members[0].tag_field)
        t = next((x for x in members if x.tag == tag), members[0])
    inner = _nullable(t)
    if inner is not None:
        return _to_doc(value, inner)
    if isinstance(t, I.StructType):
        if t.array_like:
            value = {f.encode_name: v for f, v in zip(t.fields, value)}
        by_name = {f.encode_name: f.type for f in t.fields}
        return {k: _to_doc(v, by_name[k]) if k in by_name else v for k, v in value.items() if v is not None}
    if isinstance(t, I.ListType):
        items = [_to_doc(v, t.item_type) for v in value]
        if isinstance(t.item_type, (I.ListType, I.TupleType)):
            return [{WRAP: v} for v in items]
        return items
    if isinstance(t, I.DictType):
        return {k: _to_doc(v, t.value_type) for k, v in value.items()}
    return value


def _from_doc(value: Any, t: Any) -> Any:
    """The inverse of :func:`_to_doc`; takes the wire's own shapes too (recordings made before the channel
    dialect kept array-like structs as arrays and lists of lists as such)."""
    I = msgspec.inspect
    if value is None:
        return None
    members = _members(t)
    if members and isinstance(value, dict):
        tag = value.get(members[0].tag_field)
        t = next((x for x in members if x.tag == tag), members[0])
    inner = _nullable(t)
    if inner is not None:
        return _from_doc(value, inner)
    if isinstance(t, I.StructType) and isinstance(value, dict):
        by_name = {f.encode_name: f.type for f in t.fields}
        value = {k: _from_doc(v, by_name[k]) if k in by_name else v for k, v in value.items()}
        if t.array_like:
            names = [f.encode_name for f in t.fields]
            out = [value[n] for n in names if n in value]
            return out
        return value
    if isinstance(t, I.ListType) and isinstance(value, list):
        if isinstance(t.item_type, (I.ListType, I.TupleType)):
            value = [v[WRAP] if isinstance(v, dict) and WRAP in v else v for v in value]
        return [_from_doc(v, t.item_type) for v in value]
    if isinstance(t, I.DictType) and isinstance(value, dict):
        return {k: _from_doc(v, t.value_type) for k, v in value.items()}
    return value


def to_channel(msg: Any, kind: Any) -> bytes:
    """A message as its JSON channel carries it (the channel dialect; binary as base64)."""
    return msgspec.json.encode(_to_doc(msgspec.to_builtins(msg), msgspec.inspect.type_info(kind)))


def from_channel(data: bytes, kind: Any) -> Any:
    """A JSON channel's message back as the message (``kind``: its type); raises msgspec's errors."""
    return msgspec.convert(_from_doc(msgspec.json.decode(data), msgspec.inspect.type_info(kind)), kind)


def schema(key: str, space: KeySpace = KEYSPACE) -> dict[str, Any]:
    """The wire JSON Schema of what travels on ``key`` (below the cell; ``frames/front`` matches
    ``frames/<camera>``). A query key whose request and reply differ: one schema whose ``definitions`` are
    ``request`` and ``reply``."""
    keys = keys_of(space)
    for k, _use, req, rep, _qos in keys:
        pattern = k.split("<")[0]
        if key == k or (("<" in k) and key.startswith(pattern)) or key == k.split("/<")[0]:
            kinds = [t for t in (req, rep) if t is not None]
            if not kinds:
                raise ValueError(f"nothing but a liveliness token travels on {k}")
            if len(kinds) == 2 and kinds[0] is not kinds[1]:
                parts = {}
                for part, kind in zip(("request", "reply"), kinds):
                    sub = json_schema(kind)
                    del sub["$schema"]
                    parts[part] = sub
                return {"$schema": DRAFT, "title": k, "description": f"the query on {k}: definitions/request "
                        "is what is sent, definitions/reply what comes back", "definitions": parts}
            return json_schema(kinds[0], title=name_of(kinds[0]) if kinds[0] is m.MotionMsg else None)
    raise ValueError(f"no such key {key!r}; keys: {', '.join(k for k, *_ in keys)}")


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


def _structs(space: KeySpace = KEYSPACE) -> list[type]:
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

    for _k, _u, req, rep, _q in keys_of(space):
        for kind in (req, rep):
            if kind is not None:
                visit(msgspec.inspect.type_info(kind))
    return seen


def markdown(space: KeySpace = KEYSPACE) -> str:
    out = ["# The wire format", "",
           "Generated from the key-space's declaration (`demonet.contract.keyspace`) and the message types",
           "(`demonet.contract.messages`) by `python -m demonet.contract.wire` (a test fails when this file is out of",
           "date). Every key is below `demonet/<cell>/`. Payloads are MessagePack maps (msgspec structs);",
           f"this is schema version **{m.SCHEMA}**.", "",
           "**Rules.** Every top-level message has a `type` field (the tag below) and a `schema` field (the",
           f"version, {m.SCHEMA}); a receiver rejects a message with another version or an unknown field. Structs",
           "marked *(array)* travel as MessagePack arrays of their fields in order, not maps (`TrajectoryPoint`,",
           "`NetArc`). Images are MessagePack binary. A query's answer is an ordinary reply carrying the reply",
           "type, with `ok=false` and `error` when the request was understood but failed (no plan, a step not",
           "done); a request that could not be decoded, or a plugin that raised, gets a zenoh *error reply* whose",
           "payload is one line of plain text.", "",
           "**Versions in one cell.** A field added with a default (`PlanRequest.goal`, `PlanReply.goal`,",
           "`ExecuteRequest.goal_mode`, `Observations.regions`) is read from an older sender as its default; but",
           "every message of a newer sender carries it, and an older receiver refuses the unknown field: in a",
           "cell of mixed versions, upgrade the hosts that answer (the planner's, the robot's) before the ones",
           "that ask, the hosts that read observations (motion, learner, recorder, view) before the vision's,",
           "and replay a recording with a demonet at least as new as the one that made it.", "",
           "**Encodings.** Every put, query payload and reply carries the zenoh encoding",
           f"`{m.ENCODING_PREFIX}<Type>/<version>` (`{m.encoding_of(m.Frame)}`, "
           f"`{m.encoding_of(m.MotionEvent)}`, ...): the",
           "message's type and schema version, readable before decoding. Error replies are `text/plain`. There",
           "are no attachments.", "",
           "**Schemas.** Each key's JSON Schema ships in the package as `demonet/schemas/<key>.json` (`/` and",
           "`<camera>` as `_`: `frames_camera.json`, `robot_execute.json`; a query key's file has its request and",
           "reply as `definitions/request` and `definitions/reply`), and `demonet schema KEY` prints it. They are",
           "draft-07 (`$schema` declared), every object inline (no `$ref`), and compile in ajv's strict mode. They",
           "describe the MessagePack map as it travels: a field that may be nil is `anyOf` it and `null`; an",
           "*(array)* struct is a fixed-length array; `MotionMsg` is `oneOf` its two messages; a binary field",
           "(`Frame.data`) is `{\"contentEncoding\": \"binary\"}` with no JSON type, since MessagePack bin has",
           "none (a generic decoder gives bytes, which the schema accepts as they are).", "",
           "**Recordings and the live view** (`demonet record`, `demonet view`) carry each message as JSON in",
           "another dialect of the same types, the one Foxglove's and Lichtblick's JSON-Schema readers take (the",
           "channel's schema, `demonet.<Type>`): a flat object at the top, one JSON type per field, no `$ref`,",
           "`anyOf`/`oneOf`, `null` or tuple keywords. There a nil field is left out, an *(array)* struct is an",
           "object of its fields (`{\"place\": \"p1\", \"weight\": 1}`), a list of lists is a list of",
           "`{\"values\": [...]}` (`PlanReply.shortest_plans`, `HwTrajectory.positions`), `MotionMsg` is one",
           "object with the fields of both messages, and binary is base64 text (`contentEncoding` `base64`).",
           "`demonet.contract.wire.to_channel` and `from_channel` convert, losslessly; replay reads this JSON, the JSON",
           "of recordings made before it (the wire's shapes), and the MessagePack of the first recordings.", "",
           "## Keys", "",
           "*Hosts* are the certificate identities of the router's default-deny access control (docs/deploy.md):",
           "what each may do on the key (`publish`, `subscribe`, `answer` a query, `ask` one, hold a liveliness",
           "`token`, `watch` tokens); anything else is denied.", "",
           "| key | use | payload | reply | QoS / who | hosts |", "|---|---|---|---|---|---|"]
    for key in space.keys:
        req, rep = key.payload, key.reply
        out.append(f"| `{key.pattern}` | {key.use} | {f'`{name_of(req)}`' if req is not None else '—'} | "
                   f"{f'`{name_of(rep)}`' if rep is not None else '—'} | {key.note} | {space.who(key)} |")
    out += ["", "`MotionMsg` is `MotionEvent` or `DemoBoundary`, told apart by `type`. A recording keeps what is",
            "put on " + ", ".join(f"`{k.pattern}`" for k in space.recorded) + ".", "",
            "**Liveliness names.** The name on `alive/<stage>` says what holds the token, in the first of these",
            "forms it has (`<stage>`: " + ", ".join(f"`{s}`" for s in STAGES_OF) + "; `<command>`: "
            + ", ".join(f"`{c}`" for c in COMMANDS_OF) + "; any other part a name):", "",
            "| name | kind | what holds it |", "|---|---|---|"]
    out += [f"| `{f.form}` | {f.kind} | {f.note} |" for f in space.alive_forms]
    out += ["", "## Messages", ""]
    for cls in _structs(space):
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


def schema_files(space: KeySpace = KEYSPACE) -> dict[str, str]:
    """The shipped schema files: file name -> text (see the module's docstring)."""
    out = {}
    for k, _use, req, rep, _qos in keys_of(space):
        if req is None and rep is None:
            continue
        name = k.replace("<", "").replace(">", "").replace("/", "_") + ".json"
        out[name] = json.dumps(schema(k.split("/<")[0] if "<" in k else k, space), indent=1,
                               sort_keys=True) + "\n"
    return out


SCHEMA_DIR = Path(__file__).resolve().parents[1] / "schemas"  # demonet/schemas, where clients have found them
DOC = Path(__file__).resolve().parents[3] / "docs" / "wire.md"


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
