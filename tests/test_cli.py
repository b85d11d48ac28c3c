"""The CLI's plan and show commands, and its one-line errors."""

import json
import subprocess

import pytest

from demonet_kit import paper_cases as pc
from demonet.learner import PaperLearner


@pytest.fixture
def model(tmp_path):
    lr = PaperLearner(tmp_path / "model")
    lr.learn(pc.three_block("exact"))
    return tmp_path / "model"


def run(cmd, *args):
    return subprocess.run([*cmd, *args], capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize("planner", ["dfs-tree", "bfs", "astar"])
def test_plan_json_has_the_documented_shape(demonet_cmd, model, planner):
    out = run(demonet_cmd, "plan", str(model), "--initial-marking", "p1=1,p2=1,p3=1",
              "--final-marking", "p7=1,p8=1,p9=1", "--planner", planner, "--json")
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert set(doc) >= {"initial_marking", "final_marking", "plan", "shortest_plans", "shortest_plans_truncated",
                        "planner", "states_explored", "seconds"}
    assert doc["plan"] == ["t1", "t2", "t3"] and doc["shortest_plans"] == [["t1", "t2", "t3"], ["t2", "t1", "t3"]]


def test_plan_with_connect_puts_its_plan_on_the_cell_for_watchers(demonet_cmd, model, demonet_bus, demonet_endpoint):
    from demonet import messages as m

    plans = demonet_bus.subscribe(demonet_bus.keys.plans)
    out = run(demonet_cmd, "plan", str(model), "--initial-marking", "p1=1,p2=1,p3=1", "--final-marking",
              "p7=1,p8=1,p9=1", "--json", "--connect", demonet_endpoint, "--cell", demonet_bus.keys.cell)
    assert out.returncode == 0, out.stderr
    got = plans.get(timeout=10)
    assert got is not None and got[0] == demonet_bus.keys.plans
    assert m.decode(m.PlanReply, got[1]).plan == json.loads(out.stdout)["plan"] == ["t1", "t2", "t3"]
    out = run(demonet_cmd, "plan", str(model), "--initial-marking", "p1", "--final-marking", "p7",
              "--connect", f"tcp/127.0.0.1:{__import__('demonet.testing').testing.free_port()}", "--cell", "x")
    assert out.returncode != 0 and "no zenoh router or peer answered" in out.stderr and "Traceback" not in out.stderr


def test_plan_from_pnml_and_max_plans(demonet_cmd, model):
    out = run(demonet_cmd, "plan", str(model / "net.pnml"), "--initial-marking", "p1,p2,p3",
              "--final-marking", "p7,p8,p9", "--max-plans", "1", "--json")
    doc = json.loads(out.stdout)
    assert doc["shortest_plans"] == [["t1", "t2", "t3"]] and doc["shortest_plans_truncated"] is True


def test_unreachable_goal_exits_non_zero_with_one_line(demonet_cmd, model):
    out = run(demonet_cmd, "plan", str(model), "--initial-marking", "p7,p8,p9", "--final-marking", "p1,p2,p3")
    assert out.returncode == 3
    assert out.stderr.strip().count("\n") == 0 and "not reachable" in out.stderr


@pytest.mark.parametrize("marking, why", [("p1,p42", "unknown place"), ("p1=x", "not PLACE=COUNT")])
def test_bad_markings_are_one_line_errors(demonet_cmd, model, marking, why):
    out = run(demonet_cmd, "plan", str(model), "--initial-marking", marking, "--final-marking", "p7")
    assert out.returncode != 0 and why in out.stderr and "Traceback" not in out.stderr


@pytest.mark.parametrize("content, why", [("{not json", "not valid JSON"), ('{"format": "x"}', "not a demonet model"),
                                          ('{"format": "demonet-model", "version": 1, "places": 3}', "not a demonet net")])
def test_malformed_model_json_is_a_one_line_error(demonet_cmd, tmp_path, content, why):
    (tmp_path / "model.json").write_text(content)
    out = run(demonet_cmd, "plan", str(tmp_path), "--initial-marking", "p1", "--final-marking", "p2")
    assert out.returncode != 0 and why in out.stderr and "Traceback" not in out.stderr


def test_show_draws_the_net_and_the_reachability_graph(demonet_cmd, model, tmp_path):
    out = run(demonet_cmd, "show", str(model), "--out", str(tmp_path / "pics"))
    assert out.returncode == 0, out.stderr
    for name in ("net.svg", "net.png", "reachability.svg", "reachability.png"):
        assert (tmp_path / "pics" / name).stat().st_size > 100
    svg = (tmp_path / "pics" / "net.svg").read_text()
    assert ">t3<" in svg and "move onto (C)" in svg and "CL, under" in svg


def test_python_dash_m_demonet_lists_every_command():
    import subprocess
    import sys

    from demonet.cli import COMMANDS

    for argv in (["-m", "demonet"], ["-m", "demonet.cli"]):
        out = subprocess.run([sys.executable, *argv, "--help"], capture_output=True, text=True, timeout=60).stdout
        missing = [c for c in [*COMMANDS, "demonstrate", "demo"] if f"    {c} " not in out and f"    {c}\n" not in out]
        assert len(COMMANDS) >= 12 and not missing, (argv, missing)  # demonstrate, demo: the kit's (a plugin's)


def test_learn_with_connect_can_be_watched_from_another_session(demonet_cmd, demonet_bus, demonet_endpoint,
                                                                paper_videos):
    """`learn --connect EP --cell C` joins the cell there: another session sees its observations and nets."""
    nets = demonet_bus.subscribe(demonet_bus.keys.net)
    obs = demonet_bus.subscribe(demonet_bus.keys.observations)
    res = subprocess.run([*demonet_cmd, "learn", str(paper_videos["2block-exact"] / "2block-exact.mp4"), "--out",
                          str(paper_videos["2block-exact"].parent / "watched"), "--quiet", "--connect",
                          demonet_endpoint, "--cell", demonet_bus.keys.cell], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    assert nets.get(timeout=10) is not None  # the learner's net, published as it learned
    assert obs.get(timeout=10) is not None


def test_model_files_are_readable_by_others_like_any_file_written_under_the_umask(tmp_path):
    import os
    import stat

    from demonet.modelio import atomic_write

    atomic_write(tmp_path / "model.json", "{}")
    mask = os.umask(0o022)
    os.umask(mask)
    assert stat.S_IMODE((tmp_path / "model.json").stat().st_mode) == 0o666 & ~mask


def test_docs_wire_md_is_generated_from_the_message_types_and_is_up_to_date():
    from pathlib import Path

    from demonet.wire import markdown

    from demonet.wire import SCHEMA_DIR, schema_files

    doc = (Path(__file__).resolve().parent.parent / "docs" / "wire.md").read_text()
    assert doc == markdown(), "docs/wire.md is out of date: python -m demonet.wire"
    shipped = {p.name: p.read_text() for p in SCHEMA_DIR.glob("*.json")}
    assert shipped == schema_files(), "demonet/schemas/ is out of date: python -m demonet.wire"
    for field in ("`initial_marking`", "`trajectory`", "`encoding`", "(array)"):
        assert field in doc


def test_demonet_schema_prints_a_keys_json_schema(demonet_cmd):
    res = subprocess.run([*demonet_cmd, "schema", "plan"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    parts = doc["definitions"]  # a query key's schema: its request and reply
    assert "PlanRequest" in json.dumps(parts["request"]) and "PlanReply" in json.dumps(parts["reply"])
    res = subprocess.run([*demonet_cmd, "schema", "no/such/key"], capture_output=True, text=True, timeout=60)
    assert res.returncode != 0 and "no such key" in res.stderr and "Traceback" not in res.stderr
