"""Every call the core makes into a stage object, checked: who failed, and how.

:meth:`demonet.runtime.plugins.PluginManager.create` hands out the stage object wrapped in a
:class:`Guarded`. A call of one of the stage protocol's methods that raises, or returns
something of the wrong type, becomes a :class:`PluginError` that names the
implementation, its distribution and version ("vision 'x' (demonet-x 0.1) raised
ZeroDivisionError in process: ..."), so a broken plugin fails fast and is easy to find. What a
protocol says a method may raise passes unchanged: a planner's :class:`~demonet.PlanningError`
(no plan), a robot's :class:`~demonet.contract.interfaces.OutsideNet` (what it sees is no marking of its net), and a ``ValueError`` (bad input, such as a picture with no blocks), which is re-raised
as a :class:`PluginInputError` (a ``ValueError`` too) with the implementation named. A call slower
than ``SLOW`` seconds is named in a warning, once a method (planning and robot steps excepted: they may
take long), and a method's first call only beyond ``FIRST_SLOW`` (it may warm up: a model loaded, a
library imported).
Every other attribute reads and writes through to the object itself.
"""

from __future__ import annotations

import logging
import time
from typing import Any

from demonet.contract.stages import patient, returns
from demonet.contract.interfaces import STAGE_SPECS, Implementation, OutsideNet
from demonet.domain.petri import PlanningError

log = logging.getLogger("demonet.plugins")

SLOW = 1.0
FIRST_SLOW = 10.0

# stage -> method -> the type its result must have (None: anything); (stage, method) that may take long: from
# each stage's one declaration (demonet.contract.interfaces.STAGE_SPECS)
RETURNS: dict[str, dict[str, Any]] = returns(STAGE_SPECS)
PATIENT: set[tuple[str, str]] = patient(STAGE_SPECS)


class PluginError(RuntimeError):
    """A plugin misbehaved; the message names its implementation and distribution."""


class PluginInputError(ValueError):
    """A stage object refused its input (a ``ValueError``), with the implementation named."""


class Guarded:
    """A stage object, with its protocol's methods checked (see the module's docstring)."""

    __slots__ = ("_obj", "_impl", "_slow", "_warm")

    def __init__(self, obj: Any, impl: Implementation):
        object.__setattr__(self, "_obj", obj)
        object.__setattr__(self, "_impl", impl)
        object.__setattr__(self, "_slow", set())  # methods named slow
        object.__setattr__(self, "_warm", set())  # methods called before (the first call may warm up)

    @property
    def wrapped(self) -> Any:
        """The stage object itself."""
        return self._obj

    @property
    def provides(self) -> tuple[type, ...]:
        """The capabilities its implementation declares (:func:`demonet.contract.interfaces.capability`)."""
        return tuple(self._impl.provides)

    def _who(self) -> str:
        i = self._impl
        return f"{i.stage} {i.name!r} ({i.distribution} {i.version})"

    def __getattr__(self, name: str) -> Any:
        value = getattr(self._obj, name)
        checks = RETURNS.get(self._impl.stage, {})
        if name not in checks or not callable(value):
            return value
        want = checks[name]

        def call(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                out = value(*args, **kwargs)
            except (PlanningError, OutsideNet):  # no plan; a robot that sees no marking of its net
                raise
            except ValueError as exc:
                raise PluginInputError(f"{self._who()}: {exc}") from exc
            except Exception as exc:
                raise PluginError(f"{self._who()} raised {type(exc).__name__} in {name}: {exc}") from exc
            took = time.perf_counter() - t0
            limit = SLOW if name in self._warm else FIRST_SLOW
            self._warm.add(name)
            if took > limit and (self._impl.stage, name) not in PATIENT and name not in self._slow:
                self._slow.add(name)
                log.warning("%s took %.1f s in %s (a stage call should take well under a second)",
                            self._who(), took, name)
            if want is not None and not isinstance(out, want):
                wanted = " or ".join(t.__name__ for t in (want if isinstance(want, tuple) else (want,)))
                raise PluginError(f"{self._who()} returned {type(out).__name__} from {name}, not {wanted}")
            return out

        call.__name__ = name
        call.__doc__ = getattr(value, "__doc__", None)
        return call

    def __setattr__(self, name: str, value: Any) -> None:
        setattr(self._obj, name, value)

    def __repr__(self) -> str:
        return f"<{self._who()}: {self._obj!r}>"
