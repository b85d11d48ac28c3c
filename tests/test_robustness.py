"""Bad input and faults: one-line errors for bad files, fuzzed messages at every stage, no half-written model."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from demonet import messages as m
from demonet_kit import paper_cases as pc
from demonet.bus import Bus, BusConfig
from demonet.learner import PaperLearner
from demonet.testing import free_port

DATA = Path(__file__).parent / "data"


def run(cmd, *args, timeout=120):
    return subprocess.run([*cmd, *args], capture_output=True, text=True, timeout=timeout)


def one_line_error(res, *words):
    assert res.returncode != 0, res.stdout
    assert "Traceback" not in res.stderr, res.stderr
    lines = [ln for ln in res.stderr.splitlines() if ln.startswith("demonet: error:")]
    assert len(lines) == 1, res.stderr
    for w in words:
        assert w in lines[0], lines[0]


@pytest.fixture
def model(tmp_path):
    PaperLearner(tmp_path / "model").learn(pc.two_block_exact())
    return tmp_path / "model"


def test_corrupt_truncated_and_empty_videos_are_one_line_errors_and_the_model_is_kept(demonet_cmd, tmp_path, model):
    before = (model / "model.json").read_bytes()
    good = (DATA / "2block-exact-initial.png").read_bytes()
    cases = {"empty.mp4": b"", "garbage.mp4": os.urandom(4000), "truncated.mp4": good[:300],
             "missing.mp4": None}
    for name, content in cases.items():
        path = tmp_path / name
        if content is not None:
            path.write_bytes(content)
        res = run(demonet_cmd, "learn", str(path), "--out", str(model), "--model", str(model), "--quiet")
        one_line_error(res, name)
        assert res.stderr.strip().count("\n") == 0, res.stderr  # the error alone: no FFmpeg noise before it
        assert (model / "model.json").read_bytes() == before  # nothing learned is lost


def test_pictures_without_blocks_or_with_unknown_colours_are_one_line_errors(demonet_cmd, tmp_path, paper_models,
                                                                               paper_videos):
    import cv2

    blank = tmp_path / "blank.png"
    cv2.imwrite(str(blank), np.full((240, 320, 3), 120, np.uint8))
    m2 = paper_models["2block"]
    start = paper_videos["2block-exact"] / "initial.png"
    one_line_error(run(demonet_cmd, "plan", str(m2), "--initial", str(blank), "--final", str(start)), "no blocks")
    img = cv2.imread(str(start))
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    hsv[..., 0] = np.where(hsv[..., 1] > 120, 28, hsv[..., 0])  # every block turned yellow: never seen
    yellow = tmp_path / "yellow.png"
    cv2.imwrite(str(yellow), cv2.cvtColor(hsv, cv2.COLOR_HSV2BGR))
    one_line_error(run(demonet_cmd, "plan", str(m2), "--initial", str(yellow), "--final", str(start)),
                   "never seen")
    one_line_error(run(demonet_cmd, "plan", str(m2), "--initial", str(tmp_path / "nope.png"), "--final",
                       str(start)), "no such image")


@pytest.mark.parametrize("content, why", [
    ("<pnml><net id='n'><place id='a'/><arc id='x' source='a' target='b'/></net></pnml>", "unknown node"),
    ("not xml at all", "not well-formed"), ("", "not well-formed")])
def test_malformed_pnml_is_a_one_line_error(demonet_cmd, tmp_path, content, why):
    path = tmp_path / "net.pnml"
    path.write_text(content)
    one_line_error(run(demonet_cmd, "plan", str(path), "--initial-marking", "a", "--final-marking", "a"), why)


def test_markings_naming_unknown_places_are_one_line_errors(demonet_cmd, model):
    one_line_error(run(demonet_cmd, "plan", str(model), "--initial-marking", "p1,p77", "--final-marking", "p4"),
                   "unknown place", "p77")


def stage_procs(demonet_cmd, router, cell, model):
    names = [("vision", "som"), ("motion", "dmp-ap"), ("learner", "paper"), ("planner", "bfs")]
    return [subprocess.Popen([*demonet_cmd, "run", st, "--impl", impl, "--connect", router, "--cell", cell,
                              "--model", str(model)], stderr=subprocess.DEVNULL) for st, impl in names]


def test_fuzzed_messages_at_every_stage_key_leave_every_stage_running_and_the_model_unchanged(demonet_cmd, tmp_path,
                                                                                              model):
    router = f"tcp/127.0.0.1:{free_port()}"
    r = subprocess.Popen([*demonet_cmd, "router", "--listen", router], stderr=subprocess.DEVNULL)
    procs = []
    try:
        with Bus(BusConfig(connect=[router]), cell="fz") as probe:
            assert probe.wait_connected(10)  # the router is up
        procs = stage_procs(demonet_cmd, router, "fz", model)
        before = (model / "model.json").read_bytes()
        rng = np.random.default_rng(7)
        with Bus(BusConfig(connect=[router]), cell="fz") as bus:
            assert bus.wait_alive(["vision", "motion", "learner", "planner"], timeout=30)
            keys = [bus.keys.frames("front"), bus.keys.observations, bus.keys.motions, bus.keys.net]
            pubs = [bus.publisher(k) for k in keys]
            wrong = [m.encode(x) for x in (
                m.PlanRequest(initial_marking={"p1": 1}, final_marking={"p2": 1}),
                m.NetMsg(revision=99, places=[], transitions=[]),
                m.Frame(camera="front", seq=1, stamp=0, width=10, height=10, encoding="bgr8", data=b"short"),
                m.Frame(camera="front", seq=1, stamp=0, width=2, height=2, encoding="jpeg", data=b"notjpeg"),
                m.MotionEvent(demo="fz", index=0, object="ghost", kind="m1", changes=[]),
                m.Observations(camera="front", seq=0, stamp=0, objects=[], demo="fz",
                               segment=m.MotionSegment(object="x", trajectory=[], changes=[])),
            )]
            n = 0
            while n < 10_000:
                if rng.random() < 0.5:
                    payload = rng.bytes(int(rng.integers(0, 300)))
                else:
                    payload = wrong[int(rng.integers(len(wrong)))]
                pubs[n % len(pubs)].put_bytes(payload)
                n += 1
            for junk in (b"", b"\xc1", wrong[1], wrong[4]):  # and at the queryables
                list(bus.session.get(bus.keys.plan, payload=junk, timeout=2))
                list(bus.session.get(bus.keys.net, payload=junk, timeout=2))
            # a stage answers a query only after everything queued before it in its inbox: once the motion
            # stage has answered its log and the learner the net, they have handled all the junk
            assert bus.query(bus.keys.motion_log, None, m.MotionLog, timeout=30)
            assert bus.query(bus.keys.net, None, m.NetMsg, timeout=30)
            assert all(p.poll() is None for p in procs), [p.poll() for p in procs]
            # their tokens are still there (asked until the router answers: right after the flood a first
            # liveliness query can come back empty within its second)
            assert bus.wait_alive(["vision", "motion", "learner", "planner"], timeout=15), bus.alive()
            replies = bus.query(bus.keys.plan, m.PlanRequest(initial_marking={"p1": 1, "p2": 1},
                                                             final_marking={"p4": 1, "p5": 1}), m.PlanReply, timeout=10)
            assert replies and replies[0].plan == ["t1", "t2"]
        doc_before, doc_after = json.loads(before), json.loads((model / "model.json").read_bytes())
        for k in ("places", "transitions"):
            assert doc_after[k] == doc_before[k]
    finally:
        for p in procs:
            p.terminate()
        for p in procs:
            p.wait(5)
        r.terminate()
        r.wait(5)


WRITER = """
import sys
from demonet_kit import paper_cases as pc
from demonet.learner import PaperLearner
lr = PaperLearner(sys.argv[1])
print("ready", flush=True)
i = 0
while True:  # rewrite the model as fast as it can, as a learner does after every change
    lr.learn(pc.three_block("exact") if i % 2 else pc.two_block_tap())
    lr.demonstrations.clear(); lr.applied.clear()
    lr._commit()
    i += 1
"""


def test_a_learner_killed_while_writing_leaves_a_whole_model(tmp_path):
    from demonet.modelio import load_net, read_model_json

    model = tmp_path / "model"
    PaperLearner(model).learn(pc.two_block_exact())
    rng = np.random.default_rng(3)
    for _ in range(15):
        p = subprocess.Popen([sys.executable, "-c", WRITER, str(model)], stdout=subprocess.PIPE, text=True)
        assert p.stdout.readline().strip() == "ready"
        time.sleep(float(rng.uniform(0.01, 0.2)))
        p.send_signal(signal.SIGKILL)
        p.wait(5)
        doc = read_model_json(model)  # whole JSON every time
        net = load_net(model)
        assert len(net.places) == len(doc["places"]) >= 5
        assert load_net(model / "net.pnml").places.keys() <= net.places.keys()


def test_an_out_path_that_is_a_file_and_a_huge_picture_are_one_line_errors(demonet_cmd, tmp_path, model):
    """`learn --out FILE` and a 20000x20000 PNG (refused from its header, before any decoding) are one-line
    errors."""
    import struct
    import zlib

    (tmp_path / "afile").write_text("x")
    res = subprocess.run([*demonet_cmd, "learn", str(DATA / "2block-exact.mcap"), "--out", str(tmp_path / "afile")],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode != 0 and "is a file" in res.stderr and "Traceback" not in res.stderr, res.stderr

    def chunk(kind, body):
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))

    huge = tmp_path / "huge.png"
    huge.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", 20000, 20000, 8, 2, 0, 0, 0))
                     + chunk(b"IEND", b""))
    res = subprocess.run([*demonet_cmd, "plan", str(model), "--initial", str(huge), "--final", str(huge)],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode != 0 and "20000x20000" in res.stderr and "Traceback" not in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


def test_the_motion_log_is_append_only_survives_a_torn_record_and_reads_the_first_format(tmp_path):
    from demonet import messages as m
    from demonet.motionlog import HEADER, MotionLogFile, Record

    path = tmp_path / "motions.log"
    log = MotionLogFile(path)
    start = m.DemoBoundary(demo="d", edge="start")
    event = m.MotionEvent(demo="d", index=0, object="red", kind="m1", changes=[])
    log.append(Record("d", 0, start))
    size = path.stat().st_size
    log.append(Record("d", 7, event))
    grown = path.stat().st_size - size
    log.append(Record("d", 9, m.MotionEvent(demo="d", index=1, object="red", kind="m1", changes=[])))
    assert path.stat().st_size - size == 2 * grown  # each record appended, nothing rewritten
    log.close()
    with open(path, "ab") as fh:  # a crash in the middle of a record
        fh.write(b"\x40\x00\x00\x00partial")
    again = MotionLogFile(path)
    assert [r.seq for r in again.records] == [0, 7, 9] and path.read_bytes().startswith(HEADER)
    again.append(Record("d", 7, event))  # the same observation's message again (a stream sent twice)
    again.close()
    assert [r.seq for r in MotionLogFile(path).records] == [0, 7, 9]  # compacted on open
    old = tmp_path / "old.log"
    old.write_bytes(m.encode(m.MotionLog(messages=[start, event])))
    first = MotionLogFile(old)
    assert first.messages == [start, event] and old.read_bytes().startswith(HEADER)
    first.close()


def test_a_restarted_motion_stage_numbers_on_from_its_log_and_skips_what_it_already_sent(tmp_path):
    from demonet import messages as m
    from demonet.bus import Bus, BusConfig
    from demonet.plugins import manager
    from demonet.stage import MotionRunner

    seg = m.MotionSegment(object="red", changes=[], trajectory=[m.TrajectoryPoint(t / 10, t * 0.1, 0.0)
                                                                for t in range(12)])
    with Bus(BusConfig(local=True), cell="mr") as bus:
        first = MotionRunner(bus, manager().create("motion", "dmp-ap", {}), model_dir=str(tmp_path), token=False)
        first.setup()
        for o in (m.Observations(camera="front", seq=0, stamp=0, objects=[], demo="d", initial=[]),
                  m.Observations(camera="front", seq=40, stamp=1, objects=[], demo="d", segment=seg)):
            first._observe(o)
        first.file.close()
        again = MotionRunner(bus, manager().create("motion", "dmp-ap", {}), model_dir=str(tmp_path), token=False)
        again.setup()
        again._observe(m.Observations(camera="front", seq=40, stamp=1, objects=[], demo="d", segment=seg))  # seen
        again._observe(m.Observations(camera="front", seq=90, stamp=2, objects=[], demo="d", segment=seg))
        again.file.close()
    events = [x for x in again.log if isinstance(x, m.MotionEvent)]
    assert [(e.demo, e.index) for e in events] == [("d", 0), ("d", 1)]


# ------------------------------------------------------------- one writer per model folder, a folder commits as one
@pytest.fixture(scope="module")
def drawn_videos(tmp_path_factory):
    """Two short demonstrations from the OpenCV renderer (no simulator): 2block-exact and 2block-tap."""
    root = tmp_path_factory.mktemp("drawn")
    out = {}
    for name in ("2block-exact", "2block-tap"):
        res = run([str(Path(sys.executable).parent / "demonet")], "demonstrate", name, "--renderer", "drawn",
                  "--size", "320x240", "--out", str(root / name))
        assert res.returncode == 0, res.stderr
        out[name] = root / name / f"{name}.mp4"
    return out


def _folder(path):
    return {f.name: f.read_bytes() for f in sorted(Path(path).iterdir()) if f.is_file()}


def test_a_second_writer_of_a_model_folder_is_refused_naming_the_holder(demonet_cmd, tmp_path, drawn_videos):
    model = tmp_path / "M"
    assert run(demonet_cmd, "learn", str(drawn_videos["2block-exact"]), "--out", str(model), "--quiet").returncode == 0
    before = _folder(model)
    holder = subprocess.Popen([sys.executable, "-c", "import sys; from demonet.modelio import ModelLock; "
                               f"lk = ModelLock({str(model)!r}, ('learner',), 'demonet run learner'); "
                               "print('held', flush=True); sys.stdin.read()"],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        res = run(demonet_cmd, "learn", str(drawn_videos["2block-tap"]), "--model", str(model), "--out", str(model),
                  "--quiet")
        one_line_error(res, "being written by", f"pid {holder.pid}", "demonet run learner")
        # a second learner stage of the folder too
        res = run(demonet_cmd, "run", "learner", "--model", str(model), "--connect", "tcp/127.0.0.1:1")
        one_line_error(res, "being written by", f"pid {holder.pid}")
    finally:
        holder.stdin.close()
        holder.wait(timeout=30)
    assert _folder(model) == before  # the refused writer changed nothing
    # the holder gone (the kernel drops its lock however it ends), the next writer goes ahead
    res = run(demonet_cmd, "learn", str(drawn_videos["2block-tap"]), "--model", str(model), "--out", str(model),
              "--quiet")
    assert res.returncode == 0, res.stderr
    doc = json.loads((model / "model.json").read_text())
    assert {d["name"] for d in doc["demonstrations"]} == {"2block-exact", "2block-tap"}
    assert set(json.loads((model / "videos.json").read_text())) == {"2block-exact", "2block-tap"}


def test_a_failed_learn_adds_nothing_and_a_full_disk_is_one_line(tmp_path, drawn_videos, monkeypatch, capsys,
                                                                   caplog):
    from demonet import cli
    from demonet.pipeline import learn

    model = tmp_path / "M"
    learn([drawn_videos["2block-exact"]], model, quiet=True)
    before = _folder(model)

    def refuse(res):
        assert (Path(res.model_dir) / "model.json").exists()  # the new revision was written, beside the folder
        raise ValueError("refused by the check")

    with pytest.raises(ValueError, match="refused by the check"):
        learn([drawn_videos["2block-tap"]], model, model=model, quiet=True, check=refuse)
    assert _folder(model) == before
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.endswith(".lock")) == ["M"]  # no copy left
    # a full disk while the learner saves: one line, no traceback, at once (not a 60 s wait), nothing added
    import errno

    from demonet import model as modelmod

    def full(path, data):
        raise OSError(errno.ENOSPC, "No space left on device", str(path))

    monkeypatch.setattr(modelmod, "atomic_write", full)
    capsys.readouterr()
    code = cli.main(["learn", str(drawn_videos["2block-tap"]), "--model", str(model), "--out", str(model), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1 and "No space left on device" in err and "Traceback" not in err, err
    logged = [r for r in caplog.records if r.levelno >= 40 or r.exc_info]  # the stages' threads said nothing more
    assert not logged, [r.getMessage() for r in logged]
    assert _folder(model) == before
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.endswith(".lock")) == ["M"]


KILL_AT = """
import os, signal, sys
from pathlib import Path
from demonet import modelio
where = sys.argv[2]
if where == "between":  # a filesystem without renameat2: the two renames of the fallback, killed between them
    modelio._exchange = lambda a, b: False
    real = os.rename
    def rename(a, b):
        real(a, b)
        if str(b).endswith(".old"):
            os.kill(os.getpid(), signal.SIGKILL)
    os.rename = rename
with modelio.ModelTransaction(sys.argv[1], "test") as work:
    (work / "model.json").write_text("half a new revision")
    (work / "videos.json").write_text("{}")
    if where == "before":
        os.kill(os.getpid(), signal.SIGKILL)
"""


@pytest.mark.parametrize("where", ["before", "between"])
def test_a_writer_killed_at_its_commit_leaves_the_previous_revision_whole(tmp_path, where):
    from demonet.model import Model
    from demonet.modelio import ModelTransaction

    model = tmp_path / "M"
    PaperLearner(model).learn(pc.two_block_exact())
    before = _folder(model)
    res = subprocess.run([sys.executable, "-c", KILL_AT, str(model), where], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == -signal.SIGKILL, res.stderr
    # the next writer puts the folder back in order (holding the lock): the previous revision, whole
    with ModelTransaction(model, "next") as work:
        assert _folder(work) == before
    assert _folder(model) == before
    assert Model.load(model).net.transitions
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.endswith(".lock")) == ["M"]


# ------------------------------------------------------------------ every input bounded before it is decoded or planned
def _tiff_bomb(path, side=30000):
    """An 11 kB TIFF whose header declares side x side pixels (8-bit grey, one strip)."""
    import struct

    entries = [(256, 4, side), (257, 4, side), (258, 3, 8), (259, 3, 1), (262, 3, 1), (273, 4, 8 + 2 + 12 * 9 + 4),
               (277, 3, 1), (278, 4, side), (279, 4, side * side)]
    ifd = struct.pack("<H", len(entries)) + b"".join(
        struct.pack("<HHII", t, ty, 1, v) if ty == 4 else struct.pack("<HHIHH", t, ty, 1, v, 0) for t, ty, v in entries)
    path.write_bytes(b"II*\0" + struct.pack("<I", 8) + ifd + b"\0\0\0\0" + b"\0" * 10000)
    return path


def test_the_pixel_cap_holds_for_every_format_opencv_reads(demonet_cmd, tmp_path, model):
    from demonet.sources import SourceError, read_image

    bomb = _tiff_bomb(tmp_path / "bomb.tif")
    with pytest.raises(SourceError, match="megapixels"):
        read_image(bomb)
    res = run(demonet_cmd, "plan", str(model), "--initial", str(bomb), "--final", str(bomb))
    one_line_error(res, "megapixels")


def test_the_local_plan_command_has_the_planner_stages_caps(demonet_cmd, model):
    from demonet.interfaces import Budget
    from demonet.stage import CAP_PLANS, CAP_SECONDS, CAP_STATES, capped

    res = run(demonet_cmd, "plan", str(model), "--initial-marking", "p1=1000000000,p2=1", "--final-marking", "p4=1")
    one_line_error(res, "refused", "1000 tokens")
    got = capped(Budget(max_states=10 ** 12, max_seconds=1e9, max_plans=10 ** 9), Budget(CAP_STATES, CAP_SECONDS,
                                                                                         CAP_PLANS))
    assert (got.max_states, got.max_seconds, got.max_plans) == (CAP_STATES, CAP_SECONDS, CAP_PLANS)


@pytest.mark.parametrize("edit, why", [
    (lambda d: d["transitions"][0]["inputs"].update({"p1": "Infinity"}), "Infinity"),
    (lambda d: d.update(revision="NaN"), "NaN"),
    (lambda d: d.update(revision="1e308"), "1e308"),
    (lambda d: d["transitions"][0]["outputs"].update({d["places"][0]["id"]: "100000"}), "a weight of 100000"),
    (lambda d: d["transitions"][0].update(id="../../etc"), "a ../ id"),
    (lambda d: d["transitions"][0].update(id="t1\nt2"), "a newline"),
    (lambda d: d["places"][0].update(id="p\u202e1"), "a right-to-left override"),
    (lambda d: d.update(places=[{"id": "x" * 5000, "location": "L", "relation": "none"}]), "a 5000-character id"),
])
def test_numbers_and_ids_in_a_model_file_are_bounded(demonet_cmd, tmp_path, model, edit, why):
    doc = json.loads((model / "model.json").read_text())
    edit(doc)
    text = json.dumps(doc)
    for word in ("Infinity", "NaN", "1e308", "100000"):  # as a number, not a string
        text = text.replace(f'"{word}"', word)
    (model / "model.json").write_text(text)
    res = run(demonet_cmd, "plan", str(model), "--initial-marking", "p1=1,p2=1", "--final-marking", "p4=1,p5=1")
    one_line_error(res, "model.json")
    line = [ln for ln in res.stderr.splitlines() if ln.startswith("demonet: error:")][0]
    assert line.isascii() and line.isprintable() and len(line) < 400, line  # shown safely, and short


def test_a_journal_line_too_deep_or_too_long_is_skipped_like_any_bad_line(tmp_path):
    from demonet.journal import MAX_LINE, ExecutionJournal, Request

    path = tmp_path / "executions.jsonl"
    j = ExecutionJournal(path)
    j.write("a", Request(plan=["t1"]))
    j.close()
    with open(path, "a") as fh:
        fh.write('{"id": "b", "k": "request", "d": ' + "[" * 100_000 + "]" * 100_000 + "}\n")
        fh.write('{"id": "c", "k": "request", "d": "' + "x" * (MAX_LINE + 10) + '"}\n')
    j = ExecutionJournal(tmp_path / "executions.jsonl")
    j.write("d", Request(plan=["t2"]))  # and it takes requests with ids again
    assert set(j.runs) == {"a", "d"}
    j.close()


def test_overlong_and_odd_cell_camera_and_key_names_are_one_line_errors(demonet_cmd, demonet_endpoint):
    from demonet.bus import Bus, BusConfig, check_key

    res = run(demonet_cmd, "status", "--cell", "c" * 70_000, "--connect", demonet_endpoint, "--timeout", "0.2")
    one_line_error(res, "cell name", "70000 characters")
    for cell in ("a/b", "**", "caf\u00e9", "", "x\ny"):
        res = run(demonet_cmd, "status", "--cell", cell, "--connect", demonet_endpoint, "--timeout", "0.2")
        one_line_error(res, "cell name")
    for bad in ("demonet/c/frames//front", "demonet/c/frames/*", "demonet/c/**", "/demonet/c", "demonet/c/" + "k" * 10 ** 6,
                "demonet/c/a b", "demonet/c/x?y"):
        with pytest.raises(ValueError):
            check_key(bad)
    with Bus(BusConfig(mode="peer", local=True), cell="c") as bus:
        with pytest.raises(ValueError, match="characters"):
            bus.publisher("demonet/c/" + "k" * 10 ** 6)
        with pytest.raises(ValueError, match="camera name"):
            bus.keys.frames("x" * 70_000)


def test_running_out_of_file_descriptors_is_a_one_line_error(demonet_cmd, demonet_endpoint):
    res = subprocess.run(["bash", "-c", f"ulimit -n 40; exec {demonet_cmd[0]} status --connect {demonet_endpoint} "
                                        "--timeout 0.2"], capture_output=True, text=True, timeout=120)
    one_line_error(res, "file descriptors", "ulimit -n")


def test_execute_waits_30_s_by_default_and_names_what_is_missing(demonet_cmd, demonet_endpoint):
    from demonet.remote import TIMEOUT

    assert TIMEOUT == 30.0
    with Bus(BusConfig(mode="peer", listen=[demonet_endpoint]), cell="lonely") as bus:
        res = run(demonet_cmd, "execute", "t1", "--cell", "lonely", "--connect", demonet_endpoint, "--timeout", "1")
        one_line_error(res, "no robot stage is alive", "lonely/alive/robot")
        bus.token("robot")  # a token with nothing behind it
        res = run(demonet_cmd, "execute", "t1", "--cell", "lonely", "--connect", demonet_endpoint, "--timeout", "3")
        one_line_error(res, "token is up", "nothing answered", "robot/execute")
        for plan in ("../x", "t1\u202e", "t" * 500):
            res = run(demonet_cmd, "execute", plan, "--cell", "lonely", "--connect", demonet_endpoint, "--timeout", "1")
            one_line_error(res, "not an id")


def _mcap(path, messages):
    from mcap.writer import Writer

    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        channels = {}
        for topic, t, data in messages:
            if topic not in channels:
                channels[topic] = w.register_channel(topic=topic, message_encoding="msgpack", schema_id=0)
            w.add_message(channels[topic], log_time=t, data=data, publish_time=t)
        w.finish()
    return path


def test_replay_clamps_time_gaps_and_refuses_topics_that_are_no_exact_key(demonet_cmd, tmp_path, caplog):
    from demonet.record import MAX_GAP, replay

    obs = m.encode(m.Observations(camera="front", seq=0, stamp=0.0, demo="d", objects=[]))
    gap = _mcap(tmp_path / "gap.mcap", [("demonet/c/observations", 0, obs), ("demonet/c/observations", 10 ** 17, obs)])
    with Bus(BusConfig(mode="peer", local=True), cell="c") as bus:
        assert replay(bus, gap) == 2  # played at its rate: a 3-year gap played as MAX_GAP (the test would hang else)
    assert MAX_GAP == 1.0 and any("played as 1 s" in r.getMessage() for r in caplog.records)
    for bad in ("demonet/c/frames//front", "demonet/c/frames/*", "demonet/c/frames/**", "demonet/c/frames/$*"):
        f = _mcap(tmp_path / "bad.mcap", [(bad, 0, obs)])
        res = run(demonet_cmd, "replay", str(f), "--as-fast-as-possible")
        one_line_error(res, "recorded topic")


def test_ids_and_weights_of_a_pnml_file_are_bounded_like_a_model_files(demonet_cmd, tmp_path):
    head = ('<?xml version="1.0"?><pnml xmlns="http://www.pnml.org/version-2009/grammar/pnml"><net id="n" '
            'type="http://www.pnml.org/version-2009/grammar/ptnet"><page id="pg">')
    for place, weight, words in (("a&#10;FAKE", 1, ["place id", "\\n"]), ("a&#8238;b", 1, ["place id", "\\u202e"]),
                                 ("a", 10 ** 8, ["arc weight", "100000000"])):
        f = tmp_path / "bad.pnml"
        f.write_text(f'{head}<place id="{place}"/><place id="b"/><transition id="go"/><arc id="x" source="{place}" '
                     f'target="go"/><arc id="y" source="go" target="b"><inscription><text>{weight}</text>'
                     '</inscription></arc></page></net></pnml>')
        res = run(demonet_cmd, "plan", str(f), "--initial-marking", "b=1", "--final-marking", "b=1")
        one_line_error(res, *words)
        line = [ln for ln in res.stderr.splitlines() if ln.startswith("demonet: error:")][0]
        assert line.isascii() and line.isprintable(), line


def test_odd_place_names_in_a_marking_are_one_line_errors_shown_escaped(demonet_cmd, model):
    for name in ("p1\nFAKE", "p1\u202e", "../p1", "p" * 300):
        res = run(demonet_cmd, "plan", str(model), "--initial-marking", f"{name}=1", "--final-marking", "p4=1")
        one_line_error(res, "is not an id")
        line = [ln for ln in res.stderr.splitlines() if ln.startswith("demonet: error:")][0]
        assert line.isascii() and line.isprintable() and len(line) < 300, line
