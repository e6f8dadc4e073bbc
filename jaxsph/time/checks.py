"""Run checks inside the jitted step (theory §3): the CFL condition and
finiteness.  The *first* violation (step, particle, field) is kept in
:class:`Errors`, which the driver reads between chunks."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

__all__ = ["Errors", "NAN_FIELDS", "check"]

NAN_FIELDS = ("displacement", "velocity", "deviatoric stress", "pressure", "internal energy")


class Errors(eqx.Module):
    """First violation seen (``-1`` = none)."""

    cfl_step: jax.Array
    cfl_particle: jax.Array
    cfl_ratio: jax.Array  # Δt / Δt_stable at the violation
    nan_step: jax.Array
    nan_particle: jax.Array
    nan_field: jax.Array

    @staticmethod
    def none(dtype):
        m1 = jnp.asarray(-1, jnp.int32)
        return Errors(m1, m1, jnp.zeros((), dtype), m1, m1, m1)

    @property
    def failed(self):
        return (self.cfl_step >= 0) | (self.nan_step >= 0)


def check(err: Errors, k, dt, dt_stable, fields, n) -> Errors:
    """Record the first CFL violation (``Δt > Δt_stable [N]``) and the first
    non-finite value among ``fields`` (in :data:`NAN_FIELDS` order) at step ``k``."""
    ratio = dt / dt_stable
    ratio = jnp.where(jnp.isfinite(ratio), ratio, 0.0)
    worst = jnp.argmax(ratio)
    cfl_bad = (ratio[worst] > 1.0) & (err.cfl_step < 0)
    bad = jnp.stack([~jnp.all(jnp.isfinite(a.reshape(n, -1)), axis=1) for a in fields], axis=1)  # [N, 5]
    any_bad = jnp.any(bad)
    first_p = jnp.argmax(jnp.any(bad, axis=1))
    first_f = jnp.argmax(bad[first_p])
    nan_new = any_bad & (err.nan_step < 0)
    return Errors(
        cfl_step=jnp.where(cfl_bad, k, err.cfl_step),
        cfl_particle=jnp.where(cfl_bad, worst.astype(jnp.int32), err.cfl_particle),
        cfl_ratio=jnp.where(cfl_bad, ratio[worst], err.cfl_ratio),
        nan_step=jnp.where(nan_new, k, err.nan_step),
        nan_particle=jnp.where(nan_new, first_p.astype(jnp.int32), err.nan_particle),
        nan_field=jnp.where(nan_new, first_f.astype(jnp.int32), err.nan_field),
    )
