"""Scenario files (YAML): a starting layout, the moves and taps, and the variation.

```yaml
name: 2block-exact
blocks: {red: L, blue: R}            # or {red: {at: R, on: green}}
moves:
  - {move: red, to: C}
  - {move: blue, onto: red}          # onto: [blue, red] bridges two blocks
  - {tap: green}
variation: {seed: 0, jitter: 0.08, light: 0.1, camera: 0.002, colours: 0.03}
positions: {red: [0.1, 0.0, 0.025]}  # optional: block centres in metres, overriding the layout
view: wide                           # optional: a wider lens than the demonstrations' (a tower of six fits)
```

Locations are named points across the table, in block widths from its centre.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

import yaml

LOCATIONS = {"LL": -4.0, "L": -3.0, "LC": -1.6, "CL": -0.6, "C": 0.0, "CR": 0.6, "RC": 1.6, "R": 3.0, "RR": 4.0}
SCENARIO_DIR = Path(__file__).parent / "scenarios"
VIEWS = ("", "wide")  # the camera: the demonstrations' own, or a wider lens (scenes with tall towers)
FOVY = {"": 34.0, "wide": 50.0}  # degrees: each view's vertical field of view (both renderers follow it)


class ScenarioError(ValueError):
    """A scenario file that does not describe a valid demonstration."""


@dataclass
class Move:
    block: str
    to: str | None = None
    onto: list[str] = field(default_factory=list)
    tap: bool = False
    x: float | None = None  # ``to_x``: a table position in block widths instead of a named location


@dataclass
class Scenario:
    name: str
    layout: dict[str, tuple[str | None, list[str]]]  # block -> (location, blocks it rests on)
    moves: list[Move]
    seed: int = 0
    jitter: float = 0.0  # block widths, position noise of every placement
    light: float = 0.0  # relative variation of the key light
    camera: float = 0.0  # metres of camera position jitter
    colours: float = 0.0  # rgb jitter of block colours
    width: int = 320
    height: int = 240
    fps: int = 30
    path: Path | None = None
    positions: dict[str, tuple[float, float, float]] = field(default_factory=dict)  # metres; overrides layout
    view: str = ""  # "" the camera of the demonstrations; "wide": a wider lens that sees a tower of six

    @property
    def blocks(self) -> list[str]:
        return list(self.layout)


def reach(a: Any, b: Any, seconds: float, dt: float, lift: float = 0.0) -> Iterator[Any]:
    """A person's reach from ``a`` to ``b`` (3-D points), one point a frame after the start: minimum-jerk
    timing, raised by ``lift`` at its middle on a sine arc. Both renderers of demonstrations move the
    hand this way."""
    import numpy as np

    n = max(2, int(round(seconds / dt)))
    x = np.linspace(0.0, 1.0, n)
    s = 10 * x ** 3 - 15 * x ** 4 + 6 * x ** 5
    a, b = np.asarray(a, float), np.asarray(b, float)
    for i in range(1, n):
        p = a + (b - a) * s[i]
        p[2] += lift * np.sin(np.pi * s[i])
        yield p


def parse_size(size: str) -> tuple[int, int]:
    """'640x480' -> (640, 480), with a clear error."""
    try:
        w, h = (int(v) for v in str(size).lower().split("x"))
    except ValueError:
        raise ValueError(f"size {size!r} must be WIDTHxHEIGHT, e.g. 640x480") from None
    if not (16 <= w <= 4096 and 16 <= h <= 4096):
        raise ValueError(f"size {size!r}: width and height must be 16 to 4096 pixels")
    return w, h


def scenario_names() -> list[str]:
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml"))


def load_scenario(spec: str | Path) -> Scenario:
    """A scenario from a YAML file, or by the name of one that ships with the plugin."""
    path = Path(spec)
    if not path.exists():
        shipped = SCENARIO_DIR / f"{spec}.yaml"
        if not shipped.exists():
            raise ScenarioError(f"no scenario file {spec!r} (shipped scenarios: {', '.join(scenario_names())})")
        path = shipped
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ScenarioError(f"{path}: not valid YAML ({exc})") from None
    return parse_scenario(doc, path)


def _loc(where: Any, path: Path) -> str:
    if where not in LOCATIONS:
        raise ScenarioError(f"{path}: unknown location {where!r}; locations are {', '.join(LOCATIONS)}")
    return str(where)


def parse_scenario(doc: Any, path: Path = Path("<scenario>")) -> Scenario:
    if not isinstance(doc, dict) or "blocks" not in doc:
        raise ScenarioError(f"{path}: a scenario needs a mapping with 'blocks' (and 'moves')")
    layout: dict[str, tuple[str | None, list[str]]] = {}
    for block, where in (doc["blocks"] or {}).items():
        if isinstance(where, str):
            layout[block] = (_loc(where, path), [])
        elif isinstance(where, dict):
            on = where.get("on", where.get(True, []))  # YAML 1.1 reads a bare `on` key as True
            on = [on] if isinstance(on, str) else list(on)
            layout[block] = (_loc(where["at"], path) if "at" in where else None, on)
        else:
            raise ScenarioError(f"{path}: block {block!r} needs a location or {{at:, on:}}")
    for block, (loc, on) in layout.items():
        if loc is None and not on:
            raise ScenarioError(f"{path}: block {block!r} is neither at a location nor on a block")
        for b in on:
            if b not in layout:
                raise ScenarioError(f"{path}: block {block!r} rests on unknown block {b!r}")
    moves = []
    for i, mv in enumerate(doc.get("moves") or []):
        if not isinstance(mv, dict):
            raise ScenarioError(f"{path}: move {i + 1} is not a mapping")
        if "tap" in mv:
            block = mv["tap"]
            moves.append(Move(block=block, tap=True))
        elif "move" in mv:
            block = mv["move"]
            onto = mv.get("onto", [])
            onto = [onto] if isinstance(onto, str) else list(onto)
            to = _loc(mv["to"], path) if "to" in mv else None
            x = float(mv["to_x"]) if "to_x" in mv else None
            if not to and not onto and x is None:
                raise ScenarioError(f"{path}: move {i + 1} ({block}) needs 'to', 'to_x' or 'onto'")
            moves.append(Move(block=block, to=to, onto=onto, x=x))
        else:
            raise ScenarioError(f"{path}: move {i + 1} needs 'move' or 'tap'")
        for b in [block] + moves[-1].onto:
            if b not in layout:
                raise ScenarioError(f"{path}: move {i + 1} names unknown block {b!r}")
    positions = {}
    for block, pos in (doc.get("positions") or {}).items():
        if block not in layout or not isinstance(pos, (list, tuple)) or len(pos) != 3:
            raise ScenarioError(f"{path}: positions: {block!r} needs [x, y, z] in metres and an entry in blocks")
        positions[block] = tuple(float(v) for v in pos)
    view = str(doc.get("view") or "")
    if view not in VIEWS:
        raise ScenarioError(f"{path}: view {view!r}: one of {', '.join(repr(v) for v in VIEWS)}")
    var = doc.get("variation") or {}
    size = doc.get("size", [320, 240])
    return Scenario(name=str(doc.get("name") or path.stem), layout=layout, moves=moves,
                    seed=int(var.get("seed", 0)), jitter=float(var.get("jitter", 0.0)),
                    light=float(var.get("light", 0.0)), camera=float(var.get("camera", 0.0)),
                    colours=float(var.get("colours", 0.0)), width=int(size[0]), height=int(size[1]),
                    fps=int(doc.get("fps", 30)), path=path, positions=positions, view=view)
