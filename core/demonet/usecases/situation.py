"""``situation.json``: what a robot saw when an imitation stopped for a correction, typed.

:mod:`demonet.usecases.imitate` writes it when a block is in a state no demonstration showed (or in places
from which no plan reaches the goal); :mod:`demonet_kit.recovery` reads it to work out the correction a person is
asked to demonstrate, and ``imitate --resume`` goes on from it. One schema, written and read by this module.
"""

from __future__ import annotations

from pathlib import Path

import msgspec

FILE = "situation.json"


class SituationBlock(msgspec.Struct):
    """One block as the robot saw it: ``state`` (its location and relation, described; None: in none),
    ``place`` (the net's place of that state, None: no place), ``world_m`` (where the robot's camera puts
    it, metres), ``truth_m`` (where the world really has it: the simulator's truth, else ``world_m``),
    ``x_blocks`` (``truth_m``'s x in block widths), ``in_place`` (whether the robot takes it to be in that
    place by its own geometry; None: it did not say)."""

    colour: str
    state: str | None
    place: str | None
    world_m: list[float]
    truth_m: list[float]
    x_blocks: float
    in_place: bool | None = None


class SituationPlace(msgspec.Struct):
    """A place's meaning: its location label, relation and where the location is (block widths; None:
    the vision does not know)."""

    location: str
    relation: str
    x: float | None = None


class Situation(msgspec.Struct):
    """``problem``: why the imitation stopped; ``blocks``: what the robot saw; ``expected_marking``: the marking
    the plan needed there; ``places``: the meaning of those places and of the blocks' places; ``model``, ``final``:
    the model folder and the goal picture."""

    problem: str
    blocks: list[SituationBlock]
    expected_marking: dict[str, int]
    places: dict[str, SituationPlace]
    model: str = ""
    final: str = ""


def to_json(situation: Situation) -> dict:
    """The situation as JSON-able builtins (what result.json holds under ``situation``)."""
    return msgspec.to_builtins(situation)


def from_json(doc: object, where: str = "situation") -> Situation:
    """A situation from builtins (a dict read from JSON); a ValueError naming what is wrong."""
    try:
        return msgspec.convert(doc, Situation)
    except msgspec.ValidationError as exc:
        raise ValueError(f"{where}: not a situation ({exc})") from None


def write_situation(folder: str | Path, situation: Situation) -> Path:
    path = Path(folder) / FILE
    path.write_bytes(msgspec.json.format(msgspec.json.encode(situation), indent=1))
    return path


def read_situation(folder: str | Path) -> Situation:
    path = Path(folder) / FILE
    if not path.is_file():
        raise ValueError(f"{folder}: no {FILE} (imitate writes one when it stops for a correction)")
    try:
        return msgspec.json.decode(path.read_bytes(), type=Situation)
    except (msgspec.ValidationError, msgspec.DecodeError) as exc:
        raise ValueError(f"{path}: not a situation ({type(exc).__name__}: {exc})") from None
