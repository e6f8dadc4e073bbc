"""Named materials (thesis tables) and their construction from config values.

Values are in the config's documented units (SI-friendly: g/cc, m/s, GPa);
:func:`make_material` converts them to internal units (cm, g, µs, Mbar).

Sources: OFHC copper and PMMA — thesis Tables 8.1-1/8.1-2 (SPEC §8);
Composition B and TNT JWL sets — thesis §6.2 (SPEC §8, Mock–Holt table).
"""

from __future__ import annotations

import jax.numpy as jnp

from .. import units as U
from .eos import JWL, IdealGas, LinearPolynomial, MieGruneisen
from .material import Material
from .strength import ElasticPlastic, Fluid

__all__ = ["LIBRARY", "MATERIAL_KEYS", "EOS_CHOICES", "STRENGTH_CHOICES", "make_material"]

EOS_CHOICES = ("gruneisen", "linear", "jwl", "ideal-gas")
STRENGTH_CHOICES = ("elastic-plastic", "fluid")

# key: (unit, dimension, doc)
MATERIAL_KEYS = {
    "eos": ("", None, 'equation of state: "gruneisen", "linear", "jwl" or "ideal-gas"'),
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
    # JWL (thesis §4.7.2): p = A(1 - ω/(R1 V))e^{-R1 V} + B(1 - ω/(R2 V))e^{-R2 V} + ω E/V
    "jwl_A": ("GPa", "stress", "JWL A"),
    "jwl_B": ("GPa", "stress", "JWL B"),
    "jwl_R1": ("", "dimensionless", "JWL R1"),
    "jwl_R2": ("", "dimensionless", "JWL R2"),
    "jwl_omega": ("", "dimensionless", "JWL ω (also the Grüneisen-like coefficient of E/V)"),
    # ideal gas: p = (γ - 1) E / V
    "gas_gamma": ("", "dimensionless", 'ratio of specific heats γ of the "ideal-gas" EOS'),
    "E0": ("GPa", "stress", 'reference internal energy per reference volume of "jwl" / "ideal-gas" (sets the '
           'reference sound speed, hence Δt; bodies still start at E = 0)'),
}

# keys an EOS does not use default to these (copper and PMMA use none of them)
_EOS_DEFAULTS = {"jwl_A": 0.0, "jwl_B": 0.0, "jwl_R1": 0.0, "jwl_R2": 0.0, "jwl_omega": 0.0, "gas_gamma": 1.4,
                 "E0": 0.0}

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
    # JWL products, SPEC §8 (thesis §6.2): A, B, E0 in GPa (5.242 Mbar = 524.2 GPa)
    "comp_b": {
        "eos": "jwl", "strength": "fluid", "rho0": 1.717,
        "jwl_A": 524.2, "jwl_B": 7.678, "jwl_R1": 4.20, "jwl_R2": 1.10, "jwl_omega": 0.34, "E0": 8.5,
    },
    "tnt": {
        "eos": "jwl", "strength": "fluid", "rho0": 1.630,
        "jwl_A": 371.2, "jwl_B": 3.231, "jwl_R1": 4.15, "jwl_R2": 0.95, "jwl_omega": 0.30, "E0": 7.0,
    },
}
for _m in LIBRARY.values():  # every entry carries every key (the config schema lists them all)
    for _k, _v in {**_EOS_DEFAULTS, "G": 0.0, "sigma0": 0.0, "Ep": 0.0, "C": 0.0, "S1": 0.0, "S2": 0.0, "S3": 0.0,
                   "gamma0": 0.0, "a": 0.0, "K": 0.0}.items():
        _m.setdefault(_k, _v)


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
    elif cfg["eos"] == "jwl":
        for k in ("jwl_A", "jwl_B", "jwl_R1", "jwl_R2", "jwl_omega", "E0"):
            if not float(a(k)) > 0:
                raise ValueError(f"materials.{name}.{k} = {cfg[k]}: the JWL constants must be positive")
        eos = JWL(A=a("jwl_A"), B=a("jwl_B"), R1=a("jwl_R1"), R2=a("jwl_R2"), omega=a("jwl_omega"), E0=a("E0"))
    elif cfg["eos"] == "ideal-gas":
        if not float(a("gas_gamma")) > 1:
            raise ValueError(f"materials.{name}.gas_gamma = {cfg['gas_gamma']}: expected γ > 1")
        if not float(a("E0")) > 0:
            raise ValueError(f"materials.{name}.E0 = {cfg['E0']}: the ideal gas needs a positive reference energy")
        eos = IdealGas(gamma=a("gas_gamma"), E0=a("E0"))
    else:
        raise ValueError(f"materials.{name}.eos = {cfg['eos']!r}: expected one of {', '.join(EOS_CHOICES)}")
    if cfg["strength"] == "elastic-plastic":
        if float(a("G")) < 0 or float(a("sigma0")) < 0:
            raise ValueError(f"materials.{name}: G and sigma0 must be non-negative")
        strength = ElasticPlastic(G=a("G"), sigma0=a("sigma0"), Ep=a("Ep"))
    elif cfg["strength"] == "fluid":
        strength = Fluid()
    else:
        raise ValueError(f"materials.{name}.strength = {cfg['strength']!r}: expected 'elastic-plastic' or 'fluid'")
    return Material(rho0=rho0, eos=eos, strength=strength, name=name)
