"""Gauges: per-particle fields and their weighted means (internal units).
"""

from __future__ import annotations

import jax.numpy as jnp

from ..damage.base import particle_damage
from ..sph.linalg import det

__all__ = ["GAUGE_FIELDS", "particle_field", "gauge_values"]


GAUGE_FIELDS = (
    "stress_xx", "stress_yy", "stress_zz", "velocity_x", "velocity_y", "velocity_z",
    "displacement_x", "pressure", "density", "eps_p", "internal_energy", "damage",
)


def particle_field(name, state, geom, params, static):
    """Per-particle field ``[N]`` for gauges.  ``stress_xx`` is the
    longitudinal Cauchy stress **compression positive**, ``-σ_xx``, including
    artificial viscosity."""
    if name.startswith("stress_"):
        a = "xyz".index(name[-1])
        if a >= static.dim:
            # implied out-of-plane deviatoric component (uniaxial / plane strain)
            s = state.s
            sa = -0.5 * s[:, 0, 0] if static.dim == 1 else -(s[:, 0, 0] + s[:, 1, 1])
            return state.p + state.q - sa
        return -state.cauchy(with_q=True)[:, a, a]
    if name.startswith("velocity_"):
        a = "xyz".index(name[-1])
        return state.v[:, a] if a < static.dim else jnp.zeros_like(state.p)
    if name == "displacement_x":
        return state.u[:, 0]
    if name == "pressure":
        return state.p
    if name == "density":
        rho0 = jnp.concatenate([jnp.broadcast_to(params.materials[mi].rho0, (b - a_,))
                                for a_, b, mi in static.body_slices])
        return rho0 / det(state.F)
    if name == "eps_p":
        return state.eps_p
    if name == "internal_energy":
        return state.E
    if name == "damage":
        return particle_damage(state.D, geom.mask)
    raise ValueError(f"unknown gauge field {name!r}; valid: {', '.join(GAUGE_FIELDS)}")


def gauge_values(state, geom, params, static):
    """``[Ng]`` gauge readings (internal units)."""
    if not static.gauge_fields:
        return jnp.zeros((0,), state.u.dtype)
    vals = []
    for g, name in enumerate(static.gauge_fields):
        f = particle_field(name, state, geom, params, static)
        vals.append(jnp.sum(f[geom.gauge_idx[g]] * geom.gauge_w[g]))
    return jnp.stack(vals)
