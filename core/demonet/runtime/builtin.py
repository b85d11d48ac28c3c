"""The core's own plugin (entry point ``core``): the paper's learner, the lifted one, and the file sources."""

from __future__ import annotations

from demonet.contract.interfaces import Grounds, Implementation
from .plugins import hookimpl


@hookimpl
def demonet_learner_implementations() -> list[Implementation]:
    from demonet.domain.learner import PaperLearner

    from demonet.domain.lifted import LiftedLearner

    return [Implementation("paper", lambda o: PaperLearner(o.get("model_dir")),
                           "the paper's five steps: states -> places, motion kinds -> transitions"),
            Implementation("lifted", lambda o: LiftedLearner(o.get("model_dir")),
                           "the paper's net, and moves with locations as parameters (lifted.json), grounded "
                           "for each scene: new layouts, more blocks", provides=(Grounds,))]


@hookimpl
def demonet_source_implementations() -> list[Implementation]:
    from .record import McapSource
    from demonet.perception.sources import CameraSource, ImageSource, VideoSource

    return [
        Implementation("video", VideoSource, "a video file, any container OpenCV reads"),
        Implementation("image", ImageSource, "a still image"),
        Implementation("mcap", McapSource, "the frames of an MCAP recording"),
        Implementation("camera", CameraSource, "a live camera (OpenCV device index or URL; a video file plays "
                                               "live at its real rate); a pause ends a demonstration"),
    ]
