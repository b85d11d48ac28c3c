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


# what a model file and a request may name and count (docs/architecture.md, "Limits that are the server's")
ID_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_.:+-")
ID_MAX = 128  # a place's, a transition's id: 1 to ID_MAX characters of ID_CHARS (letters, digits, _ . : + -)
MAX_WEIGHT = 1000  # an arc's weight, a place's tokens in a model's initial marking
MAX_REVISION = 2 ** 53


def bad_id(value: Any) -> bool:
    return not isinstance(value, str) or not value or len(value) > ID_MAX or not set(value) <= ID_CHARS


def check_id(value: Any, what: str = "id") -> str:
    """``value`` if it is a valid id, else a ValueError that shows it safely (no newline, no direction override)."""
    if bad_id(value):
        shown = ascii(str(value)[:40])  # escaped: no newline, no direction override, ASCII only
        raise ValueError(f"{what} {shown}{' (cut)' if len(str(value)) > 40 else ''} is not an id: 1 to {ID_MAX} "
                         f"characters of letters, digits, _ . : + -")
    return value


def _count(value: Any, where: str, what: str, low: int, high: int) -> int:
    """An integer count from a model file: an int (or an integral float) within [low, high]."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ModelError(f"{where}: {what} is {str(value)[:20]!r}, not a number")
    if isinstance(value, float) and (value != value or value in (float("inf"), float("-inf")) or value != int(value)):
        raise ModelError(f"{where}: {what} is {value!r}, not a finite whole number")
    if not low <= value <= high:
        raise ModelError(f"{where}: {what} is {value:.6g}, outside {low}..{high}")
    return int(value)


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

    def ident(value: Any, what: str) -> str:
        if bad_id(value):
            try:
                check_id(value, what)
            except ValueError as exc:
                raise ModelError(f"{where}: {exc}") from None
        return value

    try:
        for p in doc["places"]:
            pid = ident(p["id"], "place id")
            if p["relation"] not in ("none", "above", "below", "both"):
                raise ModelError(f"{where}: place {pid} has unknown relation {str(p['relation'])[:20]!r}")
            net.places[pid] = Place(pid, str(p["location"]), str(p["relation"]))
        for t in doc["transitions"]:
            tid = ident(t["id"], "transition id")
            net.transitions[tid] = Transition(
                tid, str(t["kind"]),
                {ident(k, "place id"): _count(v, where, f"{tid}'s weight", 1, MAX_WEIGHT)
                 for k, v in t["inputs"].items()},
                {ident(k, "place id"): _count(v, where, f"{tid}'s weight", 1, MAX_WEIGHT)
                 for k, v in t["outputs"].items()}, str(t.get("label", "")),
                tuple(t["moved"]) if t.get("moved") else None)
        net.initial_marking = {ident(k, "place id"): _count(v, where, f"the initial marking of {k}", 0, MAX_WEIGHT)
                               for k, v in doc.get("initial_marking", {}).items()}
        net.revision = _count(doc.get("revision", 0), where, "the revision", 0, MAX_REVISION)
        net.check()
    except ModelError:
        raise
    except (KeyError, TypeError, ValueError, AttributeError, OverflowError, RecursionError) as exc:
        raise ModelError(f"{where}: not a demonet net ({type(exc).__name__}: {str(exc)[:200]})") from None
    return net


def read_model_json(model_dir: Path) -> dict[str, Any]:
    path = Path(model_dir)
    path = path if path.suffix == ".json" else path / "model.json"
    if not path.is_file():
        raise ModelError(f"{model_dir} is not a model folder: it has no model.json (run `demonet learn` first)")
    try:
        doc = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise ModelError(f"{path}: not valid JSON ({str(exc)[:200]})") from None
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

    net = read_pnml(path)
    for what, ids in (("place id", net.places), ("transition id", net.transitions)):
        for i in ids:  # the ids of a PNML file as those of a model file: of ID_CHARS, shown safely
            if bad_id(i):
                try:
                    check_id(i, what)
                except ValueError as exc:
                    raise ModelError(f"{path}: {exc}") from None
    for t in net.transitions.values():
        for w in [*t.inputs.values(), *t.outputs.values()]:
            if not 1 <= w <= MAX_WEIGHT:
                raise ModelError(f"{path}: transition {t.id} has an arc weight of {w}, outside 1..{MAX_WEIGHT}")
    return net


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


# ---------------------------------------------------------------- one writer per folder, a folder commits as one
class ModelBusy(ModelError):
    """Another process is writing the model folder (the message names it)."""


PARTS = ("learner", "motion", "vision")  # the writers of a folder's parts (model.json + videos.json, motion, vision)


def _lock_path(folder: Path, part: str) -> Path:
    # beside the folder, not in it: a folder switched to its next revision keeps the same lock
    return folder.parent / f".{folder.name}.{part}.lock"


class ModelLock:
    """An exclusive, non-blocking lock on parts of a model folder (``flock`` of a file beside the folder, which
    names its holder: pid, host, what, since). The kernel drops it when the holder dies, however it dies."""

    def __init__(self, folder: str | Path, parts: tuple[str, ...] = PARTS, holder: str = ""):
        import fcntl
        import os
        import socket
        import time as _t

        self.folder = Path(folder).resolve()  # a symlinked folder: its target (and its lock)
        self.files: list[Any] = []
        self.folder.parent.mkdir(parents=True, exist_ok=True)
        me = f"pid {os.getpid()} on {socket.gethostname()} ({holder or 'demonet'}) since {_t.strftime('%H:%M:%S')}"
        try:
            for part in parts:
                fh = open(_lock_path(self.folder, part), "a+")
                try:
                    fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
                except BlockingIOError:
                    fh.seek(0)
                    who = fh.read(300).strip() or "another process"
                    fh.close()
                    raise ModelBusy(f"model folder {self.folder} is being written by {who} ({part}): "
                                    f"one writer at a time; try again when it has finished") from None
                fh.seek(0)
                fh.truncate()
                fh.write(me + "\n")
                fh.flush()
                self.files.append(fh)
        except BaseException:
            self.release()
            raise

    def release(self) -> None:
        for fh in self.files:
            try:
                fh.close()  # closing drops the flock
            except OSError:
                pass
        self.files = []

    def __enter__(self) -> "ModelLock":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.release()


def _fsync_tree(root: Path) -> None:
    import os

    for dirpath, _dirs, files in os.walk(root):
        for f in files:
            fd = os.open(os.path.join(dirpath, f), os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        fd = os.open(dirpath, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _exchange(a: Path, b: Path) -> bool:
    """Swap two directories in one step (Linux ``renameat2(RENAME_EXCHANGE)``); False where unsupported."""
    import ctypes
    import ctypes.util
    import os

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    if fn(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), rename_exchange) == 0:
        return True
    err = ctypes.get_errno()
    if err in (22, 38, 95):  # EINVAL, ENOSYS, EOPNOTSUPP: this filesystem cannot
        return False
    raise OSError(err, f"cannot switch {b} to its new revision: {os.strerror(err)}")


def _recover(folder: Path) -> None:
    """Finish or undo what a writer killed mid-commit left beside the folder (holding the folder's lock)."""
    import shutil

    old = folder.parent / f".{folder.name}.old"
    if old.is_dir():
        if not folder.exists():
            old.rename(folder)  # killed between the two renames of the fallback: the previous revision back
        else:
            shutil.rmtree(old, ignore_errors=True)
    for stale in folder.parent.glob(f".{folder.name}.rev-*"):
        shutil.rmtree(stale, ignore_errors=True)  # a revision never switched to: a writer killed before its commit


class ModelTransaction:
    """Write a model folder's next revision as one: ``with ModelTransaction(M, "demonet learn") as work:``
    holds the folder's lock (every part), gives a copy of the folder (``work``, beside it) to write in, and on
    a normal exit makes it the folder in one step (the two directories exchanged; ``commit=False`` or an
    exception: the copy is thrown away). A kill or a full disk at any byte leaves the previous revision whole;
    a writer killed mid-way leaves a copy that the next writer removes."""

    def __init__(self, folder: str | Path, holder: str = "", seed: str | Path | None = None):
        self.folder = Path(folder).resolve()  # a symlink stays one: its target gets the new revision
        self.holder = holder
        self.seed = Path(seed).resolve() if seed is not None else None
        self.lock: ModelLock | None = None
        self.work: Path | None = None

    def __enter__(self) -> Path:
        import os
        import shutil

        self.lock = ModelLock(self.folder, PARTS, self.holder)
        try:
            _recover(self.folder)
            self.work = self.folder.parent / f".{self.folder.name}.rev-{os.getpid()}"
            shutil.rmtree(self.work, ignore_errors=True)
            if self.folder.is_dir():
                shutil.copytree(self.folder, self.work, symlinks=True)
            else:
                self.work.mkdir()
            if self.seed is not None and self.seed != self.folder:
                for f in self.seed.iterdir():  # adding to another folder's model: its files over ours
                    if f.is_file():
                        shutil.copy2(f, self.work / f.name)
        except BaseException:
            self._discard()
            raise
        return self.work

    def _discard(self) -> None:
        import shutil

        if self.work is not None:
            shutil.rmtree(self.work, ignore_errors=True)
        if self.lock is not None:
            self.lock.release()

    def commit(self) -> None:
        import os

        assert self.work is not None
        _fsync_tree(self.work)
        if not self.folder.exists():
            os.rename(self.work, self.folder)
        elif _exchange(self.work, self.folder):
            pass  # the folder is the new revision; self.work the old one
        else:
            old = self.folder.parent / f".{self.folder.name}.old"
            os.rename(self.folder, old)
            os.rename(self.work, self.folder)
            os.rename(old, self.work)
        fd = os.open(self.folder.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)

    def __exit__(self, kind: Any, exc: Any, tb: Any) -> None:
        try:
            if kind is None:
                self.commit()
        finally:
            self._discard()
