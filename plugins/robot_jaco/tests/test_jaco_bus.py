"""The JACO as a robot stage of a cell (`demonet run robot --impl jaco`): its blocks set up from a start picture
(the stage's `initial` and `final` options, for a World robot), the plan sent over zenoh on loopback as
`demonet execute` sends it, carried out through the core's robot runner and executor; the reply is what the
JACO's camera sees, and the stage's ground truth (the simulator's, which nothing learned from) agrees."""

from __future__ import annotations

import subprocess

import pytest

from demonet.runtime.bus import Bus, BusConfig
from demonet.tools.testing import free_port


@pytest.fixture
def router(demonet_cmd):
    ep = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen([*demonet_cmd, "router", "--listen", ep], stderr=subprocess.PIPE, text=True)
    try:
        assert "router listening" in proc.stderr.readline()
        yield ep
    finally:
        proc.terminate()
        proc.wait(20)


def test_a_jaco_robot_stage_carries_out_a_plan_sent_over_the_bus(demonet_cmd, router, paper_models, paper_videos,
                                                                   tmp_path):
    v = paper_videos["2block-exact"]
    ep = router
    stage = None
    log = open(tmp_path / "stage.log", "w")  # a file, not a pipe nobody reads while it runs (a full pipe blocks it)
    try:
        stage = subprocess.Popen([*demonet_cmd, "--verbose", "run", "robot", "--impl", "jaco", "--model",
                                  str(paper_models["2block"]), "--option", f"initial={v / 'initial.png'}",
                                  "--option", f"final={v / 'final.png'}", "--connect", ep, "--mode", "client",
                                  "--cell", "jc"], stderr=log, text=True)
        with Bus(BusConfig(connect=[ep], mode="client"), cell="jc") as bus:
            assert bus.wait_alive(["robot"], timeout=240), "the JACO stage never showed"
        res = subprocess.run([*demonet_cmd, "execute", "t1", "t2", "--connect", ep, "--cell", "jc", "--timeout",
                              "300"], capture_output=True, text=True, timeout=400)
        assert res.returncode == 0 and "done: 2 step(s)" in res.stdout, res.stdout + res.stderr
        stage.terminate()
        stage.wait(60)
        log.close()
        err = (tmp_path / "stage.log").read_text()
        assert "ground truth against" in err and "every block where it is to be" in err, err[-3000:]
        assert "Traceback" not in err, err[-3000:]
    finally:
        log.close()
        for p in (stage,):
            if p is not None and p.poll() is None:
                p.terminate()
                try:
                    p.wait(20)
                except subprocess.TimeoutExpired:
                    p.kill()


def test_a_picture_for_a_robot_with_no_world_is_a_one_line_error(demonet_cmd, router, paper_models, paper_videos):
    v = paper_videos["2block-exact"]
    res = subprocess.run([*demonet_cmd, "run", "robot", "--impl", "hardware", "--model", str(paper_models["2block"]),
                          "--option", f"initial={v / 'initial.png'}", "--connect", router,
                          "--mode", "client", "--cell", "jn"], capture_output=True, text=True, timeout=120)
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("demonet: error:")]
    assert res.returncode != 0 and len(lines) == 1 and "declares no World" in lines[0], res.stderr
