"""Finding plugins (entry point group ``demonet``) and choosing a stage implementation by name.

A plugin that fails to import, implements a hook that does not exist, or returns
the wrong type is reported with its distribution and skipped: the rest of the
system still loads (see :attr:`PluginManager.problems`).
"""

from __future__ import annotations

import dataclasses
import importlib.metadata as md
import logging
from typing import Any, Iterable

import pluggy

from demonet.contract import hookspecs
from .guard import Guarded, PluginError
from demonet.contract.interfaces import CAPABILITIES, PROTOCOLS, SPECS, STAGES, Command, Implementation

log = logging.getLogger("demonet.plugins")

GROUP = "demonet"
hookimpl = pluggy.HookimplMarker("demonet")


class UnknownImplementation(LookupError):
    """``--impl NAME`` names nothing installed for that stage."""


@dataclasses.dataclass
class PluginInfo:
    name: str
    distribution: str
    version: str
    module: Any


class PluginManager:
    """Loads every ``demonet`` entry point and answers "which implementations are there?"."""

    def __init__(self, load_entrypoints: bool = True, extra: Iterable[tuple[str, Any]] = ()):
        self.pm = pluggy.PluginManager("demonet")
        self.pm.add_hookspecs(hookspecs)
        self.plugins: dict[str, PluginInfo] = {}
        self.problems: list[str] = []
        self._table: dict[str, dict[str, Implementation]] | None = None
        if load_entrypoints:
            self._load_entrypoints()
        for name, module in extra:
            self.register(module, name=name, distribution="(in process)", version="")

    def _load_entrypoints(self) -> None:
        seen: set[str] = set()
        for ep in sorted(md.entry_points(group=GROUP), key=lambda e: e.name):
            dist = ep.dist.name if ep.dist else "?"
            version = ep.dist.version if ep.dist else "?"
            if ep.name in seen:
                continue
            seen.add(ep.name)
            try:
                module = ep.load()
            except Exception as exc:  # a broken plugin must not take the others down
                self._problem(f"plugin {ep.name!r} from distribution {dist} {version} failed to import: "
                              f"{type(exc).__name__}: {exc}")
                continue
            self.register(module, name=ep.name, distribution=dist, version=version)

    def register(self, module: Any, *, name: str, distribution: str, version: str) -> bool:
        try:
            self.pm.register(module, name=name)
        except ValueError as exc:
            self._problem(f"plugin {name!r} from distribution {distribution}: {exc}")
            return False
        try:
            self.pm.check_pending()
        except pluggy.PluginValidationError as exc:
            self.pm.unregister(module)
            self._problem(f"plugin {name!r} from distribution {distribution} {version} implements an "
                          f"unknown hook: {exc}")
            return False
        self.plugins[name] = PluginInfo(name, distribution, version, module)
        self._table = None
        return True

    def _problem(self, text: str) -> None:
        log.warning("%s", text)
        self.problems.append(text)

    def notify(self, hook: str, who: str, **kwargs: Any) -> None:
        """Call a watcher hook (:func:`notify`) of this manager's plugins; ``who``: the caller, for the log."""
        notify(self.pm.hook, hook, who, **kwargs)

    # ---------------------------------------------------------- implementations
    def table(self) -> dict[str, dict[str, Implementation]]:
        """stage -> name -> Implementation, over every loaded plugin."""
        if self._table is not None:
            return self._table
        table: dict[str, dict[str, Implementation]] = {s: {} for s in STAGES}
        for stage in STAGES:
            # demonet_<stage>_implementations, as the stage's declaration names it
            hook = SPECS[stage].hook
            for impl, dist, version, result in self._lists(hook, Implementation, "demonet.Implementation"):
                for r in result:
                    if r.name in table[stage]:
                        other = table[stage][r.name]
                        self._problem(f"{stage} implementation {r.name!r} of {dist} clashes with the one of "
                                      f"{other.distribution}; keeping the first")
                        continue
                    table[stage][r.name] = dataclasses.replace(
                        r, stage=stage, plugin=impl.plugin_name, distribution=dist, version=version
                    )
        self._table = table
        return table

    def _lists(self, hook: str, kind: type, named: str) -> Iterable[tuple[Any, str, str, list]]:
        """Each plugin's answer to a hook that returns a list of ``kind``, as (hook implementation, its
        distribution, version, the list); a plugin that raises or answers something else is a problem, skipped."""
        for impl in getattr(self.pm.hook, hook).get_hookimpls():
            info = self.plugins.get(impl.plugin_name)
            dist = info.distribution if info else "?"
            version = info.version if info else "?"
            try:
                result = impl.function()
            except Exception as exc:
                self._problem(f"plugin {impl.plugin_name!r} ({dist}) raised in {hook}: {type(exc).__name__}: {exc}")
                continue
            if not isinstance(result, (list, tuple)) or not all(isinstance(r, kind) for r in result):
                self._problem(f"plugin {impl.plugin_name!r} ({dist}) returned {type(result).__name__} from "
                              f"{hook}; expected a list of {named}")
                continue
            yield impl, dist, version, list(result)

    def commands(self, taken: Iterable[str] = ()) -> list[Command]:
        """The subcommands plugins add (hook ``demonet_commands``), in plugin order; one whose name is
        ``taken`` (a core command) or already added is refused with a problem, as is a plugin that raises or
        returns something else than Commands."""
        seen, out = set(taken), []
        for _, dist, _, result in self._lists("demonet_commands", Command, "demonet.contract.interfaces.Command"):
            for c in result:
                if c.name in seen:
                    self._problem(f"command {c.name!r} of {dist} clashes with one demonet already has; "
                                  f"keeping the first")
                    continue
                seen.add(c.name)
                out.append(c)
        return sorted(out, key=lambda c: c.name)

    def names(self, stage: str) -> list[str]:
        return sorted(self.table()[stage])

    def get(self, stage: str, name: str) -> Implementation:
        if stage not in STAGES:
            raise UnknownImplementation(f"unknown stage {stage!r}; stages are {', '.join(STAGES)}")
        impls = self.table()[stage]
        if name not in impls:
            have = ", ".join(sorted(impls)) or "none"
            raise UnknownImplementation(f"no {stage} implementation named {name!r}; installed {stage}s: {have}")
        return impls[name]

    def create(self, stage: str, name: str, options: dict[str, Any] | None = None) -> Any:
        """Build the stage object of implementation ``name``, check it against the stage protocol, and hand it
        out guarded (:mod:`demonet.runtime.guard`). The factory's options get ``stages``: this manager, for a stage
        that builds others (``options["stages"].create("vision", ...)``) without looking one up."""
        impl = self.get(stage, name)
        opts = dict(options or {})
        opts.setdefault("stages", self)  # injected: a stage that needs others (a robot's vision) builds them with it
        try:
            obj = impl.factory(opts)
        except (ValueError, FileNotFoundError, LookupError):
            raise
        except Exception as exc:
            raise PluginError(f"{stage} implementation {name!r} of {impl.distribution} {impl.version} failed to start: "
                              f"{type(exc).__name__}: {exc}") from exc
        proto = PROTOCOLS[stage]
        if stage == "robot" and not hasattr(obj, "observe"):  # a robot written before observe() was in the
            obj = _Blind(obj)  # protocol is one that cannot look, as it always was
        if not isinstance(obj, proto):
            missing = [a for a in _protocol_members(proto) if not hasattr(obj, a)]
            raise PluginError(f"{stage} implementation {name!r} of {impl.distribution} {impl.version} returned "
                              f"{type(obj).__name__}, which is not a {proto.__name__} (missing: {', '.join(missing)})")
        for cap in impl.provides:  # declared capabilities: each a protocol the object must follow
            if cap not in CAPABILITIES.values():
                raise PluginError(f"{stage} implementation {name!r} of {impl.distribution} {impl.version} declares "
                                  f"{getattr(cap, '__name__', cap)!r}, which is no capability (capabilities: "
                                  f"{', '.join(CAPABILITIES)})")
            if not isinstance(obj, cap):
                missing = [a for a in _protocol_members(cap) if not hasattr(obj, a)]
                raise PluginError(f"{stage} implementation {name!r} of {impl.distribution} {impl.version} declares "
                                  f"{cap.__name__} but its {type(obj).__name__} lacks {', '.join(missing)}")
        return Guarded(obj, impl)

    def with_capability(self, stage: str, cap: type) -> list[str]:
        """The implementations of ``stage`` that declare capability ``cap`` (the default first)."""
        return sorted((n for n, i in self.table()[stage].items() if cap in i.provides),
                      key=lambda n: (n != DEFAULTS.get(stage), n))

    def simulator_name(self) -> str:
        """The robot a command uses when none is asked for: the first simulated world (the default robot if
        it is one), else the default robot."""
        from demonet.contract.interfaces import World

        names = self.with_capability("robot", World)
        return names[0] if names else self.default("robot")

    def simulator(self, options: dict[str, Any] | None = None) -> Any:
        """A robot that is a simulated world (it declares :class:`demonet.contract.interfaces.World`: it films
        demonstrations, sets scenes up, makes faults happen, tells the truth): the default robot if it is
        one, else the first installed one."""
        from demonet.contract.interfaces import World

        names = self.with_capability("robot", World)
        if not names:
            raise UnknownImplementation("no installed robot is a simulated world (a robot implementation that "
                                        "declares provides=(demonet.interfaces.World, ...)); installed robots: "
                                        f"{', '.join(self.names('robot')) or 'none'}")
        return self.create("robot", names[0], options)

    def for_model(self, stage: str, model_dir: Any, name: str | None = None) -> str:
        """The implementation to read a model's ``stage`` part with: ``name`` if given, else the one that
        made it (the model's stages.json), else the default."""
        from demonet.domain.modelio import learned_with

        return name or learned_with(model_dir, stage) or self.default(stage)

    def replanner(self) -> str:
        """The planner a robot re-plans with when none is asked for."""
        want = DEFAULTS["replanner"]
        return want if want in self.names("planner") else self.default("planner")

    def scene_planner(self) -> str:
        """The planner for a net grounded for a scene when none is asked for: the whole reachability tree
        of six blocks is out of reach of the paper's method."""
        want = DEFAULTS["scene-planner"]
        return want if want in self.names("planner") else self.default("planner")

    def default(self, stage: str) -> str:
        names = self.names(stage)
        if not names:
            raise UnknownImplementation(f"no {stage} implementation is installed")
        return DEFAULTS.get(stage) if DEFAULTS.get(stage) in names else names[0]


# The one place that names plugins: which implementation a stage gets when none is asked for (each
# falls back to the first installed one when its default is not installed), and the planner a robot
# re-plans with (a search that does not enumerate every plan).
DEFAULTS = {
    "source": "video",
    "vision": "som",
    "motion": "dmp-ap",
    "learner": "paper",
    "planner": "dfs-tree",
    "robot": "dmcontrol",
    "replanner": "astar",
    "scene-planner": "astar",  # for a net grounded for a scene (a lifted model): many blocks, many moves
}
COMPARED_PLANNERS = ("dfs-tree", "bfs", "astar")  # what `demonet demo` compares, as the paper's section V does


def notify(hooks: Any, hook: str, who: str, **kwargs: Any) -> None:
    """Call a watcher hook's every implementation, one by one: one that raises is logged with its plugin's
    name and the caller goes on (a watcher must not stop the net being published or a plan being carried
    out); one slower than a second is named in a warning. ``hooks``: a pluggy hook relay (or None)."""
    import time

    if hooks is None:
        return
    for impl in getattr(hooks, hook).get_hookimpls():
        t0 = time.perf_counter()
        try:
            impl.function(**{k: v for k, v in kwargs.items() if k in impl.argnames})
        except Exception as exc:
            log.error("%s: plugin %r raised %s in %s: %s", who, impl.plugin_name, type(exc).__name__, hook, exc)
            continue
        took = time.perf_counter() - t0
        if took > 1.0:
            log.warning("%s: plugin %r took %.1f s in %s (a hook should take well under a second)",
                        who, impl.plugin_name, took, hook)


class _Blind:
    """A robot object without ``observe`` (written before it was in the protocol): it cannot look."""

    def __init__(self, obj: Any):
        object.__setattr__(self, "_obj", obj)

    def observe(self) -> None:
        return None

    def __getattr__(self, name: str) -> Any:
        return getattr(self._obj, name)

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self._obj, name, value)


def _protocol_members(proto: type) -> list[str]:
    return sorted(getattr(proto, "__protocol_attrs__", None) or
                  [a for a in vars(proto) if not a.startswith("_")])


_manager: PluginManager | None = None


def manager() -> PluginManager:
    """The process-wide plugin manager (entry points loaded once)."""
    global _manager
    if _manager is None:
        _manager = PluginManager()
    return _manager
