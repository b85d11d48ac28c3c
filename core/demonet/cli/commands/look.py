"""``demonet look``: what the vision sees in a picture or a video (the library: :mod:`demonet.perception.vision.look`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

VIDEO = {".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v"}


def _look(args: argparse.Namespace) -> int:
    import cv2

    from demonet.perception.sources import read_image
    from demonet.perception.vision.look import look_image, look_video

    path = Path(args.input)
    if not path.exists():
        raise ValueError(f"{path}: no such file")
    out = Path(args.out) if args.out else None
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() in VIDEO:
        if args.model:
            raise ValueError("--model reads pictures; a video is looked at as the vision segments it")
        frames = [int(v) for v in args.frames.split(",") if v.strip()] if args.frames else None
        looks = look_video(path, frames)
    else:
        vision = None
        if args.model:
            from demonet.usecases.learn import model_vision
            from demonet.runtime.plugins import manager

            vision = manager().create("vision", model_vision(args.model, None),
                                      {"model_dir": str(args.model), "learn": False})
        looks = [look_image(read_image(path), vision)]
    for lk in looks:
        print(lk.summary())
        if out is not None:
            name = f"{path.stem}-look" + (f"-{lk.frame:05d}" if lk.frame is not None else "") + ".png"
            cv2.imwrite(str(out / name), lk.draw())
    if out is not None:
        print(f"overlays: {out}")
    return 0


def register(sub: Any) -> None:
    s = sub.add_parser("look", help="what the vision sees: blocks, the demonstrator, rejected regions (an overlay)")
    s.add_argument("input", help="a picture or a video")
    s.add_argument("--out", help="write an overlay per picture or chosen frame into this folder")
    s.add_argument("--frames", help="a video's frames to look at, comma-separated (default: six spread over it)")
    s.add_argument("--model", help="a picture's blocks named and in their states as the model's vision reads "
                                   "them (or why it refuses the picture); not for videos")


COMMANDS = {"look": _look}
