"""Config sections shared by problems (run control, SPH numerics, contact,
materials) and the translation of a resolved config into builder keywords."""

from __future__ import annotations

import jax.numpy as jnp

from ..config import ConfigError, Key
from ..sph.kernels import KERNELS
from ..materials.library import EOS_CHOICES, LIBRARY, MATERIAL_KEYS, STRENGTH_CHOICES, make_material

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
    "contact.rest_length": Key("spacing", doc="contact distance of a pair that has (or had) a bond: the spacing, or "
                               "the bond's length when it first took damage (at-damage)",
                               choices=("spacing", "at-damage"), kind=str),
    "contact.skin": Key(0.5, "", "dimensionless", "Verlet skin in units of the largest spacing", positive=True),
}


from ..damage.bonds import AREAS, INITIATIONS, LAWS  # noqa: E402

from ..damage.bonds import BREAKS  # noqa: E402

DAMAGE_SCHEMA = {
    "damage.model": Key("cochran-banner", doc="bond damage growth law (--damage)", choices=LAWS, kind=str),
    "damage.spall_strength": Key(1.2, "GPa", "stress", "spall strength Σ: a bond is flagged when its traction exceeds it",
                                 positive=True),
    "damage.d_crit": Key(0.007, "cm", "length", "critical void-opening length D_crit (Cochran–Banner)", positive=True),
    "damage.steps_to_failure": Key(20.0, "", "dimensionless", "linear law: steps from flag to failure", positive=True),
    "damage.initiation": Key("normal", doc="bond traction: n·σ·n (normal) or |σn| sign(σn·n) (thesis)",
                             choices=INITIATIONS, kind=str),
    "damage.area": Key("normalised", doc="normalising area of D_CB = dV/A: dimension-consistent (normalised), "
                       "Swegle |A_ij| (interaction, thesis) or damage.constant_area", choices=AREAS, kind=str),
    "damage.constant_area": Key(1.0, "cm^2", "area", "area for damage.area = constant", positive=True),
    "damage.break": Key("none", doc="bond-break criterion", choices=BREAKS, kind=str),
    "damage.theta": Key(180.0, "", "dimensionless", "angular criterion: full cone angle θ_D (degrees)", positive=True),
    "damage.volume": Key("bond", doc="cochran-banner law: void volume rate from the bond's opening (bond) or the "
                         "particles' tr d (particles, the thesis' dV)", choices=("bond", "particles"), kind=str),
    "damage.growth": Key("flag", doc="damage grows on a flagged bond (flag: the flag is history, thesis) or only while "
                         "its traction exceeds Σ now (traction: release from a nearby crack arrests it)",
                         choices=("flag", "traction"), kind=str),
    "damage.softening": Key("connectivity", doc="what damage does to a bond's force: connectivity (weight 1 - D in "
                            "every sum; a uniformly damaged particle still carries its full stress) or stress (the "
                            "force once more times 1 - D: nominal stress (1 - D) σ, continuum-damage softening) or reference (the "
                            "reference correction: damage scales F - I, Ḟ and the force, no renormalisation)",
                            choices=("connectivity", "stress", "reference"), kind=str),
    "damage.smooth": Key(False, doc="differentiable mode: smooth flag, power and contact switch-on (calibration)",
                         kind=bool),
    "damage.width": Key(0.02, "", "dimensionless", "relative width of the differentiable mode: flag over ±width·Σ, "
                        "power offset 1e-3·width, contact switch-on over width·ℓ", positive=True),
    "damage.scatter": Key(0.0, "", "dimensionless", "relative scatter of a seeded per-bond multiplier of Σ (flaws)",
                          nonnegative=True),
    "damage.seed": Key(0, doc="seed of the per-bond Σ scatter", kind=int),
    "damage.region": Key("target", doc="bodies whose bonds may be damaged (comma list or 'all')", kind=str),
}


def damage_kwargs(res, dtype):
    import math

    import jax.numpy as jnp

    from ..state import DamageParams

    f = lambda a: jnp.asarray(a, dtype)  # noqa: E731
    if res["damage.break"].startswith("bond-break") and res["run.dim"] != 1:
        raise ConfigError(f"damage.break = {res['damage.break']!r} is defined on a 1-D chain of neighbours only "
                          f"(thesis §8.4.1.2); run.dim = {res['run.dim']}: use 'angular' or 'maximum'")
    params = DamageParams(
        spall_strength=f(res["damage.spall_strength"]), d_crit=f(res["damage.d_crit"]),
        steps_to_failure=f(res["damage.steps_to_failure"]), width=f(res["damage.width"]),
        area=f(res["damage.constant_area"]), theta=f(math.radians(res["damage.theta"] / 1.0)),
    )
    return dict(damage=res["damage.model"], damage_params=params, damage_initiation=res["damage.initiation"],
                damage_area=res["damage.area"], damage_break=res["damage.break"],
                damage_volume=res["damage.volume"], damage_gate=res["damage.growth"], damage_softening=res["damage.softening"], damage_smooth=res["damage.smooth"],
                damage_scatter=res["damage.scatter"], damage_seed=res["damage.seed"])


def material_schema(names):
    out = {}
    for name in names:
        lib = LIBRARY[name]
        for k, (unit, dim, doc) in MATERIAL_KEYS.items():
            kind = str if dim is None else float
            choices = {"eos": EOS_CHOICES, "strength": STRENGTH_CHOICES}.get(k)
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
    extra = damage_kwargs(res, dtype) if "damage.model" in res else {}
    return dict(**extra,
        dim=res["run.dim"], kernel=res["sph.kernel"], h_factor=res["sph.h_factor"], cfl=res["run.cfl"],
        q1=res["sph.q1"], q2=res["sph.q2"], hourglass=res["sph.hourglass"], contact=res["contact.enabled"],
        contact_stiffness=res["contact.stiffness"], contact_q1=res["contact.q1"], contact_q2=res["contact.q2"],
        contact_skin=res["contact.skin"], contact_rest=res["contact.rest_length"], correction=res["sph.correction"],
        lock_transverse=res["sph.lock_transverse"], dtype=dtype, dt=res["run.dt"] or None,
        output_dt=res["run.output_dt"],
    )
