"""A cell that loses nothing: each stage SIGKILLed at a random point of a demonstration (a random number of
observations in), restarted by `demonet launch`, and the net is the one learned without the kill; the same
recording replayed twice is two demonstrations (no phantom transition); forged frames and observations
change nothing. Real processes over a router on loopback. `benchmarks/kills.py` runs the kills 20 times
per stage (docs/BENCHMARKS.md)."""

import json
import os
import random
import signal
import subprocess
import time
from pathlib import Path

import pytest

from demonet import messages as m
from demonet.bus import Bus, BusConfig
from demonet.testing import free_port

DATA = Path(__file__).parent / "data"
IMPLS = {"vision": "som", "motion": "dmp-ap", "learner": "paper", "planner": "bfs"}  # the cell's stages
STAGES = tuple(IMPLS)


class Cell:
    """`demonet launch` of a router and the vision, motion, learner and planner stages, in one cell."""

    def __init__(self, demonet_cmd, tmp: Path, name: str = "k", zenoh_config: dict | None = None,
                 source: str | None = None, vision_later: bool = False):
        """``zenoh_config``: a zenoh config (as a dict) for every stage of the cell, beside connect;
        ``source``: a recording the launch plays too, as a source stage of its own; ``vision_later``: the
        vision is no stage of the launch but started by :meth:`start_vision` (a source waits for it, so a
        test can be ready for the frames before any is answered)."""
        self.cmd, self.tmp, self.name = demonet_cmd, tmp, name
        tmp.mkdir(parents=True, exist_ok=True)
        self.router = f"tcp/127.0.0.1:{free_port()}"
        self.model = tmp / "model"
        bus = {"connect": [self.router]}
        if zenoh_config is not None:
            (tmp / "zenoh.json5").write_text(json.dumps(zenoh_config))
            bus["config"] = str(tmp / "zenoh.json5")
        doc = {"cell": name, "router": {"listen": [self.router]}, "bus": bus,
               "model": str(self.model), "restart": {"max": 20, "window": 60, "backoff": 0.2},
               "stages": [{"stage": s, "impl": i} for s, i in IMPLS.items() if not (vision_later and s == "vision")]}
        if source is not None:  # a recording's name in tests/data, or a video file's path
            video = str(source).endswith((".mp4", ".avi", ".mkv"))
            doc["stages"].append({"stage": "source", "impl": "video" if video else "mcap",
                                  "options": {"path": str(source) if video else str(DATA / f"{source}.mcap")}})
        (tmp / "cell.yaml").write_text(json.dumps(doc))
        self.log = open(tmp / "launch.log", "w")
        self.proc = subprocess.Popen([*demonet_cmd, "launch", str(tmp / "cell.yaml")], stdout=self.log,
                                     stderr=self.log, start_new_session=True)
        self.vision: subprocess.Popen | None = None
        self.bus = Bus(BusConfig(connect=[self.router]), cell=name)
        want = ([s for s in STAGES if s != "vision"] + ["source"]) if vision_later else list(STAGES)
        if not self.bus.wait_alive(want, timeout=60):
            alive = self.bus.alive()
            self.close()  # (the launch, its stages and this session: nothing left running behind the failure)
            raise AssertionError(f"{alive}; see {tmp / 'launch.log'}")

    def start_vision(self) -> None:
        """The vision stage, as the launch would run it but by this test, so never restarted."""
        self.vision = subprocess.Popen([*self.cmd, "run", "vision", "--cell", self.name, "--name", "vision",
                                        "--connect", self.router, "--impl", IMPLS["vision"],
                                        "--model", str(self.model)],
                                       stdout=self.log, stderr=self.log)
        assert self.bus.wait_alive(["vision"], timeout=60), f"{self.bus.alive()}; see {self.tmp / 'launch.log'}"

    def pid(self, stage: str) -> int:
        """The process of a stage (found by its command line; launch starts it as `demonet run STAGE`), or
        of the router (``stage`` "router")."""
        router, name, model = self.router.encode(), self.name.encode(), str(self.model).encode()
        if stage == "router":
            return pid_where(lambda argv: b"router" in argv and router in argv)
        return pid_where(lambda argv: b"run" in argv and stage.encode() in argv and name in argv and model in argv)



    def replay(self, name: str, check: bool = True) -> subprocess.Popen:
        return subprocess.Popen([*self.cmd, "replay", str(DATA / f"{name}.mcap"), "--frames-only", "--connect",
                                 self.router, "--cell", self.name], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True)

    def close(self) -> None:
        self.bus.close()
        if self.vision is not None:
            self.vision.terminate()
            try:
                self.vision.wait(15)
            except subprocess.TimeoutExpired:
                self.vision.kill()
                self.vision.wait(15)
        os.killpg(self.proc.pid, signal.SIGTERM)
        try:
            self.proc.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.log.close()


def structure(model: Path) -> tuple:
    doc = json.loads((model / "model.json").read_text())
    return ([(p["id"], p["location"], p["relation"]) for p in doc["places"]],
            [(t["id"], t["inputs"], t["outputs"]) for t in doc["transitions"]])


def learned(cell: Cell, demos: dict[str, int], timeout: float = 90) -> tuple:
    """Wait until the learner has every demonstration with its motions (what it answers on `net` says so
    once its model.json does), then return the net's structure."""
    deadline = time.monotonic() + timeout
    doc = {}
    while time.monotonic() < deadline:
        try:
            doc = json.loads((cell.model / "model.json").read_text())
        except (OSError, ValueError):
            doc = {}
        have = {d["name"]: len(d["motions"]) for d in doc.get("demonstrations", [])}
        if all(have.get(k, -1) >= n for k, n in demos.items()):
            return structure(cell.model)
        cell.bus.query(cell.bus.keys.net, None, m.NetMsg, timeout=0.5)  # a round trip, not a sleep
    raise AssertionError(f"not learned in {timeout} s: {doc.get('demonstrations')}; see {cell.tmp}")


def run_with_kill(demonet_cmd, tmp: Path, stage: str | None, seed: int, recording: str = "3block-exact",
                  motions: int = 3):
    """Replay ``recording`` into a fresh cell; if ``stage``, SIGKILL it after a random number of
    observations (seeded). Returns (the net's structure, the kill point, the replay's exit code).
    The source is `demonet replay`, or for ``stage`` "source" a source stage of the launch (restarted by it);
    ``recording`` may also be a video file's path, played by a source stage of the launch (``video``) whatever
    the stage killed. The model must hold the one demonstration (of ``motions`` motions): a kill is never a
    second one."""
    at = random.Random(seed).randint(5, 250)
    video = str(recording).endswith((".mp4", ".avi", ".mkv"))
    demo = Path(recording).stem if video else recording
    if stage == "source" or video:
        # a killed source: the vision starts once the source's process is known and the observations are
        # subscribed, so the source cannot have played its file through before the kill (on a loaded machine it
        # did, 304 frames in a second or two, while the other stages were still coming up)
        later = stage == "source"
        cell = Cell(demonet_cmd, tmp, source=recording, vision_later=later)
        obs = cell.bus.subscribe(cell.bus.keys.observations)
        try:
            if stage is not None:
                # the kill point by the frames' own numbers (the source may have begun before this subscription
                # when it is not the one killed), early enough that a reader behind the frames is not too late
                pid, at = cell.pid(stage), min(at, 150)
                if later:
                    cell.start_vision()
                while (item := obs.get(timeout=10)) is not None:
                    if m.decode(m.Observations, item[1]).seq >= at:
                        break
                os.kill(pid, signal.SIGKILL)
            net = learned(cell, {demo: motions})
            return net, at, 0 if demonstrations(cell) == [demo] else f"demonstrations {demonstrations(cell)}"
        finally:
            cell.close()
    cell = Cell(demonet_cmd, tmp)
    try:
        obs = cell.bus.subscribe(cell.bus.keys.observations)
        rp = cell.replay(recording)
        if stage is not None:
            pid = cell.pid(stage)
            seen = 0
            while seen < at and rp.poll() is None:
                if obs.get(timeout=1) is not None:
                    seen += 1
            os.kill(pid, signal.SIGKILL)
        rp.communicate(timeout=180)
        net = learned(cell, {recording: motions})
        names = demonstrations(cell)
        return net, at, rp.returncode if names == [recording] else f"demonstrations {names}"
    finally:
        cell.close()


def demonstrations(cell: Cell) -> list[str]:
    return [d["name"] for d in json.loads((cell.model / "model.json").read_text()).get("demonstrations", [])]


DEMONET = [str(Path(__import__("sys").executable).parent / "demonet")]


@pytest.fixture(scope="module")
def reference_model(tmp_path_factory):
    """The 3-block recording learned by a cell with no kill: (its net's structure, its model folder)."""
    tmp = tmp_path_factory.mktemp("ref")
    net, _, code = run_with_kill(DEMONET, tmp, None, 0)
    assert code == 0
    return net, tmp / "model"


@pytest.fixture(scope="module")
def reference(reference_model):
    return reference_model[0]


def longest_plan(model: Path) -> list[str]:
    """The longest plan from the net's initial marking that visits no marking twice (the whole task)."""
    from demonet.modelio import load_net

    net = load_net(model)
    best: list[str] = []

    def walk(marking: dict, plan: list[str], seen: set) -> None:
        nonlocal best
        if len(plan) > len(best):
            best = list(plan)
        for t in net.enabled(marking):
            nxt = net.fire(marking, t)
            key = tuple(sorted(nxt.items()))
            if key not in seen and len(plan) < 8:
                walk(nxt, plan + [t], seen | {key})

    walk(dict(net.initial_marking), [], {tuple(sorted(net.initial_marking.items()))})
    return best


def run_robot_kill(demonet_cmd, tmp: Path, model_src: Path, seed: int | None) -> dict:
    """A cell of a router and the robot stage (hardware stub, restarted by `demonet launch`) with the fake
    arm bridge; the model's whole plan sent over the bus (:func:`demonet.remote.execute`, as `demonet
    execute` does); if ``seed``, the robot stage SIGKILLed after a random number of steps (0 to all but
    one) and a random part of the next one. Returns the reply, the steps the bridge carried out (in
    order), the plan and the kill point."""
    import shutil
    import sys
    import threading

    from demonet.remote import execute

    model = tmp / "model"
    shutil.copytree(model_src, model, ignore=shutil.ignore_patterns("executions.jsonl"))
    plan = longest_plan(model)
    rng = random.Random(seed)
    after, part = (rng.randint(0, len(plan) - 1), rng.random()) if seed is not None else (None, 0.0)
    router, name = f"tcp/127.0.0.1:{free_port()}", f"r{seed}"
    doc = {"cell": name, "router": {"listen": [router]}, "bus": {"connect": [router]}, "model": str(model),
           "restart": {"max": 20, "window": 60, "backoff": 0.2}, "stages": [{"stage": "robot", "impl": "hardware"}]}
    (tmp / "cell.yaml").write_text(json.dumps(doc))
    log = open(tmp / "launch.log", "w")
    proc = subprocess.Popen([*demonet_cmd, "launch", str(tmp / "cell.yaml")], stdout=log, stderr=log,
                            start_new_session=True)
    bridge = subprocess.Popen([sys.executable, "-m", "demonet_robot_hardware.fakebridge", "--connect", router,
                               "--cell", name, "--log", str(tmp / "bridge.jsonl"), "--pace", "0.3"],
                              stdout=subprocess.PIPE, text=True)
    bus = Bus(BusConfig(connect=[router]), cell=name)
    try:
        assert bridge.stdout.readline().startswith("fake bridge ready")
        assert bus.wait_alive(["robot", "hw-bridge"], timeout=60), f"see {tmp / 'launch.log'}"
        steps = bus.subscribe(bus.keys.steps)
        got: dict = {}
        runner = threading.Thread(target=lambda: got.update(reply=execute(bus, m.ExecuteRequest(plan=plan),
                                                                          timeout=120)), daemon=True)
        runner.start()
        killed_at = None
        if after is not None:
            done = 0
            while done < after:
                item = steps.get(timeout=30)
                assert item is not None, f"no step event; see {tmp / 'launch.log'}"
                ev = m.decode(m.StepEvent, item[1])
                done += bool(ev.transition and ev.ok)
            threading.Event().wait(part * 1.2)  # the kill point: a random part of the next step (about 1 s)
            pid = pid_where(lambda argv: b"run" in argv and b"robot" in argv and str(model).encode() in argv)
            os.kill(pid, signal.SIGKILL)
            killed_at = f"{after} steps + {part:.2f}"
        runner.join(150)
        assert "reply" in got, f"no reply; see {tmp / 'launch.log'}"
        carried = [json.loads(line)["step"] for line in (tmp / "bridge.jsonl").read_text().splitlines()]
        return {"reply": got["reply"], "carried": carried, "plan": plan, "at": killed_at}
    finally:
        bus.close()
        bridge.terminate()
        try:
            bridge.wait(10)
        except subprocess.TimeoutExpired:  # a bridge that does not stop must not hide why the run failed
            bridge.kill()
            bridge.wait(10)
        os.killpg(proc.pid, signal.SIGTERM)
        try:
            proc.wait(15)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
        log.close()


def pid_where(match) -> int:
    """The process whose command line (argv, as bytes) ``match`` accepts."""
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                argv = (entry / "cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if match(argv):
                return int(entry.name)
    raise AssertionError("no such process")


# one kill per kind of stage in the suite; a second of the vision and the motion in the slow tier (make test-all)
@pytest.mark.parametrize("stage,seed", [("vision", 1), pytest.param("vision", 2, marks=pytest.mark.slow),
                                        ("motion", 3), pytest.param("motion", 4, marks=pytest.mark.slow),
                                        ("learner", 5), ("planner", 6), ("source", 7)])
def test_a_stage_killed_mid_demonstration_loses_nothing(demonet_cmd, tmp_path, reference, stage, seed):
    net, at, code = run_with_kill(demonet_cmd, tmp_path, stage, seed)
    assert code == 0, f"the replay failed after the {stage} was killed at observation {at}"
    assert net == reference, f"{stage} killed at observation {at}: another net"


@pytest.mark.parametrize("seed", [11, pytest.param(12, marks=pytest.mark.slow)])
def test_the_robot_stage_killed_mid_plan_carries_every_step_out_once(demonet_cmd, tmp_path, reference_model, seed):
    """The hardware stub's robot stage SIGKILLed mid-plan and restarted by the launcher: the client's request
    (sent again under its id when the new robot stage is up) is finished from the journal; the arm bridge
    carried every step of the plan out exactly once, in order (the one in flight when the stage died is
    acknowledged again by its idempotency key, not done twice)."""
    out = run_robot_kill(demonet_cmd, tmp_path, reference_model[1], seed)
    rep = out["reply"]
    assert rep.ok, (out["at"], rep)
    assert out["carried"] == out["plan"], f"killed at {out['at']}: the arm did {out['carried']}, not {out['plan']}"
    assert rep.steps_done == len(out["plan"]), rep


def test_the_same_recording_replayed_twice_is_two_demonstrations_and_no_phantom_transition(demonet_cmd, tmp_path,
                                                                                          reference):
    cell = Cell(demonet_cmd, tmp_path)
    try:
        for _ in range(2):
            out, err = cell.replay("3block-exact").communicate(timeout=180)
        net = learned(cell, {"3block-exact": 3, "3block-exact#2": 3})
    finally:
        cell.close()
    assert net == reference


def test_forged_frames_and_observations_change_nothing(demonet_cmd, tmp_path, reference):
    """Mid-demonstration: a frame of another stream under another demonstration name, and observations
    crediting frames never sent; the demonstration is learned as without them, and the source was not
    hurried past the vision (it still waited for real credit: every frame answered)."""
    import numpy as np

    from demonet.sources import frame_from_array

    cell = Cell(demonet_cmd, tmp_path)
    try:
        obs = cell.bus.subscribe(cell.bus.keys.observations)
        forger = cell.bus.publisher(cell.bus.keys.frames("front"))
        fake_obs = cell.bus.publisher(cell.bus.keys.observations)
        rp = cell.replay("3block-exact")
        seen, forged = 0, False
        real = []
        while rp.poll() is None or seen < 300:
            item = obs.get(timeout=2)
            if item is None:
                break
            o = m.decode(m.Observations, item[1])
            if o.stream:
                real.append(o)
            seen += 1
            if seen == 60 and not forged:
                forged = True
                frame = frame_from_array(np.zeros((240, 320, 3), np.uint8), 0, 0.0, "forged-demo", "front")
                frame.stream = "forged"
                forger.put(frame)
                fake_obs.put(m.Observations(camera="front", seq=10**6, stamp=0.0, objects=[], demo="3block-exact"))
        rp.communicate(timeout=180)
        net = learned(cell, {"3block-exact": 3})
        doc = json.loads((cell.model / "model.json").read_text())
    finally:
        cell.close()
    assert rp.returncode == 0
    assert net == reference
    assert [d["name"] for d in doc["demonstrations"]] == ["3block-exact"]  # the forged name never became one
    assert not any(o.demo == "forged-demo" for o in real)


def test_a_live_camera_goes_on_as_a_new_demonstration_when_the_vision_comes_back(demonet_endpoint):
    """A live source cannot send again what a dead vision saw: once a vision is back (its token gone and come
    again), the rest of the demonstration is a new stream under a new name (``NAME~2``), never the old
    stream's tail, which a new vision would begin mid-way under the old name."""
    import threading

    import numpy as np

    from demonet.sources import eos_frame, frame_from_array
    from demonet.stage import SourceRunner

    step = threading.Semaphore(0)

    class Camera:
        live = True

        def frames(self):
            for i in range(6):
                step.acquire()
                yield frame_from_array(np.zeros((24, 32, 3), np.uint8), i, float(i), "live-demo")
            yield eos_frame(6, "live-demo")

    with Bus(BusConfig(listen=[demonet_endpoint]), cell="live") as bus, \
            Bus(BusConfig(connect=[demonet_endpoint]), cell="live") as watcher:
        frames = watcher.subscribe(watcher.keys.frames("front"))
        assert watcher.wait_connected()
        vision = Bus(BusConfig(connect=[demonet_endpoint]), cell="live")
        vision.token("vision")
        runner = SourceRunner(bus, Camera(), token=False)
        runner.start()
        seen = []

        def take(n):
            for _ in range(n):
                step.release()
                item = frames.get(timeout=10)
                assert item is not None
                seen.append(m.decode(m.Frame, item[1]))

        take(3)
        vision.close()  # the vision dies ...
        deadline = time.monotonic() + 10
        while "vision" in watcher.alive(timeout=0.5) and time.monotonic() < deadline:
            pass  # each round is a liveliness query
        with Bus(BusConfig(connect=[demonet_endpoint]), cell="live") as again:  # ... and comes back
            again.token("vision")
            assert runner._vision_back.wait(10), "the source never heard the vision come back"
            take(3)
            step.release()
            item = frames.get(timeout=10)
            seen.append(m.decode(m.Frame, item[1]))
            runner.stop()
            runner.join(timeout=2)
    names = [f.demo for f in seen]
    assert names == ["live-demo"] * 3 + ["live-demo~2"] * 4, names
    assert len({f.stream for f in seen[:3]}) == 1 and seen[3].stream != seen[0].stream and seen[-1].eos
