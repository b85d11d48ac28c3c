"""The embedded pipeline: source -> vision -> motion -> learner as threads of one process, over zenoh.

The stages are the same runners ``demonet run`` starts as processes, on one zenoh
session exchanging the same messages. By default the session is local (no listening
socket, no connect, no scouting); given ``connect`` endpoints (``demonet learn
--connect``), it joins a router there, so that ``demonet record``, ``status`` or a
viewer elsewhere can watch the cell (``cell``) as it learns. ``learn`` plays each video with back-pressure and waits until the learner
has seen the video's end before it starts the next.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from demonet.runtime.bus import Bus, BusConfig
from demonet.runtime.plugins import manager
from demonet.runtime.runners import LearnerRunner, MotionRunner, SourceRunner, VisionRunner
# planning from pictures is the use case's (demonet.usecases.pictures); these names stay for their readers
from .pictures import FAR, grounding_for, marking_of, markings_from_images, model_vision  # noqa: F401


@dataclass
class LearnResult:
    model_dir: Path
    net: Any
    videos: list[str]
    frames: int
    seconds: float
    dropped: int


def progress_bar(label: str, total: int) -> Callable[[int], None]:
    width = 30
    tty = sys.stderr.isatty()
    last = [-1]

    def show(done: int) -> None:
        pct = int(100 * done / max(1, total))
        if not tty and pct // 25 == last[0] // 25 and done < total:
            return
        if pct == last[0] and done < total:
            return
        last[0] = pct
        filled = int(width * done / max(1, total))
        end = "\n" if done >= total else ("\r" if tty else "\n")
        sys.stderr.write(f"  {label:<28} [{'#' * filled}{'.' * (width - filled)}] {done}/{total} frames{end}")
        sys.stderr.flush()

    return show


def learn(videos: list[str | Path], out: str | Path, *, vision: str | None = None, motion: str | None = None,
          learner: str | None = None, model: str | Path | None = None, cell: str = "embedded",
          quiet: bool = False, options: dict[str, dict[str, Any]] | None = None,
          record: str | Path | None = None, camera: dict[str, Any] | None = None,
          on_source: Callable[[Any], None] | None = None, connect: list[str] | None = None,
          check: Callable[[LearnResult], None] | None = None) -> LearnResult:
    """Learn (or add to) a model folder from videos, or from a live camera (``camera``: the camera
    source's options; every demonstration it ends is learned as it ends); returns the net.
    ``on_source(src)`` is called with each source before it plays (to end a camera's demonstration).

    The folder is written as one (:class:`demonet.domain.modelio.ModelTransaction`): one writer at a time (another
    is refused, named), the learning done in a copy that becomes the folder only when all went well
    (``check(result)``, given the copy's result, may still refuse it by raising): a failure, a kill or a full
    disk leaves the folder as it was."""
    from demonet.domain.modelio import ModelError, ModelTransaction

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} is a file; the model goes in a folder")
    seed = None
    if model is not None and Path(model).resolve() != out.resolve():
        if not (Path(model) / "model.json").exists():
            raise ModelError(f"{model} is not a model folder: it has no model.json")
        seed = model
    with ModelTransaction(out, "demonet learn", seed=seed) as work:
        res = _learn_in(work, videos, vision=vision, motion=motion, learner=learner, cell=cell, quiet=quiet,
                        options=options, record=record, camera=camera, on_source=on_source, connect=connect)
        if check is not None:
            check(res)
    res.model_dir = out
    return res


def _learn_in(out: Path, videos: list[str | Path], *, vision: str | None, motion: str | None,
              learner: str | None, cell: str, quiet: bool, options: dict[str, dict[str, Any]] | None,
              record: str | Path | None, camera: dict[str, Any] | None,
              on_source: Callable[[Any], None] | None, connect: list[str] | None) -> LearnResult:
    from demonet.perception.sources import SourceError

    pm = manager()
    # adding to a model: with what learned it, unless told otherwise
    vision, motion, learner = (pm.for_model("vision", out, vision), pm.for_model("motion", out, motion),
                               pm.for_model("learner", out, learner))
    opts = options or {}
    sources = []
    names, learned = _demo_names(out, videos, quiet)
    for v, name in zip(videos, names):
        if name is not None:
            sources.append(pm.create("source", "video", {"path": str(v), "demo": name}))
    if camera is not None:
        taken = _known_demos(out)  # a camera names its demonstrations <prefix>-1, -2 ...: a prefix not used yet
        prefix = base = str(camera.get("demo") or "camera")
        k = 2
        while any(d.startswith(f"{prefix}-") for d in taken):
            prefix, k = f"{base}{k}", k + 1
        sources.append(pm.create("source", "camera", {**camera, "demo": prefix}))
    # (shared_process: the three run as threads of this one process; a stage may then load what is heavy
    # to load elsewhere, docs/plugins.md)
    common = {"model_dir": str(out), "shared_process": True}
    vis = pm.create("vision", vision, {**common, **opts.get("vision", {})})
    mot = pm.create("motion", motion, {**common, **opts.get("motion", {})})
    lrn = pm.create("learner", learner, {**common, **opts.get("learner", {})})
    t0 = time.perf_counter()
    frames = 0
    config = BusConfig(mode="peer", connect=list(connect)) if connect else BusConfig(mode="peer", local=True)
    with Bus(config, cell=cell) as bus:
        recorder = None
        if record is not None:
            from demonet.runtime.record import Recorder

            recorder = Recorder(bus, record)
        watched = bool(connect)  # joined to a cell: its stages show in `demonet status` / `view` (learn-vision, ...)
        runners = [VisionRunner(bus, vis, token=watched, name="learn-vision"),
                   MotionRunner(bus, mot, model_dir=str(out), token=watched, name="learn-motion"),
                   LearnerRunner(bus, lrn, model_dir=str(out), token=watched, name="learn-learner", hooks=pm.pm.hook)]
        for r in runners:
            r.quiet_os_errors = True  # a full disk is learn's one error line, not a line of each stage too
            r.start()
        try:
            for src in sources:
                live = bool(getattr(src, "live", False))
                name = Path(src.path).name if getattr(src, "path", None) else str(getattr(src, "device", "camera"))
                bar = None if quiet or live else progress_bar(name, src.count + 1)
                if on_source is not None:
                    on_source(src)
                runner = SourceRunner(bus, _Counted(src, bar), token=False)
                runner.start()
                try:
                    runner.finished.wait()
                except KeyboardInterrupt:  # Ctrl-C: a live demonstration ends here, and is learned
                    if not live:
                        raise
                    src.stop()
                    runner.finished.wait()
                if runner.error:
                    raise SourceError(runner.error)
                frames += runner.sent
                for demo in getattr(src, "demos", None) or [src.demo]:
                    if not runners[2].wait_demo_end(demo, timeout=60):
                        if runners[2].errors:
                            raise RuntimeError(f"learner: {runners[2].last_problem}")
                        raise RuntimeError(f"the learner did not see the end of {name} ({demo}) within 60 s "
                                           f"(vision: {runners[0].last_problem or 'ok'}, motion: "
                                           f"{runners[1].last_problem or 'ok'})")
                problems = [f"{r.stage}: {r.last_problem}" for r in runners if r.errors]
                if problems:
                    raise RuntimeError("; ".join(problems))
        finally:
            for r in runners:
                r.stop()
            for r in runners:
                r.join(timeout=2)
            if recorder is not None:
                time.sleep(0.1)
                recorder.close()
    from demonet.domain.modelio import record_stage

    for stage, name in (("vision", vision), ("motion", motion), ("learner", learner)):
        record_stage(out, stage, pm.get(stage, name))
    if learned:
        from demonet.domain.files import atomic_write

        atomic_write(out / VIDEOS, json.dumps({**_videos(out), **learned}, indent=1).encode())
    dropped = sum(r.dropped for r in runners)
    return LearnResult(out, lrn.net, [str(v) for v in videos], frames, time.perf_counter() - t0, dropped)


VIDEOS = "videos.json"  # the model's videos: demonstration name -> the file's SHA-256 (what `learn` named it)


def _videos(out: Path) -> dict[str, str]:
    try:
        doc = json.loads((out / VIDEOS).read_text())
        return {str(k): str(v) for k, v in doc.items()} if isinstance(doc, dict) else {}
    except (OSError, ValueError):
        return {}


def _known_demos(out: Path) -> set[str]:
    """Every demonstration the model folder has messages of (the motion stage's log) or a video of."""
    from demonet.domain.motionlog import demos

    return demos(out / "motions.log") | set(_videos(out))


def _demo_names(out: Path, videos: list[str | Path], quiet: bool) -> tuple[list[str | None], dict[str, str]]:
    """A demonstration name for each video: its file name's stem, unless the model already has a
    demonstration of that name — then the same file (by SHA-256) is already learned (None: not played
    again), and another file is ``<stem>-2``, ``-3``, ... (two films both called correction.mp4 are two
    demonstrations; the stages take a name they have seen as the same stream sent again). Returns the
    names and the {name: digest} of the videos to learn."""
    import hashlib

    have, taken = _videos(out), _known_demos(out)
    names: list[str | None] = []
    learned: dict[str, str] = {}
    for v in videos:
        path = Path(v)
        digest = ""
        if path.is_file():
            with open(path, "rb") as fh:  # streamed: a long video is not read into memory
                digest = hashlib.file_digest(fh, "sha256").hexdigest()
        same = next((n for n, d in have.items() if digest and d == digest), None)
        if same is not None:
            if not quiet:
                print(f"demonet: {path.name} is already learned in {out} (as {same})", file=sys.stderr)
            names.append(None)
            continue
        name, k = path.stem, 2
        while name in taken:
            name, k = f"{path.stem}-{k}", k + 1
        taken.add(name)
        names.append(name)
        if digest:
            learned[name] = digest
    return names, learned


class _Counted:
    """A source that reports its progress."""

    def __init__(self, src: Any, bar: Callable[[int], None] | None):
        self.src, self.bar = src, bar
        self.live = src.live

    def frames(self):
        for i, frame in enumerate(self.src.frames()):
            if self.bar is not None:
                self.bar(i + 1)
            yield frame

