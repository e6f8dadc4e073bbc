"""The one place where config strings become model classes.

Every model choice of a simulation is a final class, picked here once when
the simulation is built; strings stop at this boundary (STYLE.md).  Each
table maps a config value to a constructor that takes the resolved config
(``res``: flat dict in internal units) and a cast to the run's dtype ``f``.

To add a model: write its class in one new file and add one entry here.
"""

from __future__ import annotations

import math

from . import damage as dmg
from .boundaries.contact import Contact
from .solvers.tlsph import Hourglass

__all__ = ["DAMAGE_LAWS", "TRACTIONS", "GATES", "AREAS", "BREAKS", "SOFTENINGS", "make_damage", "make_contact",
           "make_hourglass", "damage_from", "NONLOCAL_TRACTION"]

# damage.model
DAMAGE_LAWS = {
    "none": None,
    "linear": lambda r, f: dmg.Linear(steps_to_failure=f(r["damage.steps_to_failure"])),
    "cochran-banner": lambda r, f: dmg.CochranBanner(d_crit=f(r["damage.d_crit"]),
                                                     particle_volume=r["damage.volume"] == "particles"),
    "cochran-banner-volume": lambda r, f: dmg.CochranBannerVolume(d_crit=f(r["damage.d_crit"])),
    "cochran-banner-thesis": lambda r, f: dmg.CochranBannerThesis(d_crit=f(r["damage.d_crit"])),
    "cochran-banner-total": lambda r, f: dmg.CochranBannerTotal(d_crit=f(r["damage.d_crit"])),
    "mod-a": lambda r, f: dmg.ModA(d_crit=f(r["damage.d_crit"])),
    "mod-b": lambda r, f: dmg.ModB(d_crit=f(r["damage.d_crit"])),
    "cochran-banner-nonlocal": lambda r, f: dmg.CochranBannerNonlocal(d_crit=f(r["damage.d_crit"]),
                                                                      length=f(r["damage.length"])),
}
# damage.initiation
TRACTIONS = {"normal": lambda r, f: dmg.NormalTraction(), "thesis": lambda r, f: dmg.ThesisTraction(),
             "mean": lambda r, f: dmg.MeanStressTraction()}
# damage.nonlocal_traction: wraps the traction of damage.initiation (averaging rows set by prepare)
NONLOCAL_TRACTION = {False: lambda t, r, f: t,
                     True: lambda t, r, f: dmg.NonlocalTraction(inner=t, length=f(r["damage.length"]))}
# damage.growth
GATES = {"flag": lambda r, f: dmg.FlagGate(), "traction": lambda r, f: dmg.TractionGate()}
# damage.area
AREAS = {"normalised": lambda r, f: dmg.NormalisedArea(), "interaction": lambda r, f: dmg.InteractionArea(),
         "constant": lambda r, f: dmg.ConstantArea(value=f(r["damage.constant_area"]))}
# damage.break
BREAKS = {"none": lambda r, f: dmg.NoBreak(), "maximum": lambda r, f: dmg.MaximumDamage(),
          "bond-break-1": lambda r, f: dmg.BondBreak(variant=1), "bond-break-2": lambda r, f: dmg.BondBreak(variant=2),
          "bond-break-3": lambda r, f: dmg.BondBreak(variant=3),
          "angular": lambda r, f: dmg.Angular(theta=f(math.radians(r["damage.theta"])))}
# damage.softening
SOFTENINGS = {"connectivity": lambda r, f: dmg.Connectivity(), "stress": lambda r, f: dmg.StressSoftening(),
              "reference": lambda r, f: dmg.ReferenceSoftening()}
# damage.volume (an option of the cochran-banner law)
VOLUMES = ("bond", "particles")


def make_damage(res, f) -> dmg.AbstractDamage:
    """The fracture model of a resolved config (``damage.*`` keys)."""
    law = DAMAGE_LAWS[res["damage.model"]]
    if law is None:
        return dmg.NoDamage()
    return dmg.BondDamage(
        spall_strength=f(res["damage.spall_strength"]), law=law(res, f),
        traction=NONLOCAL_TRACTION[bool(res["damage.nonlocal_traction"])](
            TRACTIONS[res["damage.initiation"]](res, f), res, f),
        gate=GATES[res["damage.growth"]](res, f),
        area=AREAS[res["damage.area"]](res, f), breaking=BREAKS[res["damage.break"]](res, f),
        softening=SOFTENINGS[res["damage.softening"]](res, f),
        width=f(res["damage.width"]) if res["damage.smooth"] else None,
        # damage.overstress: 0 is the hard flag (no leaf, the default step unchanged)
        overstress=f(res["damage.overstress"]) if res["damage.overstress"] > 0 else None,
        # damage.isolate_below: 0 is off (no leaf, the default step unchanged)
        isolate_below=f(res["damage.isolate_below"]) if res["damage.isolate_below"] > 0 else None,
    )


def damage_from(model="cochran-banner", dtype=None, **keys) -> dmg.AbstractDamage:
    """Convenience for scripts and tests: ``damage_from("linear", area="interaction",
    spall_strength=0.012)`` with the config's key names (``damage.`` omitted)
    and values in **internal units** (Mbar, cm)."""
    import jax.numpy as jnp

    from .config import resolve
    from .problems.common import DAMAGE_SCHEMA

    dtype = dtype or jnp.float64
    if jnp.dtype(dtype) == jnp.float64:  # constants rounded to float32 here would stay rounded
        from .precision import require_float64
        require_float64("registry.damage_from(dtype=float64)")
    res = resolve({}, DAMAGE_SCHEMA)  # the config's defaults, in internal units
    res["damage.model"] = model
    for k, v in keys.items():
        key = "damage." + k
        if key not in res:
            raise KeyError(f"unknown damage key {k!r}; known: {', '.join(x[7:] for x in res)}")
        res[key] = v
    return make_damage(res, lambda a: jnp.asarray(a, dtype))


def make_contact(res, f):
    """Penalty constants of particle contact and walls from ``contact.*``
    (``contact.enabled`` switches the particle contact search, not walls)."""
    return Contact(stiffness=f(res["contact.stiffness"]), q1=f(res["contact.q1"]), q2=f(res["contact.q2"]),
                   rest_at_damage=res["contact.rest_length"] == "at-damage")


def make_hourglass(res, f):
    """Hourglass control from ``sph.hourglass`` (``None`` when 0)."""
    return Hourglass(alpha=f(res["sph.hourglass"])) if res["sph.hourglass"] > 0 else None
