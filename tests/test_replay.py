"""Recorded streams replayed into stages running as separate processes (router + vision + motion +
learner + planner, started by `demonet launch`), and MCAP record/replay themselves."""

import json
import signal
import subprocess
import time
from pathlib import Path

import msgspec
import pytest

from demonet import messages as m
from demonet_kit import paper_cases as pc
from demonet.bus import Bus, BusConfig
from demonet.record import read_messages
from demonet.testing import free_port

DATA = Path(__file__).parent / "data"


def launch_file(tmp_path, router, vision="som"):
    doc = {"cell": "replay", "router": {"listen": [router]}, "bus": {"connect": [router]},
           "model": str(tmp_path / "model"),
           "stages": [{"stage": "vision", "impl": vision}, {"stage": "motion", "impl": "dmp-ap"},
                      {"stage": "learner", "impl": "paper"}, {"stage": "planner", "impl": "bfs"}]}
    path = tmp_path / "cell.yaml"
    path.write_text(json.dumps(doc))  # JSON is YAML
    return path


@pytest.fixture
def cell(demonet_cmd, tmp_path, request):
    vision = getattr(request, "param", "som")
    router = f"tcp/127.0.0.1:{free_port()}"
    log = open(tmp_path / "launch.log", "w")
    proc = subprocess.Popen([*demonet_cmd, "launch", str(launch_file(tmp_path, router, vision))],
                            stderr=log, stdout=log, text=True)
    try:
        with Bus(BusConfig(connect=[router]), cell="replay") as bus:
            assert bus.wait_alive(["vision", "motion", "learner", "planner"], timeout=30), bus.alive()
        yield router, tmp_path
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(10)
        log.close()


def replay(demonet_cmd, router, name):
    res = subprocess.run([*demonet_cmd, "replay", str(DATA / f"{name}.mcap"), "--frames-only", "--connect", router,
                          "--cell", "replay"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr


def wait_plan(router, initial, final, places, timeout=20):
    net = None
    with Bus(BusConfig(connect=[router]), cell="replay") as bus:
        updates = bus.subscribe(bus.keys.net)  # the learner's net as it changes, from before it is asked for
        nets = bus.query(bus.keys.net, None, m.NetMsg, timeout=3)  # and the one it has now
        net = nets[0] if nets else None
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if net is not None and len(net.places) >= places:
                replies = bus.query(bus.keys.plan, m.PlanRequest(initial_marking=initial, final_marking=final),
                                    m.PlanReply, timeout=5)
                if replies and replies[0].ok:
                    return net, replies[0]
            item = updates.get(timeout=2.0)  # (the planner asks the learner within 0.5 s: on a loaded machine the
            if item is not None:             # first plan may come back without a net: ask again after a while)
                net = m.decode(m.NetMsg, item[1])
            else:  # no change for a while: ask for the net again (a query that went unanswered on a loaded machine)
                nets = bus.query(bus.keys.net, None, m.NetMsg, timeout=3)
                net = nets[0] if nets else net
    from demonet.petri import PetriNet

    raise AssertionError("no plan within the time allowed; the net: " +
                         (PetriNet.from_message(net).summary() if net is not None else "none"))


@pytest.mark.parametrize("cell", ["som", "grid"], indirect=True)
def test_replayed_two_block_stream_gives_the_papers_net_and_plan(demonet_cmd, cell):
    router, _ = cell
    replay(demonet_cmd, router, "2block-exact")
    net, reply = wait_plan(router, pc.TWO_BLOCK["initial"], pc.TWO_BLOCK["final"], 5)
    assert (len(net.places), len(net.transitions)) == (5, 2)
    assert reply.plan == ["t1", "t2"]


def test_replayed_three_block_streams_in_both_orders_give_one_net_and_both_plans(demonet_cmd, cell):
    router, tmp = cell
    replay(demonet_cmd, router, "3block-exact")
    replay(demonet_cmd, router, "3block-other")
    net, reply = wait_plan(router, pc.THREE_BLOCK["initial"], pc.THREE_BLOCK["final"], 9)
    assert (len(net.places), len(net.transitions)) == (9, 3)
    assert reply.plan == pc.THREE_BLOCK["plan"] and reply.shortest_plans == pc.THREE_BLOCK["shortest_plans"]
    assert (tmp / "model" / "model.json").exists() and (tmp / "model" / "motion.json").exists()


def test_record_and_replay_round_trip(demonet_cmd, tmp_path):
    router = f"tcp/127.0.0.1:{free_port()}"
    r = subprocess.Popen([*demonet_cmd, "router", "--listen", router], stderr=subprocess.DEVNULL)
    out = tmp_path / "again.mcap"
    try:
        rec = subprocess.Popen([*demonet_cmd, "record", "--out", str(out), "--connect", router, "--cell", "rr"],
                               stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        assert "recording" in rec.stderr.readline()
        with Bus(BusConfig(connect=[router]), cell="rr") as bus:
            probe = bus.session.declare_publisher("demonet/rr/frames/front")
            deadline = time.monotonic() + 30
            while not probe.matching_status.matching and time.monotonic() < deadline:  # the recorder's subscription
                bus.session.liveliness().get("demonet/rr/alive/**", timeout=0.05)  # (a round trip to the router)
            assert probe.matching_status.matching
            probe.undeclare()
            seen = bus.subscribe("demonet/rr/**")  # a second listener: when it has every message, so has the recorder
            res = subprocess.run([*demonet_cmd, "replay", str(DATA / "2block-exact.mcap"), "--as-fast-as-possible",
                                  "--connect", router, "--cell", "rr"], capture_output=True, text=True, timeout=120)
            assert res.returncode == 0, res.stderr
            sent = int(res.stdout.split()[1])
            got = 0
            while got < sent and seen.get(timeout=10) is not None:
                got += 1
            assert got == sent
        rec.send_signal(signal.SIGINT)
        rec.wait(10)
    finally:
        r.terminate()
        r.wait(5)
    from demonet.record import type_of

    original = [(t, m.decode(type_of(t), d)) for t, _, d in read_messages(DATA / "2block-exact.mcap")]
    again = [(t, m.decode(type_of(t), d), lt) for t, lt, d in read_messages(out)]
    by_key = {}
    for t, msg in original:
        by_key.setdefault(t, []).append(msg)
    for t in by_key:  # every message of every key, in order, field for field (frames were already JPEG), though
        # the new recording stores them as JSON and the old one as MessagePack
        replayed = [msg for k, msg, _ in again if k == t]
        if t.startswith("frames/") or t == "observations":  # a replay is a stream of its own (one fresh id, the
            # frames' and the observations' that answer them), the rest field for field
            assert len({f.stream for f in replayed}) == 1 and replayed[0].stream not in {f.stream for f in by_key[t]}
            replayed = [msgspec.structs.replace(f, stream=by_key[t][0].stream) for f in replayed]
        assert replayed == by_key[t], t
    assert len(again) == len(original)
    # replayed as fast as possible, yet logged on the camera's time: the frames span what the film does
    frames = [(msg.stamp, lt) for k, msg, lt in again if k == "frames/front" and not msg.eos]
    filmed, logged = frames[-1][0] - frames[0][0], (frames[-1][1] - frames[0][1]) / 1e9
    assert filmed > 5 and abs(logged - filmed) < 1e-6
    assert all(abs((lt - frames[0][1]) / 1e9 - (st - frames[0][0])) < 1e-6 for st, lt in frames)
    # and a stage's output is logged no earlier than the frame it comes from
    frame_time = {msg.seq: lt for k, msg, lt in again if k == "frames/front"}
    assert all(lt == frame_time[msg.seq] for k, msg, lt in again if k == "observations" and not msg.eos)
    from mcap.reader import make_reader

    with open(out, "rb") as fh:
        summary = make_reader(fh).get_summary()
    schemas = {s.name for s in summary.schemas.values()}
    assert {"demonet.Frame", "demonet.Observations", "demonet.MotionMsg", "demonet.NetMsg"} <= schemas
    assert {c.topic for c in summary.channels.values()} >= {f"demonet/rr/{k}" for k in
                                                            ("frames/front", "observations", "motions", "net")}
    assert summary.statistics.message_count > len(original)  # and the channels Foxglove's panels show
    from mcap_protobuf.decoder import DecoderFactory

    decoders, stamps = DecoderFactory(), []
    with open(out, "rb") as fh:
        for schema, channel, message in make_reader(fh).iter_messages(topics=["demonet/rr/frames/front/image"]):
            img = decoders.decoder_for("protobuf", schema)(message.data)
            stamps.append((img.timestamp.seconds * 10**9 + img.timestamp.nanos, message.log_time))
    assert len(stamps) == len(frames) and all(h == lt for h, lt in stamps)  # header stamp = the camera's time
    assert stamps[0][0] > 1_600_000_000 * 10**9  # a date of today, not 1970


def test_a_damaged_recording_is_a_clear_error(demonet_cmd, tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes((DATA / "2block-exact.mcap").read_bytes()[:5000])
    res = subprocess.run([*demonet_cmd, "replay", str(bad), "--as-fast-as-possible"], capture_output=True,
                         text=True, timeout=60)
    assert res.returncode != 0 and "not a readable MCAP" in res.stderr and "Traceback" not in res.stderr


def test_a_recording_of_learn_decodes_in_foxglove_formats_only(demonet_cmd, tmp_path, paper_videos):
    """`learn --record` on the 3-block demonstration: no msgpack channel; every message of every channel decodes
    with what Foxglove reads (JSON against its channel's JSON Schema; protobuf from the schema's descriptors
    alone); frames are JPEG images, blocks are annotated, and so is the demonstrator's hand while it is in
    view (the overlay of `demonet look`); the net is a picture; and replay gives the bus messages back."""
    import json as _json

    import jsonschema
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    rec = tmp_path / "learn.mcap"
    res = subprocess.run([*demonet_cmd, "learn", str(paper_videos["3block-exact"] / "3block-exact.mp4"), "--out",
                          str(tmp_path / "m"), "--quiet", "--record", str(rec)], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    counts: dict[str, int] = {}
    images = annotated = pictures = hand = 0
    decoders = DecoderFactory()
    with open(rec, "rb") as fh:
        reader = make_reader(fh)
        header = reader.get_header()
        assert header.profile == "demonet" and header.library.startswith("demonet ")
        for schema, channel, message in reader.iter_messages():
            assert channel.message_encoding in ("json", "protobuf"), channel
            assert channel.topic.startswith("demonet/embedded/")
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.message_encoding == "json":
                assert schema.encoding == "jsonschema"
                jsonschema.validate(_json.loads(message.data), _json.loads(schema.data))
            else:
                assert schema.encoding == "protobuf"
                decoded = decoders.decoder_for("protobuf", schema)(message.data)
                if schema.name == "foxglove.CompressedImage" and channel.topic.endswith("/image"):
                    assert decoded.format == "jpeg" and decoded.data[:2] == b"\xff\xd8"
                    images += 1
                elif schema.name == "foxglove.CompressedImage":
                    assert channel.topic.endswith("/net/picture") and decoded.data[:4] == b"\x89PNG"
                    pictures += 1
                else:
                    assert schema.name == "foxglove.ImageAnnotations"
                    annotated += bool(decoded.points) and all(len(p.points) == 4 for p in decoded.points)
                    hand += any(t.text == "demonstrator" for t in decoded.texts)
    frames = counts["demonet/embedded/frames/front"]
    assert images == frames - 1  # every frame but the end-of-stream mark
    assert annotated > frames / 2 and pictures >= 2
    assert frames / 4 < hand < frames  # the hand comes in, carries three blocks, and leaves
    assert {"demonet/embedded/observations", "demonet/embedded/motions", "demonet/embedded/net"} <= set(counts)
    back = list(read_messages(rec))
    assert [t for t, _, _ in back].count("frames/front") == frames
    assert all(not t.endswith(("/image", "/annotations", "/picture")) for t, _, _ in back)


def test_the_camera_clock_logs_each_film_over_its_own_length_one_after_the_other():
    """Two 3 s films whose frames arrive 10x faster than filmed: each spans 3 s of log time, the second after
    the first; a stage's output is logged at its frame's time, a message without a stamp after the latest
    frame, an end-of-stream mark at its stream's last time; a wall-clock stamp is kept as it is."""
    from demonet.record import CameraClock

    clock, s = CameraClock(), 10**9
    t0 = 1_800_000_000 * s

    def frame(stream, seq, eos=False):
        return m.Frame(camera="front", seq=seq, stamp=seq / 30, width=0, height=0, encoding="jpeg", data=b"",
                       stream=stream, eos=eos)

    first = [clock.log_time(frame("a", i), t0 + i * s // 300) for i in range(91)]
    assert first[0] == t0 and abs(first[-1] - first[0] - 3 * s) < 1000  # 3 s filmed, 0.3 s arrived
    obs = m.Observations(camera="front", seq=45, stamp=45 / 30, objects=[], stream="a")
    assert clock.log_time(obs, t0 + s) == first[45]  # logged at its frame's time, though it came later
    motion = m.DemoBoundary(demo="a", edge="end")
    assert clock.log_time(motion, t0 + 91 * s // 300) >= first[-1]  # after the frame before it
    assert clock.log_time(frame("a", 91, eos=True), t0 + 92 * s // 300) == first[-1]
    second = [clock.log_time(frame("b", i), t0 + (100 + i) * s // 300) for i in range(91)]
    assert second[0] >= first[-1] and abs(second[-1] - second[0] - 3 * s) < 1000  # after the first film
    stamped = m.Frame(camera="top", seq=0, stamp=1_900_000_000.5, width=0, height=0, encoding="jpeg", data=b"")
    assert clock.log_time(stamped, t0) == 1_900_000_000_500_000_000
