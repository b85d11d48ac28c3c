"""The core's use cases: robot-agnostic flows over the stages and the plugins' protocols.

:mod:`.learn` learns (or adds to) a model folder from videos, the stages as threads of one process over zenoh
(``demonet learn``; ``demonet.pipeline`` is its old name);
:mod:`.pictures` decides, once, how two pictures become a planning task (a lifted model grounded for the
scene, or the markings of the model's own net; which planner); :mod:`.imitate` plans from pictures and has
any robot carry the plan out through the core's executor; :mod:`.situation` is the typed ``situation.json``
an imitation stops with when no demonstration shows a way on.
"""
