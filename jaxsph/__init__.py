"""jaxsph — differentiable Total-Lagrangian SPH for metals under shock.

Internal units: cm, g, µs (stress in Mbar).  See README.md and the docs site (docs/).

Precision is the caller's choice: importing jaxsph leaves JAX's
``jax_enable_x64`` flag alone; a float64 config (``run.dtype``, the default)
enables it where it runs (``api.build``/``simulate``, the CLI) — see
:mod:`jaxsph.precision`.

The public API, re-exported here (:mod:`jaxsph.api`): :func:`config_for`,
:func:`set_config`, :func:`resolve_config`, :func:`config_toml`,
:func:`load_config`, :func:`build`, :func:`simulate`, :func:`resume`; the
driver's :func:`run` and :class:`Result` (:mod:`jaxsph.time.driver`) and
:class:`Simulation` (:mod:`jaxsph.builder`).  They are imported on first
access (``import jaxsph`` alone stays cheap: it imports no JAX).  The size
estimate is :func:`jaxsph.api.estimate`: ``jaxsph.estimate`` is the module
:mod:`jaxsph.estimate`.
"""

from __future__ import annotations

import importlib

from ._version import __version__

TYPE_CHECKING = False  # (typing.TYPE_CHECKING without importing typing)
if TYPE_CHECKING:  # the lazy names below, for type checkers (and the layer test's import graph)
    from .api import build, config_for, config_toml, load_config, resolve_config, resume, set_config, simulate
    from .builder import Simulation
    from .time.driver import Result, run

__all__ = ["__version__", "config_for", "set_config", "resolve_config", "config_toml", "load_config", "build",
           "simulate", "resume", "run", "Result", "Simulation"]

# public name -> the module that defines it (imported on first access)
_LAZY = {"config_for": "api", "set_config": "api", "resolve_config": "api", "config_toml": "api",
         "load_config": "api", "build": "api", "simulate": "api", "resume": "api",
         "run": "time.driver", "Result": "time.driver", "Simulation": "builder"}


def __getattr__(name):
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module("." + _LAZY[name], __name__), name)
    globals()[name] = value  # later accesses are plain attribute lookups
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
