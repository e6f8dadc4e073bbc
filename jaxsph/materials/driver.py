"""The material-point driver: one material along a prescribed strain path,
with no SPH.

The same update as a particle in the SPH step (:func:`jaxsph.time.step.constitutive`:
Jaumann-rate trial stress, :func:`~jaxsph.materials.plasticity.radial_return`,
the time-centred energy equation closed by the EOS, the temperature of
:mod:`jaxsph.materials.thermal`) is driven by a rate of deformation ``d``
held constant in time, in 3-D:

- ``uniaxial-strain``: ``d = ε̇ e_x ⊗ e_x`` (plate impact; pressure from the EOS);
- ``uniaxial-stress``: ``d = diag(ε̇, d_l, d_l)`` with the lateral rate
  ``d_l`` solved every step (Newton) so that ``σ_yy = σ_zz = 0``
  (the tension / compression test);
- ``pure-shear``: ``d = ½ γ̇ (e_x ⊗ e_y + e_y ⊗ e_x)``, no spin, ``J = 1``.

Strain is logarithmic (``∫ d dt``), so ``strain = rate × t``.  The result
holds, per step: the strain, the Cauchy stress components ``σ_xx, σ_yy,
σ_xy``, the von Mises stress, the pressure, ``ε_p``, the temperature and
the internal energy.  Everything is one ``lax.scan``, so the result is
differentiable in the material's parameters (``jax.grad`` through
:func:`drive`).  Units: internal (cm, g, µs, Mbar, K); :func:`drive_si`
takes and returns SI-friendly units.
"""

from __future__ import annotations

import math

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from .. import units as U
from ..precision import require_float64
from ..sph.linalg import deviator, von_mises
from .library import LIBRARY, make_material
from .material import Material
from .plasticity import radial_return
from .point import MaterialPoint
from .thermal import plastic_work

__all__ = ["PATHS", "PointResult", "drive", "drive_si"]

PATHS = ("uniaxial-strain", "uniaxial-stress", "pure-shear")


class PointResult(NamedTuple):
    """Per-step histories ``[steps + 1]`` (index 0: the initial state)."""

    t: jax.Array  # µs
    strain: jax.Array  # the driven logarithmic strain ε_xx (or the shear strain γ for pure shear)
    sxx: jax.Array  # Cauchy stress σ_xx (Mbar, tension positive)
    syy: jax.Array
    sxy: jax.Array
    seq: jax.Array  # von Mises stress (Mbar)
    p: jax.Array  # pressure (Mbar)
    eps_p: jax.Array
    T: jax.Array  # temperature (K); NaN for a material that carries none
    E: jax.Array  # internal energy per reference volume (Mbar)
    J: jax.Array  # relative volume


class _State(NamedTuple):
    s: jax.Array  # [1, 3, 3] deviatoric stress
    J: jax.Array  # [1]
    E: jax.Array
    p: jax.Array
    eps_p: jax.Array
    hist: dict


def _rate_tensor(path, rate, lateral, dtype):
    d = jnp.zeros((3, 3), dtype)
    if path == "pure-shear":
        return d.at[0, 1].set(0.5 * rate).at[1, 0].set(0.5 * rate)
    d = d.at[0, 0].set(rate)
    if path == "uniaxial-stress":
        d = d.at[1, 1].set(lateral).at[2, 2].set(lateral)
    return d


def _update(mat: Material, st: _State, d, dt, isothermal):
    """One step at the rate of deformation ``d [3, 3]``: the SPH particle
    update of ``time/step.py`` without viscosity and spin."""
    s_trial = st.s + dt * 2.0 * mat.strength.shear_modulus(_point(st)) [:, None, None] * deviator(d)[None]
    J1 = st.J * jnp.exp(dt * jnp.trace(d))
    dJ, Jm = J1 - st.J, 0.5 * (st.J + J1)
    pt = _point(st, J=J1)
    s1, ep1, dep = radial_return(mat.strength, s_trial, pt, dt)
    w_dev = dt * Jm * 0.5 * jnp.sum((st.s + s1) * d[None], axis=(-2, -1))
    A1, B1 = mat.eos.coefficients(J1)
    E1 = (st.E + w_dev - 0.5 * st.p * dJ - 0.5 * A1 * dJ) / (1.0 + 0.5 * B1 * dJ)
    hist = dict(mat.strength.advance_history(pt, dep, s1, dt))
    if mat.thermal is not None and not isothermal:
        hist["temperature"] = mat.thermal.advance(pt.T, plastic_work(J1, von_mises(s1), dep), 0.0, B1 * J1, dJ, Jm,
                                                  mat.rho0)
    hist = {k: hist.get(k, st.hist[k]) for k in st.hist}
    return _State(s1, J1, E1, A1 + B1 * E1, ep1, hist)


def _point(st: _State, J=None):
    return MaterialPoint(eps_p=st.eps_p, rate=jnp.zeros_like(st.eps_p), J=st.J if J is None else J, E=st.E, p=st.p,
                         history=st.hist)


def _lateral_stress(mat, st, rate, lateral, dt, isothermal):
    new = _update(mat, st, _rate_tensor("uniaxial-stress", rate, lateral, st.J.dtype), dt, isothermal)
    return new.s[0, 1, 1] - new.p[0], new


def drive(mat: Material, path: str, rate, strain, *, steps: int = 400, T0=None, isothermal: bool = False,
          newton: int = 4) -> PointResult:
    """Drive ``mat`` along ``path`` at the constant rate ``rate`` (1/µs;
    negative for compression) to the logarithmic strain ``strain``
    (``strain / rate`` must be positive) in ``steps`` steps.

    ``T0`` (K) overrides the material's initial temperature; ``isothermal``
    holds the temperature there (a flow curve at a given temperature)
    instead of heating adiabatically.  ``newton``: iterations of the
    lateral-rate solve of ``uniaxial-stress`` (quadratic convergence; 4 is
    round-off for a small step)."""
    if path not in PATHS:
        raise ValueError(f"path = {path!r}: expected one of {', '.join(PATHS)}")
    if not steps >= 1:
        raise ValueError(f"steps = {steps}: need at least 1")
    if T0 is not None and "temperature" not in mat.history_names:
        raise ValueError(f"T0 given but material {mat.name!r} carries no temperature (give it cp > 0)")
    dtype = jnp.result_type(mat.rho0)
    # arrays, not Python floats: one compilation per (material structure, path, steps, isothermal),
    # whatever the rate, strain and temperature
    T0 = None if T0 is None else jnp.asarray(T0, dtype)
    return _drive(mat, path, jnp.asarray(rate, dtype), jnp.asarray(strain, dtype), steps, T0, isothermal, newton)


@eqx.filter_jit
def _drive(mat, path, rate, strain, steps, T0, isothermal, newton):
    dtype = jnp.result_type(mat.rho0)
    rate = jnp.asarray(rate, dtype)
    t_end = jnp.asarray(strain, dtype) / rate
    dt = t_end / steps
    hist = {k: mat.initial_history(k, 1, dtype) for k in mat.history_names}
    if T0 is not None:
        hist["temperature"] = jnp.full(1, T0, dtype)
    z = jnp.zeros(1, dtype)
    st0 = _State(jnp.zeros((1, 3, 3), dtype), jnp.ones(1, dtype), mat.eos.initial_energy() + z, z, z, hist)
    st0 = st0._replace(p=mat.eos.pressure(st0.J, st0.E))

    def step(carry, _):
        st, lateral = carry
        if path == "uniaxial-stress":
            def newton_step(_, lateral):  # σ_yy(d_l) = 0 by Newton (forward-mode slope)
                val, slope = jax.jvp(lambda dl: _lateral_stress(mat, st, rate, dl, dt, isothermal)[0],
                                     (lateral,), (jnp.ones_like(lateral),))
                return lateral - val / jnp.where(slope == 0, 1.0, slope)

            # a loop with a fixed trip count: the arithmetic of unrolled steps, one traced body
            # (compile time); reverse-differentiable like the scan around it
            lateral = lax.fori_loop(0, newton, newton_step, lateral)
            new = _lateral_stress(mat, st, rate, lateral, dt, isothermal)[1]
        else:
            new = _update(mat, st, _rate_tensor(path, rate, 0.0, dtype), dt, isothermal)
        return (new, lateral), _record(new)

    lateral0 = -0.5 * rate  # the incompressible guess
    _, rec = lax.scan(step, (st0, lateral0), None, length=steps)
    first = jax.tree_util.tree_map(lambda a: a[None], _record(st0))
    rec = jax.tree_util.tree_map(lambda a, b: jnp.concatenate([a, b]), first, rec)
    t = dt * jnp.arange(steps + 1, dtype=dtype)
    return PointResult(t, rate * t, *rec)


def _record(st: _State):
    sig = st.s[0] - st.p[0] * jnp.eye(3, dtype=st.s.dtype)
    T = st.hist["temperature"][0] if "temperature" in st.hist else jnp.asarray(jnp.nan, st.s.dtype)
    return (sig[0, 0], sig[1, 1], sig[0, 1], von_mises(st.s)[0], st.p[0], st.eps_p[0], T, st.E[0], st.J[0])


def drive_si(material, path: str = "uniaxial-stress", rate="1e3 1/s", strain: float = 0.3, *, T0=None,
             isothermal: bool = False, steps: int = 400, overrides: dict | None = None, dtype=jnp.float64) -> dict:
    """:func:`drive` with SI-friendly input and output (float64 by default).

    ``material``: a library name (``jaxsph materials``) or a
    :class:`Material`; ``rate`` and ``T0`` as numbers in internal units or
    strings with units (``"1e3 1/s"``, ``"500 K"``); the sign of ``rate``
    sets compression (< 0) or tension; ``strain`` is its magnitude;
    ``overrides`` replace library values (documented units).  Returns a dict
    of numpy arrays: ``t_us``, ``strain``, ``sxx_MPa``, ``syy_MPa``,
    ``sxy_MPa``, ``seq_MPa``, ``p_MPa``, ``eps_p``, ``T_K``, ``E_MPa``
    (internal energy per reference volume, MJ/m³), ``J``."""
    if isinstance(material, str):
        if material not in LIBRARY:
            raise ValueError(f"material {material!r} is not in the library (see `jaxsph materials`)")
        if dtype == jnp.float64:
            require_float64("the material-point driver")
        mat = make_material(material, dict(LIBRARY[material], **(overrides or {})), dtype)
    else:
        mat = material
    r = U.parse_quantity(rate, "rate", key="rate") if isinstance(rate, str) else float(rate)
    if not (math.isfinite(r) and 0 < abs(r) * 1e6 <= 1e10):  # internal 1/us
        from ..config import ConfigError

        raise ConfigError(f"rate = {r * 1e6:g} 1/s: give a non-zero strain rate of at most 1e10 1/s in magnitude "
                          "(the strength models are calibrated to ~1e6 1/s; shock fronts in metals reach ~1e9 1/s)")
    if r == 0 or not np.isfinite(r):
        raise ValueError(f"rate = {rate!r}: needs a finite, non-zero strain rate")
    T = None if T0 is None else (U.parse_quantity(T0, "temperature", key="T0") if isinstance(T0, str) else float(T0))
    res = drive(mat, path, r, np.sign(r) * abs(float(strain)), steps=steps, T0=T, isothermal=isothermal)
    mpa = 1.0 / U.MPa
    out = {"t_us": res.t, "strain": res.strain, "sxx_MPa": res.sxx * mpa, "syy_MPa": res.syy * mpa,
           "sxy_MPa": res.sxy * mpa, "seq_MPa": res.seq * mpa, "p_MPa": res.p * mpa, "eps_p": res.eps_p,
           "T_K": res.T, "E_MPa": res.E * mpa, "J": res.J}
    return {k: np.asarray(v) for k, v in out.items()}
