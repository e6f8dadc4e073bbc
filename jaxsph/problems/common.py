"""Config sections shared by problems (run control, SPH numerics, contact,
materials) and the translation of a resolved config into builder keywords."""

from __future__ import annotations

import jax.numpy as jnp

from ..config import ConfigError, Key
from ..kernels import KERNELS
from ..materials import LIBRARY, MATERIAL_KEYS, make_material

RUN_SCHEMA = {
    "run.dim": Key(1, doc="spatial dimension (2-D/3-D are extrusions with symmetry planes)", choices=(1, 2, 3), kind=int),
    "run.t_end": Key(10.0, "us", "time", "end time of the run (from t = 0 of the run)", positive=True),
    "run.output_dt": Key(0.01, "us", "time", "interval between recorded outputs", positive=True),
    "run.cfl": Key(0.3, "", "dimensionless", "Courant number for dt = cfl * min(spacing / c_L) at the reference state"
                   " (0.3 leaves ~3x headroom for the shocked sound speed and viscosity)", positive=True),
    "run.dt": Key(0.0, "us", "time", "fixed time step; 0 = from run.cfl", nonnegative=True),
    "run.dtype": Key("float64", doc="floating-point precision", choices=("float64", "float32"), kind=str),
    "run.chunk_steps": Key(2000, doc="steps per jitted chunk (output and checks between chunks)", kind=int, positive=True),
    "run.snapshots": Key(5, doc="number of full particle snapshots written to result.h5", kind=int, nonnegative=True),
}

SPH_SCHEMA = {
    "sph.spacing": Key(0.05, "mm", "length", "particle spacing", positive=True),
    "sph.h_factor": Key(1.3, "", "dimensionless", "smoothing length h = h_factor * spacing", positive=True),
    "sph.kernel": Key("cubic", doc="smoothing kernel", choices=KERNELS, kind=str),
    "sph.correction": Key(True, doc="corrected kernel gradients (exact for linear fields)", kind=bool),
    "sph.q1": Key(2.0, "", "dimensionless", "bulk viscosity, quadratic coefficient Q1 (DYNA FE default 1.5 rings in SPH; see README)", nonnegative=True),
    "sph.q2": Key(0.5, "", "dimensionless", "bulk viscosity, linear coefficient Q2 (DYNA FE default 0.06 rings in SPH; see README)", nonnegative=True),
    "sph.hourglass": Key(0.0, "", "dimensionless", "Ganzenmüller hourglass control alpha (0 = off)", nonnegative=True),
    "sph.lock_transverse": Key(False, doc="constrain motion to x (reproduces the thesis' constrained 2-D/3-D runs)", kind=bool),
}

CONTACT_SCHEMA = {
    "contact.enabled": Key(True, doc="contact between particles that share no intact bond", kind=bool),
    "contact.stiffness": Key(1.0, "", "dimensionless", "multiplier on the impedance-matched contact spring", positive=True),
    "contact.q1": Key(1.5, "", "dimensionless", "contact damping, quadratic (as bulk viscosity)", nonnegative=True),
    "contact.q2": Key(0.06, "", "dimensionless", "contact damping, linear (as bulk viscosity)", nonnegative=True),
    "contact.skin": Key(0.5, "", "dimensionless", "Verlet skin in units of the largest spacing", positive=True),
}


def material_schema(names):
    out = {}
    for name in names:
        lib = LIBRARY[name]
        for k, (unit, dim, doc) in MATERIAL_KEYS.items():
            kind = str if dim is None else float
            choices = {"eos": ("gruneisen", "linear"), "strength": ("elastic-plastic", "fluid")}.get(k)
            out[f"materials.{name}.{k}"] = Key(lib[k], unit, dim, doc, choices=choices, kind=kind)
    return out


def materials_from(res, names, dtype):
    """Build ``Material``s from resolved values (internal units)."""
    from .. import units as U

    mats = []
    for name in names:
        cfg = {}
        for k, (unit, dim, _) in MATERIAL_KEYS.items():
            v = res[f"materials.{name}.{k}"]
            # resolved values are internal; make_material expects documented units
            cfg[k] = v if dim is None else v / (U.parse_unit(unit)[0] if unit else 1.0)
        try:
            mats.append(make_material(name, cfg, dtype))
        except ValueError as e:
            raise ConfigError(str(e)) from None
    return tuple(mats)


def builder_kwargs(res):
    dtype = jnp.float64 if res["run.dtype"] == "float64" else jnp.float32
    return dict(
        dim=res["run.dim"], kernel=res["sph.kernel"], h_factor=res["sph.h_factor"], cfl=res["run.cfl"],
        q1=res["sph.q1"], q2=res["sph.q2"], hourglass=res["sph.hourglass"], contact=res["contact.enabled"],
        contact_stiffness=res["contact.stiffness"], contact_q1=res["contact.q1"], contact_q2=res["contact.q2"],
        contact_skin=res["contact.skin"], correction=res["sph.correction"],
        lock_transverse=res["sph.lock_transverse"], dtype=dtype, dt=res["run.dt"] or None,
        output_dt=res["run.output_dt"],
    )
