"""``demonet launch FILE.yaml``: a cell's stages as separate processes, each restarted when it dies.

```yaml
cell: default
bus: {connect: ["tcp/127.0.0.1:7447"]}      # or {config: deploy/zenoh/learning.json5}
router: {listen: ["tcp/127.0.0.1:7447"]}    # optional: run a router in this launch too
model: /var/lib/demonet/cell                # the model folder the stages share on this host
restart: {max: 10, window: 60, backoff: 0.5}
stages:
  - {stage: vision, impl: som}
  - {stage: motion, impl: dmp-ap}
  - {stage: learner, impl: paper}
  - {stage: planner, impl: dfs-tree, name: planner}
  - {stage: robot, impl: dmcontrol, options: {planner: dfs-tree}}
```

Each stage runs as ``demonet run STAGE --impl NAME ...``. A stage that exits with a
failure or is killed is started again after ``backoff`` seconds (doubling, up to 5 s),
at most ``max`` times within ``window`` seconds; the learner resumes from the model it
persisted, a file source names its streams as it did before (``DEMONET_LAUNCH_RUN``), so what
the vision already answered is not a second demonstration. SIGTERM/SIGINT stops every stage (SIGTERM, then SIGKILL after 3 s).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from demonet.contract.interfaces import SPECS, STAGES


STAGE_NAMES = STAGES  # from the stages' declarations (demonet.contract.interfaces.STAGE_SPECS)
RUN_ENV = "DEMONET_LAUNCH_RUN"  # "<launch id>/<stage name>", in the environment of every stage a launch starts


class LaunchError(ValueError):
    pass


@dataclass
class Proc:
    name: str
    argv: list[str]
    popen: subprocess.Popen | None = None
    starts: list[float] = field(default_factory=list)
    given_up: bool = False
    exits: list[int] = field(default_factory=list)


def load_launch(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise LaunchError(f"{path}: no such launch file")
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise LaunchError(f"{path}: not valid YAML ({exc})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("stages", []), list):
        raise LaunchError(f"{path}: a launch file is a mapping with a list of stages")
    for i, st in enumerate(doc.get("stages", [])):
        if not isinstance(st, dict) or st.get("stage") not in STAGE_NAMES:
            raise LaunchError(f"{path}: stage {i + 1} needs 'stage' (one of {', '.join(STAGE_NAMES)})")
        if not isinstance(st.get("options") or {}, dict):
            raise LaunchError(f"{path}: stage {i + 1}'s options are a mapping (KEY: VALUE)")
        try:  # the runner's options as `demonet run` will parse them: a bad one is said now, not by a stage that
            # exits at every restart until the launch gives up on it
            SPECS[st["stage"]].load_runner().Options.parse(st.get("options") or {})
        except ValueError as exc:
            raise LaunchError(f"{path}: stage {i + 1} ({st.get('name') or st['stage']}): {exc}") from None
    doc["_dir"] = str(path.parent)
    return doc


def commands(doc: dict[str, Any], exe: list[str], cell: str | None = None,
             connect: list[str] | None = None) -> list[Proc]:
    base = Path(doc.get("_dir", "."))
    cell = cell or doc.get("cell", "default")
    bus = doc.get("bus") or {}
    bus_args: list[str] = []
    for ep in (connect or bus.get("connect") or []):
        bus_args += ["--connect", ep]
    for ep in bus.get("listen") or []:
        bus_args += ["--listen", ep]
    if bus.get("config"):
        bus_args += ["--config", str((base / bus["config"]).resolve())]
    if bus.get("mode"):
        bus_args += ["--mode", bus["mode"]]
    if bus.get("insecure"):  # plain TCP off this host, said so: every stage's `demonet status` line shows it
        bus_args += ["--insecure"]
    procs = []
    if doc.get("router"):
        r = doc["router"]
        argv = [*exe, "router"]
        for ep in r.get("listen") or []:
            argv += ["--listen", ep]
        if r.get("config"):
            argv += ["--config", str((base / r["config"]).resolve())]
        if r.get("insecure"):
            argv += ["--insecure"]
        procs.append(Proc("router", argv))
    model = doc.get("model")
    for st in doc.get("stages", []):
        name = st.get("name") or st["stage"]
        argv = [*exe, "run", st["stage"], "--cell", cell, "--name", name, *bus_args]
        if st.get("impl"):
            argv += ["--impl", st["impl"]]
        stage_model = st.get("model", model)
        if stage_model:
            argv += ["--model", str((base / stage_model).resolve()) if not Path(stage_model).is_absolute()
                     else stage_model]
        for k, v in (st.get("options") or {}).items():
            argv += ["--option", f"{k}={json.dumps(v) if not isinstance(v, str) else v}"]
        procs.append(Proc(name, argv))
    return procs


class Launcher:
    """Runs ``procs``, restarting them; ``state_file``: where a stage given up on is remembered (the next
    launch on the host, started by the service manager, reports it)."""

    def __init__(self, procs: list[Proc], max_restarts: int = 10, window: float = 60.0, backoff: float = 0.5,
                 log=print, state_file: str | Path | None = None):
        self.procs = procs
        self.state_file = Path(state_file) if state_file else None
        self.earlier: list[dict[str, Any]] = []
        if self.state_file is not None and self.state_file.is_file():
            try:
                self.earlier = list(json.loads(self.state_file.read_text()).get("given_up", []))
            except (OSError, ValueError, AttributeError):
                self.earlier = []
        self.max_restarts = max_restarts
        self.window = window
        self.backoff = backoff
        self.stop = threading.Event()
        self.log = log
        self.restarts = 0
        self.failed = ""  # the stage given up on, if any
        # one id for this launch, the same for every restart of its stages: a file source restarted
        # mid-file names its streams as before, so the vision takes what it already answered as duplicates
        import uuid

        self.run_id = uuid.uuid4().hex[:12]

    def _start(self, p: Proc) -> None:
        p.starts.append(time.monotonic())
        p.popen = subprocess.Popen(p.argv, env={**os.environ, RUN_ENV: f"{self.run_id}/{p.name}"})
        self.log(f"launch: started {p.name} (pid {p.popen.pid})")

    def run(self) -> int:
        for p in self.procs:
            self._start(p)
            if p.name == "router":
                time.sleep(0.3)
        pending: dict[str, float] = {}
        while not self.stop.is_set():
            now = time.monotonic()
            for p in self.procs:
                if p.given_up or p.popen is None:
                    continue
                code = p.popen.poll()
                if code is None:
                    continue
                if p.name in pending:
                    if now >= pending[p.name]:
                        del pending[p.name]
                        self._start(p)
                        self.restarts += 1
                    continue
                p.exits.append(code)
                recent = [t for t in p.starts if now - t < self.window]
                if code == 0 and p.argv[2:3] == ["source"]:
                    p.given_up = True  # a source that finished its file is done
                    continue
                if len(recent) > self.max_restarts:
                    p.given_up = True
                    self.failed = p.name
                    self._remember(p)
                    self.log(f"launch: {p.name} exited {code} {len(recent)} times in {self.window:g} s; giving up: "
                             "stopping the host's other stages and exiting 1 (a service manager restarts it)")
                    self.stop.set()
                    break
                delay = min(5.0, self.backoff * 2 ** max(0, len(recent) - 1))
                self.log(f"launch: {p.name} exited with {code}; restarting in {delay:.1f} s")
                pending[p.name] = now + delay
            self.stop.wait(0.05)
        self.shutdown()
        return 1 if self.failed else 0

    def _remember(self, p: Proc) -> None:
        entry = {"name": p.name, "exits": p.exits[-20:], "at": time.strftime("%Y-%m-%d %H:%M:%S"),
                 "message": f"exited {p.exits[-1]} {len(p.exits)} times; given up"}
        self.earlier = [e for e in self.earlier if e.get("name") != p.name] + [entry]
        if self.state_file is not None:
            from demonet.domain.files import atomic_write

            try:
                atomic_write(self.state_file, json.dumps({"given_up": self.earlier}, indent=1))
            except OSError as exc:
                self.log(f"launch: could not write {self.state_file}: {exc}")

    def status(self, host: str) -> Any:
        """What this launch runs, as the ``launch/<host>`` answer."""
        from demonet.contract import messages as m

        stages = []
        for p in self.procs:
            running = p.popen is not None and p.popen.poll() is None
            state = "running" if running else "given up" if p.given_up and p.name == self.failed else \
                "done" if p.given_up else "restarting"
            stages.append(m.StageState(name=p.name, state=state, pid=p.popen.pid if running else 0,
                                       starts=len(p.starts), exits=list(p.exits[-20:])))
        given = [m.StageState(name=str(e.get("name")), state="given up", exits=[int(x) for x in e.get("exits", [])],
                              message=f"{e.get('message', '')} at {e.get('at', '?')}") for e in self.earlier]
        return m.LaunchStatus(host=host, stages=stages, given_up=given)

    def shutdown(self) -> None:
        for p in reversed(self.procs):
            if p.popen is not None and p.popen.poll() is None:
                p.popen.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + 3.0
        for p in reversed(self.procs):
            if p.popen is None:
                continue
            try:
                p.popen.wait(max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.popen.kill()
                p.popen.wait()
