"""The README's pictures of what a user sees in Foxglove, made from a real recording.

    .venv/bin/python scripts/readme_pictures.py [--out docs/images]

Films the 3-block demonstration in the simulator, learns it with ``demonet learn --record``, and from the
recording's Foxglove channels draws: ``camera.png``, a frame mid-demonstration as an Image panel shows
it with the annotations channel on (the boxes and labels the vision made, decoded from their protobuf
schema as Foxglove decodes them); ``net.png``, the last picture on ``net/picture`` (the learned net with
its marking)."""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def decoders():
    from mcap_protobuf.decoder import DecoderFactory

    return DecoderFactory()


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--out", default=str(ROOT / "docs" / "images"))
    args = p.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    demonet = str(Path(sys.executable).parent / "demonet")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        subprocess.run([demonet, "demonstrate", "3block-exact", "--out", str(tmp / "v")], check=True,
                       stdout=subprocess.DEVNULL)
        rec = tmp / "learn.mcap"
        subprocess.run([demonet, "learn", str(tmp / "v" / "3block-exact.mp4"), "--out", str(tmp / "m"), "--quiet",
                        "--record", str(rec)], check=True, stdout=subprocess.DEVNULL)
        from mcap.reader import make_reader

        images, notes, nets = [], [], []
        with open(rec, "rb") as fh:
            reader = make_reader(fh, decoder_factories=[decoders()])
            for _schema, channel, _message, proto in reader.iter_decoded_messages(
                    log_time_order=True, topics=[c.topic for c in reader.get_summary().channels.values()
                                                 if c.message_encoding == "protobuf"]):
                if channel.topic.endswith("/image"):
                    images.append(proto)
                elif channel.topic.endswith("/annotations"):
                    notes.append(proto)
                elif channel.topic.endswith("net/picture"):
                    nets.append(proto)
    # a frame where a block is being carried: some annotation labelled "(moving)"
    pick = next((i for i, a in enumerate(notes) if any("moving" in t.text for t in a.texts)), len(notes) // 2)
    frame = cv2.imdecode(np.frombuffer(images[min(pick, len(images) - 1)].data, np.uint8), cv2.IMREAD_COLOR)
    k = 2  # drawn at twice the camera's size, as a viewer on a screen would
    frame = cv2.resize(frame, None, fx=k, fy=k, interpolation=cv2.INTER_CUBIC)
    for pts in notes[pick].points:
        c = pts.outline_color
        poly = np.array([[p.x * k, p.y * k] for p in pts.points], np.int32)
        cv2.polylines(frame, [poly], True, (int(c.b * 255), int(c.g * 255), int(c.r * 255)), 2)
    for t in notes[pick].texts:
        c = t.text_color
        (w, h), _ = cv2.getTextSize(t.text, cv2.FONT_HERSHEY_SIMPLEX, 0.55, 1)
        x, y = int(t.position.x * k), int(t.position.y * k)
        cv2.rectangle(frame, (x, y - h - 4), (x + w + 4, y + 4), (0, 0, 0), -1)  # its background_color
        cv2.putText(frame, t.text, (x + 2, y), cv2.FONT_HERSHEY_SIMPLEX, 0.55,
                    (int(c.b * 255), int(c.g * 255), int(c.r * 255)), 1, cv2.LINE_AA)
    cv2.imwrite(str(out / "camera.png"), frame)
    (out / "net.png").write_bytes(nets[-1].data)
    print(f"{out / 'camera.png'} (frame {pick} of {len(images)}), {out / 'net.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
