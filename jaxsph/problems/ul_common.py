"""Config sections and run-directory output shared by the updated-Lagrangian
(explosive) problems ``detonation-1d`` and ``tnt-cube``.

A UL problem module has ``SCHEMA``, ``DESCRIPTION``, ``build(res) ->
ULSimulation`` and ``simulate(sim, res, out) -> (ULResult, summary dict)``;
:func:`jaxsph.api.simulate` calls the latter (the TL-SPH writer does not
apply).  Outputs: ``config.toml``, ``summary.json``, the problem's plot(s)
and ``history.csv`` (time, peak pressure and where it is, energies).
"""

from __future__ import annotations

import csv
import json
import os

import numpy as np

from ..config import Key
from ..materials.library import LIBRARY
from ..output.summary import provenance
from .common import material_schema, materials_from
from ..files import atomic_write

EXPLOSIVES = tuple(k for k in ("comp_b", "tnt") if k in LIBRARY)

UL_RUN_SCHEMA = {
    "run.t_end": Key(10.0, "us", "time", "end time of the run", positive=True),
    "run.output_dt": Key(0.1, "us", "time", "interval between recorded outputs", positive=True),
    "run.cfl": Key(0.3, "", "dimensionless", "Courant number: dt = cfl * min(spacing) / D", positive=True),
    "run.dtype": Key("float64", doc="floating-point precision", choices=("float64", "float32"), kind=str),
    "run.chunk_steps": Key(2000, doc="steps per jitted chunk", kind=int, positive=True),
}

UL_SPH_SCHEMA = {
    "sph.h_factor": Key(1.3, "", "dimensionless", "smoothing length h = h_factor * spacing (then ∝ (m/ρ)^(1/d))",
                        positive=True),
    "sph.kernel": Key("cubic", doc="smoothing kernel", choices=("cubic", "quadratic", "gaussian", "wendland"), kind=str),
    "sph.alpha": Key(1.0, "", "dimensionless", "Monaghan artificial viscosity α (linear)", nonnegative=True),
    "sph.beta": Key(2.0, "", "dimensionless", "Monaghan artificial viscosity β (quadratic)", nonnegative=True),
    "sph.variable_h": Key(True, doc="h ∝ (m/ρ)^(1/d) (products expand several-fold)", kind=bool),
}


def ul_material_schema():
    return material_schema(EXPLOSIVES)


def ul_materials(res, dtype):
    return materials_from(res, EXPLOSIVES, dtype)


def write_outputs(out, cfg_toml, res, summary, argv=None):
    """``config.toml``, ``summary.json`` (with provenance), ``history.csv``."""
    os.makedirs(out, exist_ok=True)
    if cfg_toml is not None:
        with atomic_write(os.path.join(out, "config.toml")) as f:
            f.write(cfg_toml)
    summary = dict(summary)
    summary["provenance"] = provenance(argv)
    with atomic_write(os.path.join(out, "summary.json")) as f:
        json.dump(summary, f, indent=1, default=float)
    with atomic_write(os.path.join(out, "history.csv"), newline="") as f:
        w = csv.writer(f)
        d = res.x_p_max.shape[1]
        w.writerow(["time_us", "p_max_GPa"] + [f"x_p_max_{a}_cm" for a in "xyz"[:d]]
                   + ["kinetic", "internal", "artificial_stress_work"])
        for k in range(len(res.time)):
            w.writerow([f"{res.time[k]:.6g}", f"{100 * res.p_max[k]:.6g}"]
                       + [f"{v:.6g}" for v in res.x_p_max[k]] + [f"{v:.8g}" for v in res.energy[k]])


def pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def front_speed(t, x_front, t_min):
    """Least-squares slope of the front position ``x_front [T]`` against
    ``t [T]`` over ``t ≥ t_min`` (cm/µs)."""
    sel = t >= t_min
    return float(np.polyfit(t[sel], x_front[sel], 1)[0])
