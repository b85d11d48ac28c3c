"""What a stage declaration says: one :class:`StageSpec` per stage, in ``demonet.contract.interfaces.STAGE_SPECS``.

A stage is declared once: its name, the protocol its objects follow, the hook its implementations come from
(``demonet_<stage>_implementations`` in :mod:`demonet.contract.hookspecs`), the runner that binds it to the bus
(named, ``module:Class``, since the runner is the runtime's and the contract does not import it), the keys
of :data:`demonet.contract.keyspace.KEYSPACE` the runner is wired to (subscribed to, answered, published on,
asked) and the cell's lease it holds, and its methods the core checks: what each must return and whether it may
take long. Derived from it:
``interfaces.STAGES`` and ``PROTOCOLS``, ``guard.RETURNS`` and ``PATIENT``, ``stage.RUNNERS``; a test checks
that every declared hook is a hook specification.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Method:
    """A method of a stage's protocol the core checks on every call (:mod:`demonet.runtime.guard`): ``returns``, the
    type (or tuple of types) its result must be (None: anything); ``patient``: it may take long (planning, a
    robot's step, a source's frames), so a slow call is not warned about."""

    name: str
    returns: Any = None
    patient: bool = False


@dataclass(frozen=True)
class StageSpec:
    """One stage: see the module's docstring."""

    name: str
    protocol: type
    runner: str  # "module:Class", the stage's runner (demonet.runtime.runners)
    methods: tuple[Method, ...] = ()
    subscribes: tuple[str, ...] = ()  # the keys (their names in the key-space) the runner reads
    answers: tuple[str, ...] = ()  # the keys it answers queries on
    publishes: tuple[str, ...] = ()  # the keys it puts on
    asks: tuple[str, ...] = ()  # the keys it queries (catching up, the learner's net)
    lease: str = ""  # the cell's lease it holds ("": none): one of the stage per cell

    @property
    def hook(self) -> str:
        """The hook a plugin implements to offer implementations of this stage."""
        return f"demonet_{self.name}_implementations"

    def load_runner(self) -> type:
        """The runner class (imported when asked for)."""
        module, _, cls = self.runner.partition(":")
        return getattr(importlib.import_module(module), cls)


def returns(specs: tuple[StageSpec, ...]) -> dict[str, dict[str, Any]]:
    """stage -> method -> the type its result must have (None: anything)."""
    return {s.name: {mt.name: mt.returns for mt in s.methods} for s in specs}


def patient(specs: tuple[StageSpec, ...]) -> set[tuple[str, str]]:
    """(stage, method) of every method that may take long."""
    return {(s.name, mt.name) for s in specs for mt in s.methods if mt.patient}
