"""The commands of ``demonet``, one module per group, each with ``register(subparsers)`` and
``COMMANDS`` (name -> function of the parsed arguments). :mod:`demonet.cli` imports them here,
explicitly: no command registers itself by being imported somewhere else."""

from __future__ import annotations

from . import launch, look, pipeline, record, scaffold, stages

GROUPS = (stages, pipeline, look, record, launch, scaffold)
