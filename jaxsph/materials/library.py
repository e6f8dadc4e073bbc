"""Named materials (thesis tables) and their construction from config values.

Values are in the config's documented units (SI-friendly: g/cc, m/s, GPa);
:func:`make_material` converts them to internal units (cm, g, µs, Mbar).

Sources: OFHC copper and PMMA — thesis Tables 8.1-1/8.1-2 (SPEC §8).
"""

from __future__ import annotations

import jax.numpy as jnp

from .. import units as U
from .eos import LinearPolynomial, MieGruneisen
from .material import Material
from .strength import ElasticPlastic, Fluid

__all__ = ["LIBRARY", "MATERIAL_KEYS", "make_material"]

# key: (unit, dimension, doc)
MATERIAL_KEYS = {
    "eos": ("", None, 'equation of state: "gruneisen" or "linear"'),
    "strength": ("", None, 'strength model: "elastic-plastic" (linear hardening) or "fluid"'),
    "rho0": ("g/cm^3", "density", "reference density"),
    "G": ("GPa", "stress", "shear modulus"),
    "sigma0": ("MPa", "stress", "initial yield stress"),
    "Ep": ("MPa", "stress", "linear plastic hardening modulus"),
    "C": ("m/s", "velocity", "Grüneisen bulk sound speed"),
    "S1": ("", "dimensionless", "Grüneisen Us-up slope S1"),
    "S2": ("", "dimensionless", "Grüneisen S2"),
    "S3": ("", "dimensionless", "Grüneisen S3"),
    "gamma0": ("", "dimensionless", "Grüneisen gamma0"),
    "a": ("", "dimensionless", "Grüneisen volume correction a"),
    "K": ("GPa", "stress", 'bulk modulus of the "linear" EOS (C1); p = K mu'),
}

LIBRARY = {
    "ofhc_copper": {
        "eos": "gruneisen", "strength": "elastic-plastic",
        "rho0": 8.924, "G": 48.4, "sigma0": 150.0, "Ep": 500.0,
        "C": 3940.0, "S1": 1.4985, "S2": 0.0, "S3": 0.0, "gamma0": 2.02, "a": 0.47, "K": 0.0,
    },
    "pmma": {
        "eos": "gruneisen", "strength": "elastic-plastic",
        "rho0": 1.180, "G": 2.32, "sigma0": 350.0, "Ep": 300.0,
        "C": 2180.0, "S1": 2.088, "S2": -1.124, "S3": 0.0, "gamma0": 0.85, "a": 0.0, "K": 0.0,
    },
}


def _q(cfg, key, name):
    unit, dim, _ = MATERIAL_KEYS[key]
    val = cfg[key]
    if isinstance(val, str):
        return U.parse_quantity(val, dim, key=f"materials.{name}.{key}")
    return U.parse_quantity(f"{val} {unit}".strip(), dim, key=f"materials.{name}.{key}")


def make_material(name: str, cfg: dict, dtype=jnp.float64) -> Material:
    """Build a :class:`Material` from a (validated) config table."""
    a = lambda k: jnp.asarray(_q(cfg, k, name), dtype)  # noqa: E731
    rho0 = a("rho0")
    if float(rho0) <= 0:
        raise ValueError(f"materials.{name}.rho0 = {cfg['rho0']}: density must be positive")
    if cfg["eos"] == "gruneisen":
        if float(a("C")) <= 0:
            raise ValueError(f"materials.{name}.C = {cfg['C']}: sound speed must be positive")
        eos = MieGruneisen(rho0=rho0, C=a("C"), S1=a("S1"), S2=a("S2"), S3=a("S3"),
                           gamma0=a("gamma0"), a=a("a"))
    elif cfg["eos"] == "linear":
        z = jnp.zeros((), dtype)
        if float(a("K")) <= 0:
            raise ValueError(f"materials.{name}.K = {cfg['K']}: bulk modulus must be positive")
        eos = LinearPolynomial(C0=z, C1=a("K"), C2=z, C3=z, C4=z, C5=z, C6=z)
    else:
        raise ValueError(f"materials.{name}.eos = {cfg['eos']!r}: expected 'gruneisen' or 'linear'")
    if cfg["strength"] == "elastic-plastic":
        if float(a("G")) < 0 or float(a("sigma0")) < 0:
            raise ValueError(f"materials.{name}: G and sigma0 must be non-negative")
        strength = ElasticPlastic(G=a("G"), sigma0=a("sigma0"), Ep=a("Ep"))
    elif cfg["strength"] == "fluid":
        strength = Fluid()
    else:
        raise ValueError(f"materials.{name}.strength = {cfg['strength']!r}: expected 'elastic-plastic' or 'fluid'")
    return Material(rho0=rho0, eos=eos, strength=strength, name=name)
