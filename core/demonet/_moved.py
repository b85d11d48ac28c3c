"""The import paths the core's modules had before the core was put in layers, kept working.

Plugins, tests, examples, scripts and users import ``demonet.messages``, ``demonet.bus``, ``demonet.vision``,
``demonet.testing``...; the modules now live in their layers (``demonet.contract.messages``,
``demonet.runtime.bus``, ``demonet.perception.vision``, ...). :data:`MOVED` maps each old path to its new one,
and a finder first on ``sys.meta_path`` (installed by ``demonet/__init__.py``) answers an old path, or any
module below one, with the module at the new path: the same module object, not a copy, so classes,
``isinstance``, ``monkeypatch`` and ``mock.patch("demonet.bus.X")`` behave as before. ``python -m OLD`` runs the
new module. The core itself imports only the new paths (tests/test_structure.py checks it). ``demonet.testing``
(the plugin authors' test kit) and ``demonet.vision`` (the vision toolkit) stay the names plugins use. The
simulation kit left the core for a distribution of its own (``kit/``: ``demonet_kit``); its old paths
(``demonet.kit.*``, ``demonet.arm``, ``demonet.scenario``, ...) import its modules there when it is installed.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import importlib.util
import sys

# old path -> new path (a package's old path covers every module below it)
MOVED: dict[str, str] = {
    "demonet.acl": "demonet.runtime.acl",
    "demonet.arm": "demonet_kit.arm",
    "demonet.builtin": "demonet.runtime.builtin",
    "demonet.bus": "demonet.runtime.bus",
    "demonet.commands": "demonet.cli.commands",
    "demonet.conditions": "demonet_kit.conditions",
    "demonet.demo": "demonet_kit.demo",
    "demonet.draw": "demonet.domain.draw",
    "demonet.drawn": "demonet_kit.drawn",
    "demonet.executor": "demonet.runtime.executor",
    "demonet.files": "demonet.domain.files",
    "demonet.guard": "demonet.runtime.guard",
    "demonet.hookspecs": "demonet.contract.hookspecs",
    "demonet.interfaces": "demonet.contract.interfaces",
    "demonet.journal": "demonet.runtime.journal",
    "demonet.kit": "demonet_kit",  # the simulation and evaluation kit, its own distribution (kit/, demonet-kit)
    "demonet.launch": "demonet.runtime.launch",
    "demonet.layouts": "demonet_kit.layouts",
    "demonet.learner": "demonet.domain.learner",
    "demonet.lifted": "demonet.domain.lifted",
    "demonet.messages": "demonet.contract.messages",
    "demonet.model": "demonet.domain.model",
    "demonet.modelio": "demonet.domain.modelio",
    "demonet.motionlog": "demonet.domain.motionlog",
    "demonet.netfamilies": "demonet_kit.netfamilies",
    "demonet.paper_cases": "demonet_kit.paper_cases",
    "demonet.pddl": "demonet.domain.pddl",
    "demonet.petri": "demonet.domain.petri",
    "demonet.pipeline": "demonet.usecases.learn",
    "demonet.planning": "demonet.domain.planning",
    "demonet.plugins": "demonet.runtime.plugins",
    "demonet.pnml": "demonet.domain.pnml",
    "demonet.record": "demonet.runtime.record",
    "demonet.recovery": "demonet_kit.recovery",
    "demonet.remote": "demonet.runtime.remote",
    "demonet.ros2": "demonet.tools.ros2",
    "demonet.scaffold": "demonet.tools.scaffold",
    "demonet.scenario": "demonet_kit.scenario",
    "demonet.sources": "demonet.perception.sources",
    "demonet.stage": "demonet.runtime.runners",
    "demonet.testing": "demonet.tools.testing",
    "demonet.view": "demonet.tools.view",
    "demonet.vision": "demonet.perception.vision",
    "demonet.visioncheck": "demonet_kit.visioncheck",
    "demonet.watch": "demonet.runtime.watch",
    "demonet.wire": "demonet.contract.wire",
    "demonet.wsrelay": "demonet.tools.wsrelay",
}


def new_name(name: str) -> str | None:
    """The module's path now, for an old path or a module below one; None for a path that did not move."""
    head, rest = name, ""
    while head:
        if head in MOVED:
            return MOVED[head] + rest
        head, dot, tail = head.rpartition(".")
        rest = f".{tail}{rest}" if dot else rest
        if not dot:
            return None
    return None


class _Alias(importlib.abc.Loader):
    def __init__(self, target: str):
        self.target = target

    def create_module(self, spec):  # the module at its new path is the module
        return importlib.import_module(self.target)

    def exec_module(self, module) -> None:
        pass

    def get_code(self, name: str):  # python -m OLD
        return compile(f"import runpy\nrunpy.run_module({self.target!r}, run_name='__main__', alter_sys=True)\n",
                       f"<{name}: {self.target}>", "exec")


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if not name.startswith("demonet."):
            return None
        new = new_name(name)
        if new is None:
            return None
        real = importlib.util.find_spec(new)
        if real is None:
            return None
        return importlib.machinery.ModuleSpec(name, _Alias(new), is_package=real.submodule_search_locations is not None)


def install() -> None:
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.insert(0, _Finder())
