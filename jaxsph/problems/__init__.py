"""Problem registry: name -> module with ``SCHEMA``, ``DESCRIPTION``, ``KIND``, ``build``.

``KIND`` chooses the run path: ``"tl"`` (total Lagrangian: ``build`` gives a
:class:`~jaxsph.builder.Simulation` that :func:`jaxsph.api.simulate` runs
and writes) or ``"ul"`` (updated-Lagrangian and coupled problems: the
module's own ``simulate(sim, res, out, cfg_toml, argv)`` runs it and writes
its run directory; no checkpoint)."""

from __future__ import annotations

from . import detonation_1d, mock_holt, panov, ring, taylor, tnt_cube

PROBLEMS = {"panov": panov, "ring": ring, "taylor": taylor, "detonation-1d": detonation_1d, "tnt-cube": tnt_cube,
            "mock-holt": mock_holt}

KINDS = ("tl", "ul")

__all__ = ["KINDS", "PROBLEMS", "get"]


def get(name: str):
    try:
        return PROBLEMS[name]
    except KeyError:
        raise ValueError(f"unknown problem {name!r}; known: {', '.join(PROBLEMS)}") from None
