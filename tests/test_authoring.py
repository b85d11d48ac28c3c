"""Plugin authoring: new-plugin for every stage end to end, errors for broken plugins, docs vs hook specs."""

import inspect
import json
import os
import re
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from demonet import hookspecs
from demonet.bus import Bus, BusConfig
from demonet.testing import free_port

ROOT = Path(__file__).resolve().parent.parent
PIP = [sys.executable, "-m", "pip"]


@pytest.fixture(scope="module")
def new_plugins(tmp_path_factory):
    """One plugin per stage from `demonet new-plugin`, pip-installed into a folder of their own that the
    commands below see on their PYTHONPATH (:data:`TPL_ENV`): the environment the other tests run in (in
    parallel, make test) never has them."""
    exe = str(Path(sys.executable).parent / "demonet")
    where = tmp_path_factory.mktemp("new-plugins")
    stages = ["source", "vision", "motion", "learner", "planner", "robot"]
    dirs = []
    for st in stages:
        res = subprocess.run([exe, "new-plugin", st, f"tpl-{st}", "--dir", str(where)], capture_output=True, text=True)
        assert res.returncode == 0, res.stderr
        dirs.append(where / f"demonet-tpl-{st}")
    site = where / "site"
    res = subprocess.run([*PIP, "install", "-q", "--no-deps", "--target", str(site), *map(str, dirs)],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    TPL_ENV.clear()
    TPL_ENV.update({**os.environ, "PYTHONPATH": os.pathsep.join([str(site), os.environ.get("PYTHONPATH", "")])})
    yield dict(zip(stages, dirs))


TPL_ENV: dict[str, str] = {}  # the environment in which the new plugins are installed (new_plugins fills it)


def test_new_plugins_appear_in_demonet_plugins_and_their_own_tests_pass(demonet_cmd, new_plugins):
    out = subprocess.run([*demonet_cmd, "plugins"], capture_output=True, text=True, timeout=60, env=TPL_ENV).stdout
    for stage, d in new_plugins.items():
        assert re.search(rf"^{stage}\s+tpl-{stage}\s+demonet-tpl-{stage} 0.1.0", out, re.M), out
        res = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(d / "tests")],
                             capture_output=True, text=True, timeout=120, cwd=d, env=TPL_ENV)
        assert res.returncode == 0, res.stdout[-2000:]


@pytest.mark.parametrize("stage", ["vision", "motion", "learner", "robot"])
def test_a_new_stage_runs_as_a_process_selected_by_name(demonet_cmd, new_plugins, stage, tmp_path):
    ep = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen([*demonet_cmd, "run", stage, "--impl", f"tpl-{stage}", "--listen", ep, "--cell", "tpl",
                             "--model", str(tmp_path)], stderr=subprocess.PIPE, text=True, env=TPL_ENV)
    try:
        with Bus(BusConfig(connect=[ep]), cell="tpl") as bus:
            assert bus.wait_alive([stage], timeout=15), proc.stderr.read() if proc.poll() is not None else ""
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(5) == 0


def test_a_new_planner_plans_and_a_new_source_feeds_the_pipeline(demonet_cmd, new_plugins, tmp_path):
    from demonet_kit import paper_cases as pc
    from demonet.learner import PaperLearner

    PaperLearner(tmp_path / "m").learn(pc.two_block_exact())
    res = subprocess.run([*demonet_cmd, "plan", str(tmp_path / "m"), "--initial-marking", "p1,p2", "--final-marking",
                          "p4,p5", "--planner", "tpl-planner", "--json"], capture_output=True, text=True, timeout=60,
                         env=TPL_ENV)
    assert res.returncode == 0 and '"plan": ["t1", "t2"]' in res.stdout, res.stderr
    ep = f"tcp/127.0.0.1:{free_port()}"
    vis = subprocess.Popen([*demonet_cmd, "run", "vision", "--impl", "tpl-vision", "--listen", ep, "--cell", "src"],
                           stderr=subprocess.DEVNULL, env=TPL_ENV)
    try:
        with Bus(BusConfig(connect=[ep]), cell="src") as bus:
            assert bus.wait_alive(["vision"], timeout=15)
            inbox = bus.subscribe(bus.keys.observations)
            src = subprocess.run([*demonet_cmd, "run", "source", "--impl", "tpl-source", "--connect", ep, "--cell",
                                  "src"], capture_output=True, text=True, timeout=60, env=TPL_ENV)
            assert src.returncode == 0, src.stderr
            got = []
            while len(got) < 31 and (item := inbox.get(timeout=10)) is not None:
                got.append(item)
            assert len(got) == 31  # every frame, the end of stream included, went through the new source
    finally:
        vis.terminate()
        vis.wait(5)


def test_a_new_vision_learns_the_2_block_net_and_plans_from_pictures_with_its_own_model(demonet_cmd, new_plugins,
                                                                                      tmp_path):
    """The template's vision supplies only labellers (the core's toolkit does the rest): `learn` with it gives
    the paper's 2-block net, and `plan` reads the pictures with the vision that learned the model (no
    --impl-vision), not the default one."""
    film = subprocess.run([*demonet_cmd, "demonstrate", "2block-exact", "--renderer", "drawn", "--size", "320x240",
                           "--out", str(tmp_path / "v")], capture_output=True, text=True, timeout=300, env=TPL_ENV)
    assert film.returncode == 0, film.stderr
    res = subprocess.run([*demonet_cmd, "learn", str(tmp_path / "v" / "2block-exact.mp4"), "--out",
                          str(tmp_path / "m"), "--impl-vision", "tpl-vision", "--quiet"],
                         capture_output=True, text=True, timeout=300, env=TPL_ENV)
    assert res.returncode == 0, res.stderr
    assert "5 places, 2 transitions" in res.stdout, res.stdout
    assert json.loads((tmp_path / "m" / "stages.json").read_text())["vision"]["distribution"] == "demonet-tpl-vision"
    plan = subprocess.run([*demonet_cmd, "plan", str(tmp_path / "m"), "--initial", str(tmp_path / "v" / "initial.png"),
                           "--final", str(tmp_path / "v" / "final.png"), "--json"],
                          capture_output=True, text=True, timeout=120, env=TPL_ENV)
    assert plan.returncode == 0, plan.stderr
    assert json.loads(plan.stdout)["plan"] == ["t1", "t2"]


def test_learn_exits_non_zero_when_no_model_is_written(demonet_cmd, tmp_path):
    """A video in which nothing moves gives no net: `learn` says so and fails, it does not report 0 places."""
    import cv2
    import numpy as np

    path = tmp_path / "still.mp4"
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30, (320, 240))
    for _ in range(30):
        out.write(np.full((240, 320, 3), 120, np.uint8))
    out.release()
    res = subprocess.run([*demonet_cmd, "learn", str(path), "--out", str(tmp_path / "m"), "--quiet"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode != 0
    assert "no model was written" in res.stderr and "Traceback" not in res.stderr, res.stderr


def broken_distribution(where: Path, name: str, module_source: str) -> None:
    (where / f"{name}.py").write_text(textwrap.dedent(module_source))
    info = where / f"{name}-9.9.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name.replace('_', '-')}\nVersion: 9.9\n")
    (info / "entry_points.txt").write_text(f"[demonet]\n{name} = {name}\n")


def test_broken_plugins_are_named_with_their_distribution_and_the_rest_still_loads(demonet_cmd, tmp_path):
    broken_distribution(tmp_path, "bad_import", "import no_such_module_anywhere\n")
    broken_distribution(tmp_path, "bad_hook", """
        import demonet
        @demonet.hookimpl
        def demonet_no_such_hook():
            return []
    """)
    broken_distribution(tmp_path, "bad_type", """
        import demonet
        @demonet.hookimpl
        def demonet_planner_implementations():
            return "not a list"
    """)
    broken_distribution(tmp_path, "bad_object", """
        import demonet
        @demonet.hookimpl
        def demonet_planner_implementations():
            return [demonet.Implementation("bad-object", lambda o: object())]
    """)
    env = {**__import__("os").environ, "PYTHONPATH": str(tmp_path)}
    out = subprocess.run([*demonet_cmd, "plugins"], capture_output=True, text=True, env=env, timeout=60)
    assert out.returncode == 0
    assert "bad-import 9.9 failed to import: ModuleNotFoundError" in out.stderr
    assert "bad-hook 9.9 implements an unknown hook" in out.stderr and "demonet_no_such_hook" in out.stderr
    assert "(bad-type) returned str from demonet_planner_implementations" in out.stderr
    assert "dfs-tree" in out.stdout and "demonet-planner-reach" in out.stdout  # the rest still loads
    check = subprocess.run([*demonet_cmd, "plugins", "--check"], capture_output=True, text=True, env=env, timeout=60)
    assert check.returncode == 1 and "bad-import" in check.stderr
    clean = subprocess.run([*demonet_cmd, "plugins", "--check"], capture_output=True, text=True, timeout=60)
    assert clean.returncode == 0, clean.stderr
    res = subprocess.run([*demonet_cmd, "run", "planner", "--impl", "bad-object"], capture_output=True, text=True,
                         env=env, timeout=60)
    assert res.returncode != 0 and "bad-object" in res.stderr and "bad-object 9.9" in res.stderr
    assert "not a Planner" in res.stderr and "Traceback" not in res.stderr


def test_a_plugin_that_raises_or_returns_the_wrong_type_is_named_and_fails_fast(demonet_cmd, tmp_path):
    """A vision raising on every frame stops `learn` at once with the plugin named (not a 30 s wait for
    acknowledgements); a planner returning the wrong type is named, with no TypeError traceback."""
    import cv2
    import numpy as np

    broken_distribution(tmp_path, "bad_calls", """
        import demonet
        class Raises:
            def __init__(self, o): pass
            def process(self, frame): return 1 / 0
            def blocks_in_image(self, image): return []
            def location_x(self, label): return None
            def save(self, d): pass
            def load(self, d): pass
        class WrongType:
            def __init__(self, o): pass
            def plan(self, net, initial, final, budget): return "a plan"
        @demonet.hookimpl
        def demonet_vision_implementations():
            return [demonet.Implementation("raises", Raises)]
        @demonet.hookimpl
        def demonet_planner_implementations():
            return [demonet.Implementation("wrong-type", WrongType)]
    """)
    env = {**__import__("os").environ, "PYTHONPATH": str(tmp_path)}
    video = tmp_path / "v.mp4"
    out = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 30, (160, 120))
    for _ in range(20):
        out.write(np.full((120, 160, 3), 120, np.uint8))
    out.release()
    res = subprocess.run([*demonet_cmd, "learn", str(video), "--out", str(tmp_path / "m"), "--impl-vision", "raises",
                          "--quiet"], capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode != 0
    assert "vision 'raises' (bad-calls 9.9) raised ZeroDivisionError in process" in res.stderr, res.stderr
    assert "acknowledged" not in res.stderr
    from demonet_kit import paper_cases as pc
    from demonet.learner import PaperLearner

    PaperLearner(tmp_path / "net").learn(pc.two_block_exact())
    res = subprocess.run([*demonet_cmd, "plan", str(tmp_path / "net"), "--initial-marking", "p1,p2", "--final-marking",
                          "p4,p5", "--planner", "wrong-type"], capture_output=True, text=True, env=env, timeout=60)
    assert res.returncode != 0 and "Traceback" not in res.stderr, res.stderr
    assert "planner 'wrong-type' (bad-calls 9.9) returned str from plan, not PlanReply" in res.stderr, res.stderr


def test_docs_plugins_md_documents_every_hook_as_specified():
    doc = (ROOT / "docs" / "plugins.md").read_text()
    specs = {n: f for n, f in inspect.getmembers(hookspecs, inspect.isfunction) if n.startswith("demonet_")}
    assert specs
    for name, fn in specs.items():
        sig = f"def {name}{inspect.signature(fn)}"
        assert sig.replace("'", "") in doc.replace("'", ""), f"docs/plugins.md lacks `{sig}`"
        first = inspect.getdoc(fn).splitlines()[0]
        assert first in doc, f"docs/plugins.md lacks the summary of {name}: {first}"
    documented = set(re.findall(r"def (demonet_\w+)\(", doc))
    assert documented == set(specs), documented ^ set(specs)


def test_the_third_party_cost_planner_plans_with_durations_learned_from_video(demonet_cmd, paper_models):
    import json

    model = paper_models["3block+other"]
    doc = json.loads((model / "model.json").read_text())
    assert all(mo["duration"] > 0 for d in doc["demonstrations"] for mo in d["motions"])
    res = subprocess.run([*demonet_cmd, "plan", str(model), "--initial-marking", "p1,p2,p3", "--final-marking",
                          "p7,p8,p9", "--planner", "cost", "--json"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["planner"] == "cost" and out["plan"] in (["t1", "t2", "t3"], ["t2", "t1", "t3"])


def two_block_cell(bus, pm, model_dir=None):
    """A learner and a planner runner (with the plugins' hooks) in ``bus``'s cell, fed the paper's 2-block
    demonstration until the learner has its end. The learner holds the cell's learner lease (a planner takes
    its net only from the lease holder)."""
    from demonet_kit import paper_cases as pc
    from demonet.stage import LearnerRunner, PlannerRunner

    opts = {"model_dir": str(model_dir)} if model_dir else {}
    lr = LearnerRunner(bus, pm.create("learner", "paper", opts), model_dir=opts.get("model_dir"), token=True,
                       hooks=pm.pm.hook)
    pl = PlannerRunner(bus, pm.create("planner", "bfs"), token=False, hooks=pm.pm.hook)
    lr.start(), pl.start()
    pub = bus.publisher(bus.keys.motions)
    for msg in pc.two_block_exact():
        pub.put(msg)
    assert lr.wait_demo_end("2block-exact", 10)
    return lr, pl


def test_the_watcher_hooks_are_called(tmp_path):
    from demonet import messages as m
    from demonet.bus import Bus, BusConfig
    from demonet.plugins import hookimpl, manager

    seen = {"nets": [], "plans": []}

    class Watcher:
        @hookimpl
        def demonet_net_changed(self, net, model_dir):
            seen["nets"].append((len(net.places), model_dir))

        @hookimpl
        def demonet_plan_ready(self, reply):
            seen["plans"].append(reply.plan)

    pm = manager()
    watcher = Watcher()
    pm.pm.register(watcher, name="watcher")
    try:
        with Bus(BusConfig(), cell="watch") as bus:
            lr, pl = two_block_cell(bus, pm, tmp_path)
            replies = bus.query(bus.keys.plan, m.PlanRequest(initial_marking={"p1": 1, "p2": 1},
                                                             final_marking={"p4": 1, "p5": 1}), m.PlanReply)
            lr.stop(), pl.stop()
            lr.join(2), pl.join(2)
    finally:
        pm.pm.unregister(watcher)
    assert replies[0].plan == ["t1", "t2"]
    assert seen["nets"][-1] == (5, str(tmp_path)) and seen["plans"] == [["t1", "t2"]]


def test_a_plan_request_naming_another_planner_is_refused_not_silently_served(tmp_path):
    """PlanRequest.planner is honoured within what the host offers: the planner it runs, or a clear refusal."""
    from demonet import messages as m
    from demonet.learner import PaperLearner
    from demonet.plugins import manager
    from demonet.stage import PlannerRunner

    lr = PaperLearner()
    lr.learn(__import__("demonet.paper_cases", fromlist=["x"]).two_block_exact())
    with Bus(BusConfig(), cell=f"pick{free_port()}") as bus:
        pl = PlannerRunner(bus, manager().create("planner", "bfs"), net=lr.net, planner_name="bfs", token=False)
        pl.start()
        try:
            ask = dict(initial_marking={"p1": 1, "p2": 1}, final_marking={"p4": 1, "p5": 1})
            other = bus.query(bus.keys.plan, m.PlanRequest(planner="astar", **ask), m.PlanReply)
            same = bus.query(bus.keys.plan, m.PlanRequest(planner="bfs", **ask), m.PlanReply)
            anyone = bus.query(bus.keys.plan, m.PlanRequest(**ask), m.PlanReply)
        finally:
            pl.stop()
            pl.join(2)
    assert not other[0].ok and "runs 'bfs', not 'astar'" in other[0].error
    assert same[0].ok and same[0].plan == ["t1", "t2"] and anyone[0].plan == ["t1", "t2"]


def test_a_watcher_that_raises_or_is_slow_is_named_and_the_cell_goes_on(tmp_path, caplog):
    """A watcher hook that raises is logged with its plugin's name and the net is still published; one
    slower than a second is named in a warning."""
    import logging
    import time as _time

    from demonet import hookimpl
    from demonet import messages as m
    from demonet.plugins import manager

    class Broken:
        @hookimpl
        def demonet_net_changed(self, net, model_dir):
            raise RuntimeError("watcher bug")

        @hookimpl
        def demonet_plan_ready(self, reply):
            _time.sleep(1.1)  # a plugin that does slow work in a hook (what the warning is for)

    pm = manager()
    pm.pm.register(Broken(), name="broken-watcher")
    try:
        with caplog.at_level(logging.WARNING, logger="demonet.plugins"), \
                Bus(BusConfig(), cell=f"w{free_port()}") as bus:
            nets = bus.subscribe(bus.keys.net)
            lr, pl = two_block_cell(bus, pm)
            assert nets.get(timeout=10) is not None  # published despite the watcher
            replies = bus.query(bus.keys.plan, m.PlanRequest(initial_marking={"p1": 1, "p2": 1},
                                                             final_marking={"p4": 1, "p5": 1}), m.PlanReply)
            lr.stop(), pl.stop()
            lr.join(2), pl.join(2)
    finally:
        pm.pm.unregister(name="broken-watcher")
    assert replies[0].plan == ["t1", "t2"]
    text = caplog.text
    assert "'broken-watcher' raised RuntimeError in demonet_net_changed" in text
    assert "'broken-watcher' took" in text and "demonet_plan_ready" in text
