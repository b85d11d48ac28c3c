"""``TrackingVision``: a complete vision stage from a labeller (see :mod:`demonet.perception.vision`)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from demonet.contract import messages as m
from demonet.contract.interfaces import Block
from demonet.domain.modelio import atomic_write
from demonet.perception.sources import array_from_frame, read_image
from .tracker import Labeller, Tracker, UnknownColour, tracks_of_image  # noqa: F401 (UnknownColour: re-exported)

FILE = "vision.json"


class TrackingVision:
    """Frames -> observations; pictures -> blocks, with ``labeller``'s names for colours and locations.

    ``kind`` names the vision in vision.json (a model written by one kind is not loaded by another).
    Options: ``model_dir`` (load vision.json from it, and save it there at the end of every
    demonstration), ``learn`` (True: the labeller learns; False for pictures and for a robot that
    looks), ``strict_colours`` (False: a picture's block of a colour never learned is an error
    rather than a new label), ``move_threshold`` (0.1 block), ``rest_frames`` (6, i.e. 0.2 s),
    ``measure`` (True: a picture's block size is measured in it and its positions are not registered to
    the learned locations: pictures from another camera, of blocks anywhere on the table)."""

    def __init__(self, labeller: Labeller, options: dict[str, Any] | None = None, kind: str = "tracking"):
        o = dict(options or {})
        self.kind = kind
        self.labeller = labeller
        self.strict_colours = bool(o.get("strict_colours", False))
        self.measure = bool(o.get("measure", False))
        self.block_scale: float | None = None  # a block's width / the image width, measured in the first video
        self.tracker = Tracker(labeller, move_threshold=float(o.get("move_threshold", 0.1)),
                               rest_frames=int(o.get("rest_frames", 6)), learn=bool(o.get("learn", True)))
        if o.get("model_dir") and (Path(o["model_dir"]) / FILE).exists():
            self.load(Path(o["model_dir"]))
        self.model_dir = Path(o["model_dir"]) if o.get("model_dir") else None
        self._ahead: list[tuple[bytes, Any]] = []  # (a prefetched frame's pixels, its image), the last two

    def process(self, frame: m.Frame) -> m.Observations:
        if frame.demo != self.tracker.demo:
            self.tracker.reset(frame.demo)
        if frame.eos:
            if self.model_dir is not None:
                self.save(self.model_dir)
            return m.Observations(camera=frame.camera, seq=frame.seq, stamp=frame.stamp, objects=[],
                                  demo=frame.demo, eos=True)
        img = None
        for i, (data, ahead) in enumerate(self._ahead):
            if data is frame.data:
                img = ahead
                del self._ahead[:i + 1]
                break
        if img is None:
            img = array_from_frame(frame)
        objects, initial, seg = self.tracker.update(img, frame.stamp)
        if self.block_scale is None and self.tracker.block_px:
            self.block_scale = self.tracker.block_scale = self.tracker.block_px / img.shape[1]
        return m.Observations(camera=frame.camera, seq=frame.seq, stamp=frame.stamp, objects=objects,
                              demo=frame.demo, segment=seg, initial=initial, regions=list(self.tracker.regions))

    def prefetch(self, frame: m.Frame) -> None:
        """The frame that comes next (:class:`~demonet.contract.interfaces.Prefetches`): its segmentation's part
        that needs no earlier frame is begun in a worker process (:mod:`.ahead`)."""
        if frame.eos:
            return
        try:
            img = array_from_frame(frame)
        except ValueError:
            return  # (a frame that does not decode is refused on its own turn, in one line)
        self._ahead = self._ahead[-1:] + [(frame.data, img)]  # (process() is given this frame: the same pixels)
        self.tracker.segmenter.prefetch(img)

    def blocks_in_image(self, image: Any) -> list[Block]:
        img = read_image(image) if isinstance(image, (str, Path)) else image
        tracks = tracks_of_image(self.labeller, img, None if self.measure else self.block_scale,
                                 strict=self.strict_colours, register=not self.measure)
        return [Block(colour=t.colour, pixel=(float(t.px[0]), float(t.px[1])),
                      base_pixel=(float(t.px[0]), float(t.bbox[1] + t.bbox[3])),
                      position=(float(t.rest_pos[0]), float(t.rest_pos[1])), state=t.state) for t in tracks]

    def states_in_image(self, image: Any) -> list[tuple[str, m.State]]:
        """(colour, state) of every block of a picture (a shorthand of ``blocks_in_image``)."""
        return [(b.colour, b.state) for b in self.blocks_in_image(image)]

    def location_x(self, label: str) -> float | None:
        return self.labeller.location_x(label)

    def save(self, model_dir: Path) -> None:
        doc = {"format": "demonet-vision", "version": 1, "kind": self.kind, "maps": self.labeller.to_json(),
               "block_scale": self.block_scale}
        atomic_write(Path(model_dir) / FILE, json.dumps(doc))

    def load(self, model_dir: Path) -> None:
        path = Path(model_dir) / FILE
        try:
            doc = json.loads(path.read_text())
            if doc.get("format") != "demonet-vision" or doc.get("version") != 1:
                raise ValueError("wrong format or version")
            if doc.get("kind") != self.kind:
                raise ValueError(f"it was written by the {doc.get('kind')!r} vision, not {self.kind!r}")
            self.labeller.from_json(doc["maps"])
            self.block_scale = doc.get("block_scale")
            self.tracker.block_scale = self.block_scale
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise ValueError(f"{path}: not a readable vision model ({type(exc).__name__}: {exc})") from None
