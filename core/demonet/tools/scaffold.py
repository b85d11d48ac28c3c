"""``demonet new-plugin STAGE NAME [--dir DIR]``: a new plugin distribution to start from.

It writes ``DIR/demonet-NAME/`` with a pyproject (entry point in the group ``demonet``), a
package with a working implementation of the stage, a README and a passing test that uses
``demonet.tools.testing``. ``pip install -e DIR/demonet-NAME`` makes it show in ``demonet plugins``
and selectable with ``--impl NAME`` (``--planner NAME`` for ``demonet plan``).
"""

from __future__ import annotations

import keyword
import re
from pathlib import Path

from demonet.contract.interfaces import PROTOCOLS, STAGES

PYPROJECT = '''[build-system]
requires = ["setuptools>=64"]
build-backend = "setuptools.build_meta"

[project]
name = "demonet-{name}"
version = "0.1.0"
description = "A demonet {stage} plugin: {name}"
requires-python = ">=3.10"
dependencies = ["demonet"]

[project.entry-points.demonet]
{module} = "{module}"

[tool.setuptools]
packages = ["{module}"]
'''

README = '''# demonet-{name}

A demonet **{stage}** plugin. Install it next to demonet and it is found through its entry point:

```
pip install -e .
demonet plugins          # lists {stage} '{name}'
{usage}
pytest tests             # its own test, with demonet.testing's fixtures
```

The hook it implements is `demonet_{stage}_implementations` (see demonet's docs/plugins.md);
the object its factory returns follows `demonet.interfaces.{proto}`.
'''

IMPLS = {
    "source": '''from demonet.messages import Frame
from demonet.sources import eos_frame, frame_from_array


class {cls}:
    """Frames of a red block sliding across a grey table (replace with your camera or files)."""

    live = False

    def __init__(self, options: dict[str, Any]):
        self.count = int(options.get("frames", 30))

    def frames(self) -> Iterator[Frame]:
        import numpy as np

        for i in range(self.count):
            img = np.full((240, 320, 3), 128, np.uint8)
            x = 40 + 6 * i
            img[150:180, x:x + 30] = (30, 30, 220)
            yield frame_from_array(img, i, i / 30, "{name}")
        yield eos_frame(self.count, "{name}")
''',
    "vision": '''from demonet.vision import Blob, TrackingVision, hue_name


class {cls}Labeller:
    """Names for colours and locations; the core's vision toolkit (demonet.vision) does the rest:
    segmentation, tracking, support and release, states, motion segments, pictures.

    Colours: fixed hue bins (replace with your classifier). Locations: a new location where a block
    first rests more than half a block from every location so far (replace with your map)."""

    def __init__(self) -> None:
        self.places: dict[str, float] = {{}}

    def match(self, blob: Blob) -> str | None:
        return hue_name(blob.hue)

    def colour(self, blob: Blob, learn: bool) -> str:
        return hue_name(blob.hue)

    def location(self, x: float, learn: bool) -> str:
        near = min(self.places.items(), key=lambda kv: abs(kv[1] - x), default=None)
        if near is not None and abs(near[1] - x) <= 0.45:
            return near[0]
        label = f"at{{x:+.1f}}"
        if learn:
            self.places[label] = x
        return label

    def location_x(self, label: str) -> float | None:
        return self.places.get(label)

    def location_prototypes(self) -> list[float]:
        return list(self.places.values())

    def to_json(self) -> dict:
        return {{"places": self.places}}

    def from_json(self, doc: dict) -> None:
        self.places = {{k: float(v) for k, v in doc.get("places", {{}}).items()}}


class {cls}(TrackingVision):
    """A vision stage: the toolkit with the labeller above (options: demonet.vision.TrackingVision's)."""

    def __init__(self, options: dict[str, Any]):
        super().__init__({cls}Labeller(), options, kind="{name}")
''',
    "motion": '''import numpy as np

from demonet import messages as m


class {cls}:
    """Motion kinds by direction alone (replace with your model); generation is a straight line."""

    def __init__(self, options: dict[str, Any]):
        self.options = options

    def identify(self, segment: m.MotionSegment, demo: str, index: int) -> m.MotionEvent:
        a, b = segment.trajectory[0], segment.trajectory[-1]
        kind = "right" if b.x > a.x else "left"
        return m.MotionEvent(demo=demo, index=index, object=segment.object, kind=kind, changes=segment.changes,
                             trajectory=segment.trajectory, duration=b.t - a.t)

    def generate(self, kind: str, start: Any, goal: Any, samples: int = 100) -> Any:
        s = np.linspace(0, 1, samples)[:, None]
        return np.asarray(start, float) + (np.asarray(goal, float) - np.asarray(start, float)) * s

    def save(self, model_dir: Path) -> None:
        pass

    def load(self, model_dir: Path) -> None:
        pass
''',
    "learner": '''from demonet import messages as m
from demonet.learner import PaperLearner


class {cls}:
    """The paper's learner, wrapped (override begin/observe to change how the net is built)."""

    def __init__(self, options: dict[str, Any]):
        self.inner = PaperLearner(options.get("model_dir"))

    def begin(self, boundary: m.DemoBoundary) -> bool:
        return self.inner.begin(boundary)

    def observe(self, event: m.MotionEvent) -> bool:
        return self.inner.observe(event)

    @property
    def net(self) -> Any:
        return self.inner.net
''',
    "planner": '''from collections import deque

from demonet import Budget, PetriNet
from demonet import messages as m
from demonet.planning import Clock, goal_test, make_reply, prepare, unreachable


class {cls}:
    """Breadth-first search for one shortest plan (replace with your search)."""

    def __init__(self, options: dict[str, Any]):
        self.options = options

    def plan(self, net: PetriNet, initial: dict[str, int], final: dict[str, int], budget: Budget,
             goal: str = "exact") -> m.PlanReply:
        """``goal``: "exact" (the final marking is the whole marking) or "at-least" (the places it names hold
        at least those tokens, the others are free: `demonet plan --goal at-least`)."""
        cn, start, want = prepare(net, initial, final, goal)
        is_goal = goal_test(want, goal)
        clock = Clock(budget, "{name}")
        parent = {{start: None}}
        queue = deque([start])
        reached = None
        while queue:
            vec = queue.popleft()
            if is_goal(vec):
                reached = vec
                break
            for k in cn.enabled(vec):
                nxt = cn.fire(vec, k)
                if nxt not in parent:
                    clock.tick()
                    parent[nxt] = (vec, k)
                    queue.append(nxt)
        if reached is None:
            raise unreachable("{name}", clock.states, goal)
        plan, cur = [], reached
        while parent[cur] is not None:
            cur, k = parent[cur]
            plan.append(cn.transition_ids[k])
        return make_reply("{name}", net, initial, final, [plan[::-1]], False, clock)
''',
    "robot": '''from demonet import PlanStep, StepResult


class {cls}:
    """A robot that logs each step and reports it not done (replace with your arm's driver).
    A robot must never report a step done that it did not carry out."""

    def __init__(self, options: dict[str, Any]):
        self.log: list[str] = []

    def execute_step(self, step: PlanStep) -> StepResult:
        self.log.append(step.transition)
        return StepResult(False, f"{name}: no arm connected; {{step.transition}} not carried out")

    def observe(self) -> dict[str, int] | None:
        """The marking it sees now; None: it cannot look (a camera over the table would say)."""
        return None
''',
}

TESTS = {
    "source": '''    src = create({{}})
    frames = list(src.frames())
    assert frames[-1].eos and len(frames) == 31
''',
    "vision": '''    from demonet_kit.conditions import conditions_for
    from demonet_kit.drawn import film
    from demonet.pipeline import learn
    from demonet_kit.scenario import load_scenario

    # a demonstration drawn by demonet's OpenCV renderer, learned with this vision: the paper's 2-block net
    video = tmp_path / "video"
    film(load_scenario("2block-exact"), video, conditions_for([]), 320, 240)
    res = learn([video / "2block-exact.mp4"], tmp_path / "model", vision="{name}", quiet=True)
    assert (len(res.net.places), len(res.net.transitions)) == (5, 2)
''',
    "motion": '''    from demonet import messages as m

    seg = m.MotionSegment(object="red", changes=[], trajectory=[m.TrajectoryPoint(t / 10, t * 0.1, 0.5)
                                                               for t in range(10)])
    assert create({{}}).identify(seg, "d", 0).kind == "right"
''',
    "learner": '''    lr = create({{}})
    for msg in paper.two_block_exact():
        lr.begin(msg) if msg.__class__.__name__ == "DemoBoundary" else lr.observe(msg)
    assert len(lr.net.places) == 5 and len(lr.net.transitions) == 2
''',
    "planner": '''    from demonet import Budget
    from demonet.learner import PaperLearner

    lr = PaperLearner()
    lr.learn(paper.two_block_exact())
    reply = create({{}}).plan(lr.net, paper.TWO_BLOCK["initial"], paper.TWO_BLOCK["final"], Budget())
    assert reply.plan == ["t1", "t2"]
    # a partial goal (--goal at-least): red in the centre, blue left free where it stands
    partial = create({{}}).plan(lr.net, paper.TWO_BLOCK["initial"], {{"p3": 1}}, Budget(), goal="at-least")
    assert partial.plan == ["t1"] and lr.net.run(paper.TWO_BLOCK["initial"], partial.plan) == {{"p2": 1, "p3": 1}}
''',
    "robot": '''    from demonet import PlanStep

    robot = create({{}})
    assert not robot.execute_step(PlanStep("t1", {{}}, {{}})).ok and robot.observe() is None
''',
}

PACKAGE = '''"""demonet-{name}: a {stage} plugin for demonet (written by `demonet new-plugin`)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

from demonet import Implementation, hookimpl
{caps_import}
{impl}

@hookimpl
def demonet_{stage}_implementations() -> list[Implementation]:
    return [Implementation("{name}", {cls}, "{stage} '{name}' (from the template)"{provides})]
'''

TEST = '''"""The plugin's own test: it is installed, found by name, and does its stage's work."""

from demonet.plugins import manager


def create(options):
    return manager().create("{stage}", "{name}", options)


def test_the_plugin_is_found_through_its_entry_point():
    assert "{name}" in manager().names("{stage}")


def test_it_does_its_stages_work(paper, tmp_path):
{body}'''

USAGE = {
    "planner": "demonet plan MODEL --initial-marking p1=1,p2=1 --final-marking p4=1,p5=1 --planner {name}",
    "vision": "demonet learn VIDEO --out MODEL --impl-vision {name}",
}

PROTO = {stage: proto.__name__ for stage, proto in PROTOCOLS.items()}  # the protocol each stage's object follows


def new_plugin(stage: str, name: str, where: Path) -> Path:
    if stage not in STAGES:
        raise ValueError(f"unknown stage {stage!r}; stages are {', '.join(STAGES)}")
    if not re.fullmatch(r"[a-z][a-z0-9_-]*", name):
        raise ValueError(f"plugin name {name!r}: use lower-case letters, digits, - and _, starting with a letter")
    module = "demonet_" + name.replace("-", "_")
    if keyword.iskeyword(module):
        raise ValueError(f"plugin name {name!r} makes an invalid module name")
    root = Path(where) / f"demonet-{name}"
    if root.exists():
        raise ValueError(f"{root} exists already; choose another name or --dir")
    cls = "".join(part.capitalize() for part in re.split(r"[-_]", name)) + stage.capitalize()
    fmt = {"name": name, "stage": stage, "module": module, "cls": cls, "proto": PROTO[stage]}
    (root / module).mkdir(parents=True)
    (root / "tests").mkdir()
    (root / "pyproject.toml").write_text(PYPROJECT.format(**fmt))
    usage = USAGE.get(stage, "demonet run {stage} --impl {name}").format(**fmt)
    (root / "README.md").write_text(README.format(usage=usage, **fmt))
    impl = IMPLS[stage].format(**fmt)
    # the template's planner plans partial goals too, and its vision (the toolkit's) prefetches: each says so
    cap = {"planner": "PartialGoals", "vision": "Prefetches"}.get(stage)
    caps = {"caps_import": f"from demonet.contract.interfaces import {cap}\n" if cap else "",
            "provides": f", provides=({cap},)" if cap else ""}
    (root / module / "__init__.py").write_text(PACKAGE.format(impl=impl, **caps, **fmt))
    (root / "tests" / f"test_{module}.py").write_text(TEST.format(body=TESTS[stage].format(**fmt), **fmt))
    return root
