"""The simulator's camera as a live source: performs a scenario and publishes what it films."""

from __future__ import annotations

import queue
import threading
import time
from typing import Any, Iterator

import numpy as np

from demonet.messages import Frame
from demonet.sources import eos_frame, frame_from_array

from .demonstrator import Demonstrator
from demonet_kit.scenario import load_scenario


class SimCameraSource:
    """Options: ``scenario`` (name or file), ``realtime`` (true: paced at the scenario's fps)."""

    live = True

    def __init__(self, options: dict[str, Any]):
        if "scenario" not in options:
            raise ValueError("the sim-camera source needs a scenario (--option scenario=2block-exact)")
        self.scenario = load_scenario(options["scenario"])
        self.realtime = bool(options.get("realtime", True))
        self.camera = str(options.get("camera", "front"))

    def frames(self) -> Iterator[Frame]:
        q: queue.Queue = queue.Queue(maxsize=4)
        demo = Demonstrator(self.scenario)
        name = self.scenario.name

        def film() -> None:
            try:
                demo.film(lambda rgb, ft: q.put((np.ascontiguousarray(rgb[:, :, ::-1]), ft.frame, ft.t)))
            finally:
                q.put(None)

        threading.Thread(target=film, daemon=True).start()
        t0 = time.monotonic()
        seq = 0
        while (item := q.get()) is not None:
            img, seq, t = item
            if self.realtime:
                delay = t0 + t - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            yield frame_from_array(img, seq, t, name, self.camera)
        yield eos_frame(seq + 1, name, self.camera)
