"""Ensembles: one ``vmap``-ed scan over B parameter sets (sweeps,
landscapes, several shots for calibration).

::

    sim = jaxsph.build(cfg)
    ens = ensemble(sim, 10.0, 0.01, {"damage.spall_strength": [1.0, 1.2, 1.4],
                                     "flyer.velocity": [290.0, 304.0, 320.0]})
    ens.gauges["pmma_3"]            # [B, T] internal units (Mbar); ens.gauge_GPa("pmma_3")

The B members share the geometry and the static configuration (one
compilation); what varies is a leaf of ``Params`` (:data:`PARAMS`) or a
body's initial velocity (``"BODY.velocity"``, m/s along x, the problems'
impact axis; only at t = 0).  Each member's result equals its own run
(:func:`jaxsph.time.driver.run` with that config) to round-off
(``tests/test_ensemble.py``).

Memory: the scan carries B states, so the state, the contact list and the
per-step temporaries are B times those of one run; the geometry (bonds,
kernel gradients) is shared.  ``benchmarks/ensemble.py`` measures it.
A contact-list overflow in any member grows the capacity and re-runs the
chunk for all members (as the driver does for one run).  The contact list
is rebuilt for all members when one member needs it
(:func:`jaxsph.sph.neighbours.needs_rebuild` reduces over the vmap axis), so
the rebuild stays a ``lax.cond``; a member's extra rebuilds change only the
order of its contact sums (round-off).
"""

from __future__ import annotations

import dataclasses
import time as _time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .sph.neighbours import ENSEMBLE_AXIS
from .time.loop import chunk_capacity, chunk_plan, grown, run_chunks
from .time.scan import advance
from .time.step import initial_contact_list

__all__ = ["PARAMS", "Ensemble", "ensemble", "member_inputs"]

# name -> (getter on Params, scale from the user unit to internal units, user unit)
PARAMS = {
    "damage.spall_strength": (lambda p: p.damage.spall_strength, 0.01, "GPa"),
    "damage.d_crit": (lambda p: p.damage.law.d_crit, 1.0, "cm"),
    "q1": (lambda p: p.q1, 1.0, ""),
    "q2": (lambda p: p.q2, 1.0, ""),
}
_VELOCITY_SCALE = 1e-4  # m/s -> cm/µs


@dataclasses.dataclass
class Ensemble:
    """``time [T]`` µs, ``gauges[name] [B, T]``, ``energy [B, T, 5]``,
    ``momentum [B, T, d]``, the final batched ``carry``, ``values`` (the
    inputs, user units), ``failed [B]`` (a check failed in that member: its
    records after the failure are those of its frozen state), ``wall_s``."""

    time: np.ndarray
    gauges: dict
    energy: np.ndarray
    momentum: np.ndarray
    carry: object
    values: dict
    failed: np.ndarray
    wall_s: float
    jit_s: float

    def gauge_GPa(self, name):
        return self.gauges[name] * 100.0


def _body_slice(sim, name):
    for b, a, z in sim.body_ranges():
        if b == name:
            return (a, z)
    known = ", ".join(b for b, _, _ in sim.body_ranges())
    raise KeyError(f"no body {name!r} for {name}.velocity (bodies: {known})")


def member_inputs(sim, values: dict):
    """Batched ``(params, carry)`` for the B members ``values`` (name -> [B], user units)."""
    names = list(values)
    vals = {k: np.atleast_1d(np.asarray(v, float)) for k, v in values.items()}
    B = {len(v) for v in vals.values()}
    if len(B) != 1:
        raise ValueError(f"ensemble values of unequal lengths: { {k: len(v) for k, v in vals.items()} }")
    B = B.pop()
    p0, c0 = sim.params, sim.carry
    dtype = c0.state.u.dtype
    for k in names:
        if k not in PARAMS and not k.endswith(".velocity"):
            raise KeyError(f"unknown ensemble parameter {k!r}; known: {', '.join(PARAMS)}, BODY.velocity")
        if k.endswith(".velocity") and float(c0.state.t) != 0.0:
            raise ValueError(f"{k}: an initial velocity can only vary at t = 0 (the run is at t = {float(c0.state.t)})")

    def one(v):
        p, c = p0, c0
        for j, k in enumerate(names):
            if k in PARAMS:
                get, scale, _ = PARAMS[k]
                p = eqx.tree_at(get, p, (v[j] * scale).astype(get(p).dtype))
            else:
                a, b = _body_slice(sim, k[: -len(".velocity")])
                vv = c.state.v.at[a:b, 0].set((v[j] * _VELOCITY_SCALE).astype(dtype))
                c = eqx.tree_at(lambda t: t.state.v, c, vv)
        return p, c

    stacked = jnp.asarray(np.stack([vals[k] for k in names], axis=1), dtype)
    p_rest = eqx.partition(p0, eqx.is_array)[1]
    c_rest = eqx.partition(c0, eqx.is_array)[1]

    def arrays(v):
        p, c = one(v)
        return eqx.filter(p, eqx.is_array), eqx.filter(c, eqx.is_array)
    pb, cb = jax.vmap(arrays)(stacked)
    return eqx.combine(pb, p_rest), eqx.combine(cb, c_rest), B


@dataclasses.dataclass
class EnsembleSolver:
    """The B members for the chunk loop (:class:`jaxsph.time.loop.Solver`):
    an overflow in any member grows the capacity for all; a member's failed
    check does not stop the others (``Ensemble.failed``)."""

    geom: object
    static: object
    params: object
    max_reallocs = 20
    overflow_message = "ensemble: the contact list keeps overflowing"
    record_axis = 1  # [member, block, ...]

    def advance(self, carry, n_outer, n_inner, capacity):
        return _advance_batch(carry, self.params, self.geom, self.static, capacity, n_inner,
                              jnp.asarray(n_outer, jnp.int32))

    def overflowed(self, carry) -> bool:
        return bool(np.asarray(carry.clist.overflow).any())

    def reallocate(self, start, new):
        st = self.static
        cap, cell = grown(st.contact_capacity, st.cell_capacity, np.max(np.asarray(new.clist.max_count)))
        static = dataclasses.replace(st, contact_capacity=cap, cell_capacity=cell)
        cl = jax.vmap(lambda s: initial_contact_list(s, self.geom, static))(start.state)
        return dataclasses.replace(self, static=static), type(start)(state=start.state, clist=cl,
                                                                      errors=start.errors, step=start.step)

    def first_failure(self, start, new):
        return -1, None


@eqx.filter_jit
def _advance_batch(carry, params, geom, static, n_outer: int, n_inner: int, n_active=None):
    return jax.vmap(lambda c, p: advance(c, p, geom, static, n_outer, n_inner, n_active=n_active),
                    axis_name=ENSEMBLE_AXIS)(carry, params)


def ensemble(sim, t_end: float, output_dt: float | None = None, values: dict | None = None, *,
             chunk_steps: int = 2000) -> Ensemble:
    """Run the B members ``values`` (name -> [B] in user units: GPa for
    ``damage.spall_strength``, cm for ``damage.d_crit``, m/s for
    ``BODY.velocity``) of ``sim`` to ``t_end`` (µs) in one ``vmap``-ed scan
    per chunk, recording every ``output_dt`` (µs)."""
    values = dict(values or {})
    params, carry, B = member_inputs(sim, values)
    n_inner, n_out, per_chunk = chunk_plan(sim.dt, t_end, output_dt, chunk_steps)
    t0 = _time.perf_counter()
    lp = run_chunks(EnsembleSolver(sim.geom, sim.static, params), carry, n_out, n_inner, per_chunk,
                    capacity=chunk_capacity(n_inner, chunk_steps))
    recs, carry, jit_s = lp.recs, lp.carry, lp.jit_s
    t_rec = np.concatenate([r[0][0] for r in recs])
    g = np.concatenate([r[1] for r in recs], axis=1)
    return Ensemble(time=t_rec, gauges={gg.name: g[:, :, k] for k, gg in enumerate(sim.gauges)},
                    energy=np.concatenate([r[2] for r in recs], axis=1),
                    momentum=np.concatenate([r[3] for r in recs], axis=1), carry=carry, values=values,
                    failed=np.asarray(carry.errors.failed), wall_s=_time.perf_counter() - t0, jit_s=jit_s or 0.0)
