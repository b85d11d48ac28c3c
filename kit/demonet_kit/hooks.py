"""The kit as a demonet plugin (entry point ``kit`` in the group ``demonet``): its commands, and the
correction its simulated demonstrator films for ``imitate --corrections auto``."""

from __future__ import annotations

from pathlib import Path

from demonet import hookimpl
from demonet.contract.interfaces import Command


@hookimpl
def demonet_commands() -> list[Command]:
    from . import commands as c

    return [Command("demonstrate", "film a scenario in the simulator", c.demonstrate_arguments, c.demonstrate),
            Command("demo", "the paper's section V end to end, beside the paper's results", c.demo_arguments, c.demo)]


@hookimpl
def demonet_film_correction(situation_dir: str, out: str) -> dict:
    from .commands import film_correction

    return film_correction(Path(situation_dir), Path(out))
