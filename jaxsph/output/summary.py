"""``summary.json``: one record of a run.

Keys, in this order: the problem and run size, wall and compile time, the
gauge peaks in output units (``gauges.<name>.peak_<unit>``, and
``<name>_peak_GPa`` for each stress gauge), the worst relative energy-balance
error, the contact-list reallocations, the error message of a failed check
(``null`` when none), the provenance (versions, git hash, device, command
line, dtype); then, with damage, the damage and fragment entries of
:func:`damage_summary`, then the problem's ``sim.summary_extra`` and the
caller's ``extra``.
"""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import jax
import numpy as np

from .._version import __version__
from .gauges import gauge_units
from ..damage.base import bond_values
from ..files import atomic_write


def has_damage(sim) -> bool:
    """Whether the simulation has a fracture model."""
    from ..damage.base import NoDamage

    return not isinstance(sim.params.damage, NoDamage)


def damage_model_name(sim) -> str:
    """The config name of the damage law (``sim.meta["damage_model"]``, set
    by ``api.build``), else the law's class name."""
    if "damage_model" in sim.meta:
        return sim.meta["damage_model"]
    return "none" if not has_damage(sim) else type(sim.params.damage.law).__name__

__all__ = ["provenance", "gauge_peaks", "damage_summary", "summary", "write_summary", "mass_unit", "split_fragments",
           "MAX_FRAGMENTS_LISTED", "PIECE_MIN_PARTICLES"]

# fragment masses listed one by one in summary.json (all of them are in result.h5)
MAX_FRAGMENTS_LISTED = 200
# a fragment of at least this many particles is a piece; smaller ones (1-3
# particles: single particles shed from a crack face) are debris
PIECE_MIN_PARTICLES = 4


def mass_unit(dim: int) -> str:
    """The unit of a mass in a ``dim``-D run: per unit area in 1-D (a slab of
    1 cm²), per unit length in 2-D (plane strain, 1 cm deep), g in 3-D."""
    return {1: "g/cm^2", 2: "g/cm", 3: "g"}[dim]


def split_fragments(count, min_particles: int = PIECE_MIN_PARTICLES):
    """``(pieces, debris)`` boolean masks over fragments of ``count [F]``
    particles: pieces have at least ``min_particles``."""
    count = np.asarray(count)
    return count >= min_particles, count < min_particles


def provenance(argv=None):
    """Versions, git hash (best effort), device and command line."""
    try:
        git = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                             cwd=os.path.dirname(__file__), timeout=5).stdout.strip() or None
    except Exception:  # noqa: BLE001 - provenance is best effort
        git = None
    dev = jax.devices()[0]
    return {
        "jaxsph_version": __version__, "git_hash": git, "jax_version": jax.__version__,
        "python": platform.python_version(), "device": f"{dev.platform}:{getattr(dev, 'device_kind', '')}",
        "command_line": " ".join(argv if argv is not None else sys.argv),
    }


def gauge_peaks(res):
    """``{gauge: {"peak_<unit>": max or None}}`` in output units."""
    peaks = {}
    for gg in res.sim.gauges:
        sc, unit = gauge_units(gg.field)
        vals = res.gauges[gg.name] * sc
        peaks[gg.name] = {f"peak_{unit}": float(vals.max()) if len(vals) else None}
    return peaks


def damage_summary(sim, fr):
    """Damage and fragment entries for a run with damage; ``fr`` is the
    :class:`~jaxsph.damage.fragments.Fragments` of the final state.  Masses
    are in ``mass_unit`` (:func:`mass_unit`); fragments are split into
    pieces (at least ``piece_min_particles`` particles) and debris."""
    from ..damage.fragments import first_break_plane

    st = sim.carry.state
    pieces, debris = split_fragments(fr.count)
    mass = np.asarray(fr.mass)
    out = {"damage_model": damage_model_name(sim), "n_fragments": int(fr.n),
           "piece_min_particles": PIECE_MIN_PARTICLES,
           "n_pieces": int(pieces.sum()), "n_debris": int(debris.sum()),
           "mass_unit": mass_unit(sim.static.dim),
           "piece_masses": [float(m) for m in mass[pieces][:MAX_FRAGMENTS_LISTED]],
           "debris_mass": float(mass[debris].sum()),
           "fragment_masses": [float(m) for m in mass[:MAX_FRAGMENTS_LISTED]],
           "fragment_masses_listed": int(min(fr.n, MAX_FRAGMENTS_LISTED)),
           "mean_fragment_mass": float(mass.mean()),
           "mean_piece_mass": float(mass[pieces].mean()) if pieces.any() else None,
           "n_broken_bonds": int(np.sum((bond_values(np.asarray(st.D), np.asarray(sim.geom.mask), "D") >= 1.0)
                                 & np.asarray(sim.geom.mask)) // 2)}
    body = sim.spall_body
    if body is not None:
        x, t = first_break_plane(sim, body)
        out["spall_plane_mm"] = None if x is None else round(10.0 * x, 4)
        out["spall_time_us"] = t
    return out


def summary(res, error=None, extra=None, argv=None) -> dict:
    """The ``summary.json`` record of the run ``res`` (a driver ``Result``)."""
    sim = res.sim
    peaks = gauge_peaks(res)
    bal = res.energy_balance
    out = {
        "problem": sim.meta.get("problem"),
        "impact_time_us": sim.meta.get("impact_time_us"),
        "steps": res.steps, "dt_us": sim.dt, "t_end_us": float(res.time[-1]) if len(res.time) else 0.0,
        "n_particles": sim.meta["n_particles"], "n_ghosts": sim.meta["n_ghosts"],
        "n_bonds": sim.meta["n_bonds"], "dim": sim.static.dim,
        "wall_s": round(res.wall_s, 3), "jit_s": round(res.jit_s, 3),
        "gauges": peaks,
        **{f"{k}_peak_GPa": v.get("peak_GPa") for k, v in peaks.items() if "peak_GPa" in v},
        "energy_balance_max_rel": float(np.max(np.abs(bal)) / res.initial_energy)
        if len(bal) and res.initial_energy else None,
        "contact_reallocations": res.n_rebuild_reallocs,
        "error": error,
        "provenance": {**provenance(argv), "dtype": sim.meta["dtype"]},
    }
    if extra:
        out.update(extra)
    return out


def write_summary(out_dir, res, error=None, extra=None, argv=None):
    """Write :func:`summary` to ``out_dir/summary.json``."""
    data = summary(res, error, extra, argv)
    with atomic_write(os.path.join(out_dir, "summary.json")) as f:
        json.dump(data, f, indent=2)
