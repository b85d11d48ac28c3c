"""Fixtures for testing demonet stages the way demonet tests its own (a pytest plugin).

Registered through the ``pytest11`` entry point, so any project that has demonet
installed gets these fixtures: ``demonet_bus`` (a zenoh session on loopback,
closed after the test), and the paper's cases as ready-made symbolic inputs.
"""

from __future__ import annotations

import socket
from pathlib import Path
from typing import Callable, Iterator

import pytest


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def demonet_endpoint() -> str:
    """A fresh loopback TCP endpoint nobody listens on yet."""
    return f"tcp/127.0.0.1:{free_port()}"


@pytest.fixture
def demonet_bus(demonet_endpoint: str) -> Iterator["object"]:
    """A peer session listening on a free loopback port, in a fresh cell; closed after the test."""
    from demonet.runtime.bus import Bus, BusConfig

    with Bus(BusConfig(mode="peer", listen=[demonet_endpoint]), cell=f"test{free_port()}") as bus:
        yield bus


@pytest.fixture
def demonet_cmd() -> list[str]:
    """The ``demonet`` command of the running environment, as an argv prefix for subprocesses."""
    import sys
    from pathlib import Path

    return [str(Path(sys.executable).parent / "demonet")]


@pytest.fixture
def paper() -> "object":
    """The paper's section V cases as symbolic motion messages (see :mod:`demonet_kit.paper_cases`: the
    simulation kit, its own distribution; skipped when it is not installed)."""
    return pytest.importorskip("demonet_kit.paper_cases", reason="the simulation kit (demonet-kit) is not installed")


PAPER_SCENARIOS = ("2block-exact", "2block-tap", "2block-greenblue", "3block-exact", "3block-other")
PAPER_MODELS = {
    "2block": ("2block-exact",),
    "2block+tap": ("2block-exact", "2block-tap"),
    "3block": ("3block-exact",),
    "3block+other": ("3block-exact", "3block-other"),
}


def _simulator():
    from demonet.runtime.plugins import manager

    from demonet.runtime.plugins import UnknownImplementation

    try:
        return manager().simulator()
    except UnknownImplementation as exc:
        pytest.skip(str(exc))


def made_once(tmp_path_factory: pytest.TempPathFactory, name: str, make: "Callable[[Path], None]") -> Path:
    """A folder ``make(folder)`` fills once for the whole test run (read it, do not change it). Under
    pytest-xdist (``-n``) the first worker to need it makes it, under a lock in the run's shared temporary
    folder, and the other workers wait and read the same one; without xdist it is made in this session's."""
    import fcntl
    import os
    import shutil

    if not os.environ.get("PYTEST_XDIST_WORKER"):
        root = tmp_path_factory.mktemp(name)
        make(root)
        return root
    root = tmp_path_factory.getbasetemp().parent / name
    with open(f"{root}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file closes
        if not (root / ".made").exists():
            shutil.rmtree(root, ignore_errors=True)
            root.mkdir()
            make(root)
            (root / ".made").touch()
    return root


@pytest.fixture(scope="session")
def paper_videos(tmp_path_factory: pytest.TempPathFactory) -> dict[str, "object"]:
    """The paper's demonstrations filmed once per test run by the simulator:
    name -> folder with ``<name>.mp4``, ``initial/intermediate/final.png`` and ``<name>.truth.json``."""
    sim = _simulator()

    def film(root: Path) -> None:
        for name in PAPER_SCENARIOS:
            sim.demonstrate(name, root / name)

    root = made_once(tmp_path_factory, "paper-videos", film)
    return {name: root / name for name in PAPER_SCENARIOS}


@pytest.fixture(scope="session")
def paper_models(paper_videos: dict, tmp_path_factory: pytest.TempPathFactory) -> dict[str, "object"]:
    """Models learned (vision ``som``) from the filmed demonstrations, once per test run: 2block, 2block+tap,
    3block, 3block+other."""
    from demonet.usecases.learn import learn

    def learn_all(root: Path) -> None:
        for name, demos in PAPER_MODELS.items():
            learn([paper_videos[d] / f"{d}.mp4" for d in demos], root / name, quiet=True)

    root = made_once(tmp_path_factory, "paper-models", learn_all)
    return {name: root / name for name in PAPER_MODELS}


# what each stage reads from a recording and what it publishes
STAGE_IO = {"vision": ("frames/", "observations"), "motion": ("observations", "motions"),
            "learner": ("motions", "net")}


RECORDINGS = Path(__file__).resolve().parents[1] / "recordings"  # shipped with demonet: the paper's 2- and 3-block films


def shipped_recording(name: str) -> Path:
    """A recording shipped with demonet, by name (``2block-exact``, ``3block-exact``: the paper's demonstrations
    as the vision stage's frames, observations, motions and nets), wherever demonet is installed."""
    path = RECORDINGS / f"{name}.mcap"
    if not path.is_file():
        shipped = ", ".join(sorted(p.stem for p in RECORDINGS.glob("*.mcap")))
        raise ValueError(f"no shipped recording {name!r}; there are: {shipped}")
    return path


def run_stage_on_recording(stage: str, impl: str, recording: "str | object", options: dict | None = None,
                           timeout: float = 120.0) -> dict[str, list]:
    """Run one stage implementation (embedded, on its own zenoh session) on the input messages of an
    MCAP recording (a path, or the name of one shipped with demonet: :func:`shipped_recording`); return what it
    published, decoded: ``{"observations": [...]}`` for a vision, and so on."""
    import time

    if not str(recording).endswith(".mcap") and not Path(str(recording)).exists():
        recording = shipped_recording(str(recording))

    from demonet.contract import messages as m
    from demonet.runtime.bus import Bus, BusConfig
    from demonet.runtime.plugins import manager
    from demonet.runtime.record import McapSource, read_messages, type_of
    from demonet.runtime.runners import RUNNERS, SourceRunner

    if stage not in STAGE_IO:
        raise ValueError(f"run_stage runs {', '.join(STAGE_IO)} on recordings, not {stage!r}")
    src_topic, out_topic = STAGE_IO[stage]
    out_kind = type_of(out_topic)  # what travels on it, from the key-space's declaration
    with Bus(BusConfig(), cell=f"run{free_port()}") as bus:
        pm = manager()
        obj = pm.create(stage, impl, dict(options or {}))
        runner = RUNNERS[stage](bus, obj, token=False, hooks=pm.pm.hook)
        out = bus.subscribe(f"{bus.keys.prefix}/{out_topic}")
        runner.start()
        try:
            if stage == "vision":
                src = SourceRunner(bus, McapSource({"path": str(recording)}), token=False)
                src.start()
                if not src.finished.wait(timeout) or src.error:
                    raise RuntimeError(f"replaying {recording}: {src.error or 'timed out'}")
            else:
                pub = bus.publisher(f"{bus.keys.prefix}/{src_topic}")
                sent = 0
                for _topic, _t, data in read_messages(recording, src_topic):
                    pub.put_bytes(data)
                    sent += 1
                deadline = time.monotonic() + timeout
                while runner.handled + runner.dropped + runner.errors < sent and time.monotonic() < deadline:
                    time.sleep(0.01)
            time.sleep(0.1)
        finally:
            runner.stop()
            runner.join(2)
        got = []
        while (item := out.get(timeout=0.05)) is not None:
            got.append(m.decode(out_kind, item[1]))
    return {out_topic: got, "dropped": runner.dropped, "errors": runner.errors}


@pytest.fixture
def run_stage():
    """``run_stage(stage, impl, recording.mcap, options=None)`` -> what the stage published (see
    :func:`run_stage_on_recording`)."""
    return run_stage_on_recording
