"""The whole pipeline from the simulator's videos: learn, plan from pictures, imitate (section V)."""

import json
import subprocess

import pytest

from demonet_kit import paper_cases as pc

PLANNERS = ["dfs-tree", "bfs", "astar"]


def run(cmd, *args, timeout=300):
    return subprocess.run([*cmd, *args], capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def learned(paper_videos, tmp_path_factory, request):
    """demonet learn (the CLI) for each model, with each vision implementation."""
    import sys
    from pathlib import Path

    exe = [str(Path(sys.executable).parent / "demonet")]
    root = tmp_path_factory.mktemp("learned")
    out = {}
    for impl in ("som", "grid"):
        for name, demos in {"2block": ["2block-exact"], "2block+tap": ["2block-exact", "2block-tap"],
                            "3block": ["3block-exact"], "3block+other": ["3block-exact", "3block-other"]}.items():
            target = root / f"{impl}-{name}"
            res = run(exe, "learn", *[str(paper_videos[d] / f"{d}.mp4") for d in demos], "--out", str(target),
                      "--impl-vision", impl, "--quiet")
            assert res.returncode == 0, res.stderr
            out[(impl, name)] = (target, res.stdout)
    return out


def plan(cmd, model, start, goal, planner, vision):
    res = run(cmd, "plan", str(model), "--initial", str(start), "--final", str(goal), "--planner", planner,
              "--impl-vision", vision, "--json")
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)


def test_a_video_learned_again_is_skipped_and_another_of_the_same_name_is_a_new_demonstration(demonet_cmd,
                                                                                              paper_videos, tmp_path):
    """The stages take a demonstration name they have seen for the same stream sent again. The same file
    learned again into its model is said to be learned already (and changes nothing); another file of
    the same name (two films both called correction.mp4) is learned as a demonstration of its own."""
    import shutil

    model = tmp_path / "model"
    first = run(demonet_cmd, "learn", str(paper_videos["2block-exact"] / "2block-exact.mp4"), "--out", str(model),
                "--quiet")
    assert first.returncode == 0, first.stderr
    before = json.loads((model / "model.json").read_text())
    again = run(demonet_cmd, "learn", str(paper_videos["2block-exact"] / "2block-exact.mp4"), "--model", str(model),
                "--out", str(model))
    assert again.returncode == 0 and "already learned" in again.stderr, again.stderr[-1500:]
    assert json.loads((model / "model.json").read_text())["transitions"] == before["transitions"]
    other = tmp_path / "elsewhere" / "2block-exact.mp4"  # another demonstration under the same file name
    other.parent.mkdir()
    shutil.copy(paper_videos["2block-tap"] / "2block-tap.mp4", other)
    third = run(demonet_cmd, "learn", str(other), "--model", str(model), "--out", str(model), "--quiet")
    assert third.returncode == 0, third.stderr[-1500:]
    after = json.loads((model / "model.json").read_text())
    assert len(after["transitions"]) == len(before["transitions"]) + 1  # the tap, learned
    assert set(json.loads((model / "videos.json").read_text())) == {"2block-exact", "2block-exact-2"}


@pytest.mark.parametrize("vision", ["som", "grid"])
def test_learn_gives_the_papers_nets(learned, vision):
    sizes = {"2block": (5, 2), "2block+tap": (5, 3), "3block": (9, 3), "3block+other": (9, 3)}
    for name, (places, transitions) in sizes.items():
        model, stdout = learned[(vision, name)]
        doc = json.loads((model / "model.json").read_text())
        assert (len(doc["places"]), len(doc["transitions"])) == (places, transitions), (vision, name)
        assert f"{places} places, {transitions} transitions" in stdout
        for f in ("net.pnml", "net.svg", "net.png", "reachability.svg", "motion.json", "vision.json"):
            assert (model / f).exists(), f
    tap = json.loads((learned[(vision, "2block+tap")][0] / "model.json").read_text())["transitions"][2]
    assert tap["inputs"] == tap["outputs"]  # the tap is a self-loop


@pytest.mark.parametrize("vision,planner", [("som", "dfs-tree"), ("som", "astar"), ("grid", "astar"),
                                            *(pytest.param(v, p, marks=pytest.mark.slow)  # (make test-all)
                                              for v, p in (("som", "bfs"), ("grid", "dfs-tree"), ("grid", "bfs")))])
def test_plan_from_pictures_gives_the_papers_plans(demonet_cmd, learned, paper_videos, planner, vision):
    v = paper_videos
    m2, m2t, m3, m3o = (learned[(vision, n)][0] for n in ("2block", "2block+tap", "3block", "3block+other"))
    two = pc.TWO_BLOCK
    r = plan(demonet_cmd, m2, v["2block-exact"] / "initial.png", v["2block-exact"] / "final.png", planner, vision)
    assert (r["initial_marking"], r["final_marking"], r["plan"]) == (two["initial"], two["final"], ["t1", "t2"])
    r = plan(demonet_cmd, m2, v["2block-exact"] / "initial.png", v["2block-exact"] / "intermediate.png", planner, vision)
    assert r["final_marking"] == two["intermediate"] and r["plan"] == ["t1"]
    r = plan(demonet_cmd, m2, v["2block-exact"] / "intermediate.png", v["2block-exact"] / "final.png", planner, vision)
    assert r["plan"] == ["t2"]
    for start in ("2block-tap", "2block-greenblue"):  # multiple demonstrations; minor generalization
        r = plan(demonet_cmd, m2t, v[start] / "initial.png", v[start] / "final.png", planner, vision)
        assert r["plan"] == ["t1", "t2"], start
    for model in (m3, m3o):
        r = plan(demonet_cmd, model, v["3block-exact"] / "initial.png", v["3block-exact"] / "final.png", planner, vision)
        assert r["initial_marking"] == pc.THREE_BLOCK["initial"] and r["final_marking"] == pc.THREE_BLOCK["final"]
        assert r["plan"] == ["t1", "t2", "t3"] and r["shortest_plans"] == pc.THREE_BLOCK["shortest_plans"]


def test_an_unreachable_goal_says_so(demonet_cmd, learned, paper_videos):
    m2 = learned[("som", "2block")][0]
    v = paper_videos["2block-exact"]
    res = run(demonet_cmd, "plan", str(m2), "--initial", str(v / "final.png"), "--final", str(v / "initial.png"))
    assert res.returncode == 3 and "not reachable" in res.stderr


@pytest.mark.parametrize("case", ["2block", "3block"])
def test_imitate_succeeds_on_the_exact_cases(demonet_cmd, learned, paper_videos, case, tmp_path, demonet_bus,
                                             demonet_endpoint):
    """... and with --connect it can be watched: its plan on `plans`, each step and the end on `robot/steps`."""
    from demonet import messages as m

    plans, steps = demonet_bus.subscribe(demonet_bus.keys.plans), demonet_bus.subscribe(demonet_bus.keys.steps)
    model = learned[("som", case)][0]
    v = paper_videos[f"{case}-exact"]
    res = run(demonet_cmd, "imitate", str(model), "--initial", str(v / "initial.png"), "--final",
              str(v / "final.png"), "--out", str(tmp_path), "--connect", demonet_endpoint, "--cell",
              demonet_bus.keys.cell)
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    doc = json.loads((tmp_path / "result.json").read_text())
    assert doc["success"] and doc["final_marking_seen"] == doc["final_marking_wanted"]
    assert (tmp_path / "imitation.mp4").stat().st_size > 10_000
    plan = m.decode(m.PlanReply, plans.get(timeout=10)[1])
    assert plan.plan == doc["plan"]
    events = []
    while not (events and events[-1].done):
        item = steps.get(timeout=10)
        assert item is not None, events
        events.append(m.decode(m.StepEvent, item[1]))
    assert [e.transition for e in events if e.transition] == doc["plan"] and events[-1].ok
