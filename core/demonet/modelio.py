"""The model folder on disk: ``model.json`` (the truth), ``net.pnml``, pictures.

Every file is written atomically (temporary file in the same folder, fsync,
``os.replace``), so a crash or a kill during a write leaves the previous version.
``model.json`` is the truth and is written first; ``net.pnml`` is derived from it and
written after, so a kill between the two leaves a PNML at most one change behind, never
ahead of the model (the learner's next change brings it up to date).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from .files import atomic_write  # noqa: F401 (where plugins have always found it)
from .petri import PetriNet, Place, Transition

FORMAT = "demonet-model"
VERSION = 1


class ModelError(ValueError):
    """A model folder or file that cannot be read; the message says which and why."""


def net_to_json(net: PetriNet) -> dict[str, Any]:
    return {
        "places": [{"id": p.id, "location": p.location, "relation": p.relation, "meaning": p.meaning}
                   for p in net.places.values()],
        "transitions": [{"id": t.id, "kind": t.kind, "label": t.label, "inputs": t.inputs,
                         "outputs": t.outputs, "moved": list(t.moved) if t.moved else None}
                        for t in net.transitions.values()],
        "initial_marking": net.initial_marking,
        "revision": net.revision,
    }


def net_from_json(doc: dict[str, Any], where: str = "model.json") -> PetriNet:
    net = PetriNet()
    try:
        for p in doc["places"]:
            if p["relation"] not in ("none", "above", "below", "both"):
                raise ModelError(f"{where}: place {p['id']} has unknown relation {p['relation']!r}")
            net.places[str(p["id"])] = Place(str(p["id"]), str(p["location"]), str(p["relation"]))
        for t in doc["transitions"]:
            net.transitions[str(t["id"])] = Transition(
                str(t["id"]), str(t["kind"]),
                {str(k): int(v) for k, v in t["inputs"].items()},
                {str(k): int(v) for k, v in t["outputs"].items()}, str(t.get("label", "")),
                tuple(t["moved"]) if t.get("moved") else None)
        net.initial_marking = {str(k): int(v) for k, v in doc.get("initial_marking", {}).items()}
        net.revision = int(doc.get("revision", 0))
        net.check()
    except ModelError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise ModelError(f"{where}: not a demonet net ({type(exc).__name__}: {exc})") from None
    return net


def read_model_json(model_dir: Path) -> dict[str, Any]:
    path = Path(model_dir)
    path = path if path.suffix == ".json" else path / "model.json"
    if not path.is_file():
        raise ModelError(f"{model_dir} is not a model folder: it has no model.json (run `demonet learn` first)")
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ModelError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise ModelError(f"{path}: not a demonet model (format field missing or wrong)")
    if doc.get("version") != VERSION:
        raise ModelError(f"{path}: model version {doc.get('version')!r}, this demonet reads version {VERSION}")
    return doc


def load_net(path: str | Path) -> PetriNet:
    """A net from a model folder, a model.json or a PNML file."""
    path = Path(path)
    if not path.exists():
        raise ModelError(f"{path} does not exist")
    if path.is_dir():
        return net_from_json(read_model_json(path), str(path / "model.json"))
    if path.suffix == ".json":
        return net_from_json(read_model_json(path), str(path))
    from .pnml import read_pnml

    return read_pnml(path)


STAGES_FILE = "stages.json"


def record_stage(model_dir: str | Path, stage: str, impl: Any) -> None:
    """Note in the model folder which implementation (name, distribution, version) made its ``stage``
    part, so that the model is read back with the same one (``plan``, ``imitate``, a robot that looks)."""
    import fcntl

    path = Path(model_dir) / STAGES_FILE
    entry = {"name": impl.name, "distribution": impl.distribution, "version": impl.version}
    # the stages of one host start together and share the folder: one at a time reads, changes, writes
    with open(Path(model_dir) / f".{STAGES_FILE}.lock", "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            doc = json.loads(path.read_text()) if path.exists() else {}
            if not isinstance(doc, dict):
                doc = {}
        except (OSError, ValueError):
            doc = {}
        if doc.get(stage) != entry:
            doc[stage] = entry
            atomic_write(path, json.dumps(doc, indent=1))


def learned_with(model_dir: str | Path, stage: str) -> str | None:
    """The name of the implementation that made the model's ``stage`` part, None when not recorded (a
    model from before stages.json, or none of this stage)."""
    try:
        doc = json.loads((Path(model_dir) / STAGES_FILE).read_text())
        name = doc.get(stage, {}).get("name")
        return name if isinstance(name, str) and name else None
    except (OSError, ValueError, AttributeError):
        return None
