"""Named materials (thesis tables), the model tables, and their construction
from config values.

Values are in the config's documented units (SI-friendly: g/cc, m/s, GPa);
:func:`make_material` converts them to internal units (cm, g, µs, Mbar).
``EOS_MODELS`` and ``STRENGTH_MODELS`` map a config name to a model class;
each class declares its own config keys (``PARAMS``), so the material keys
are the union of what the registered models need.

The named materials are the database files ``materials/data/*.toml``
(:mod:`jaxsph.materials.database`), each value with its source.
"""

from __future__ import annotations

import jax.numpy as jnp

from .. import units as U
from .eos import JWL, IdealGas, LinearPolynomial, MieGruneisen
from . import database
from .material import Material
from .strength import (ElasticPlastic, Fluid, JohnsonCook, MechanicalThreshold, PrestonTonksWallace,
                       SteinbergGuinan)
from .thermal import Thermal

__all__ = ["LIBRARY", "MATERIAL_KEYS", "EOS_MODELS", "STRENGTH_MODELS", "THERMAL_KEYS", "make_material", "material_keys",
           "model_keys"]

# config name -> model class (add a model here)
EOS_MODELS = {"gruneisen": MieGruneisen, "linear": LinearPolynomial, "jwl": JWL, "ideal-gas": IdealGas}
STRENGTH_MODELS = {"elastic-plastic": ElasticPlastic, "fluid": Fluid, "johnson-cook": JohnsonCook,
                   "steinberg-guinan": SteinbergGuinan, "mts": MechanicalThreshold, "ptw": PrestonTonksWallace}


THERMAL_KEYS = {
    "T0": ("K", "temperature", "initial (room) temperature"),
    "cp": ("J/(kg*K)", "specific_heat", "specific heat c_p; > 0 makes temperature particle state "
           "(plastic work, shock heating; materials/thermal.py)"),
    "taylor_quinney": ("", "dimensionless", "Taylor–Quinney fraction χ of the plastic work that heats"),
}


def material_keys():
    """``{key: (unit, dimension, doc)}`` of a material table: the model
    choices, the density, and every registered model's ``PARAMS``."""
    keys = {
        "eos": ("", None, "equation of state: " + ", ".join(f'"{k}"' for k in EOS_MODELS)),
        "strength": ("", None, "strength model: " + ", ".join(f'"{k}"' for k in STRENGTH_MODELS)),
        "rho0": ("g/cm^3", "density", "reference density"),
    }
    for params in (*(c.PARAMS for c in (*STRENGTH_MODELS.values(), *EOS_MODELS.values())), THERMAL_KEYS):
        for k, spec in params.items():
            if k in keys and keys[k][:2] != spec[:2]:
                raise ValueError(f"material key {k!r} is declared with two units ({keys[k][0]!r}, {spec[0]!r})")
            keys.setdefault(k, spec)
    return keys


MATERIAL_KEYS = material_keys()


def model_keys(eos: str, strength: str) -> tuple[str, ...]:
    """The material keys a table with these model choices uses: the choices,
    ``rho0``, the two models' ``PARAMS`` and the thermal keys (in
    :data:`MATERIAL_KEYS` order).  A written config keeps only these."""
    used = {"eos", "strength", "rho0", *THERMAL_KEYS}
    used |= set(EOS_MODELS[eos].PARAMS) if eos in EOS_MODELS else set()
    used |= set(STRENGTH_MODELS[strength].PARAMS) if strength in STRENGTH_MODELS else set()
    return tuple(k for k in MATERIAL_KEYS if k in used)

# keys a model does not use default to these, or to 0 (copper and PMMA use none of the EOS ones)
_DEFAULTS = {"gas_gamma": 1.4, "T0": 300.0, "cp": 0.0, "taylor_quinney": 0.9,
             "jc_T_room": 300.0, "jc_rate0": 1.0, "sg_f": -0.001}  # theory §4: T_r 300 K, ε̇_0 1/s; DYNA3D f



def _params_of(kind, model):
    """The keys a database table ``[kind.model]`` may set (:func:`jaxsph.materials.database.load`)."""
    if kind == "thermal":
        return {"T0", "cp", "taylor_quinney"}
    table = EOS_MODELS if kind == "eos" else STRENGTH_MODELS
    if model not in table:
        raise ValueError(f"materials/data: [{kind}.{model}] names no registered {kind} model "
                         f"(known: {', '.join(table)})")
    return set(table[model].PARAMS)


def _library():
    """The database (``materials/data/*.toml``) as flat entries carrying every key."""
    keys = material_keys()
    out = {}
    for name, entry in database.load(_params_of).items():
        for k in keys:
            if k not in ("eos", "strength"):
                entry.setdefault(k, _DEFAULTS.get(k, 0.0))
        out[name] = entry
    return out


LIBRARY = _library()


def _q(cfg, key, name):
    unit, dim, _ = material_keys()[key]
    val = cfg.get(key, _DEFAULTS.get(key, 0.0))
    if isinstance(val, str):
        return U.parse_quantity(val, dim, key=f"materials.{name}.{key}")
    return U.parse_quantity(f"{val} {unit}".strip(), dim, key=f"materials.{name}.{key}")


def make_material(name: str, cfg: dict, dtype=jnp.float64) -> Material:
    """Build a :class:`Material` from a (validated) config table."""
    q = lambda k: jnp.asarray(_q(cfg, k, name), dtype)  # noqa: E731
    rho0 = q("rho0")
    if float(rho0) <= 0:
        raise ValueError(f"materials.{name}.rho0 = {cfg['rho0']}: density must be positive")
    if cfg["eos"] not in EOS_MODELS:
        raise ValueError(f"materials.{name}.eos = {cfg['eos']!r}: expected one of {', '.join(EOS_MODELS)}")
    if cfg["strength"] not in STRENGTH_MODELS:
        raise ValueError(f"materials.{name}.strength = {cfg['strength']!r}: expected one of "
                         f"{', '.join(STRENGTH_MODELS)}")
    eos = EOS_MODELS[cfg["eos"]].from_config(q, rho0, name)
    strength = STRENGTH_MODELS[cfg["strength"]].from_config(q, name)
    thermal = None
    if float(q("cp")) > 0:
        if not 0.0 <= float(q("taylor_quinney")) <= 1.0 or not float(q("T0")) > 0:
            raise ValueError(f"materials.{name}: taylor_quinney must lie in [0, 1] and T0 be positive (K)")
        thermal = Thermal(T0=q("T0"), cp=q("cp"), chi=q("taylor_quinney"))
    elif type(strength).needs_temperature:
        raise ValueError(f"materials.{name}: strength = {cfg['strength']!r} depends on temperature; give the "
                         f"specific heat cp (J/(kg*K)) so that temperature is particle state")
    return Material(rho0=rho0, eos=eos, strength=strength, name=name, thermal=thermal)
