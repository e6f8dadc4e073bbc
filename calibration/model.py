"""The differentiable forward model of the Panov gauge trace.

``SpallModel(cfg)`` builds the Panov simulation in the differentiable mode
(``damage.smooth``), runs it with the ordinary driver up to ``t_split`` —
before any tension reaches the target, so nothing up to then depends on Σ or
D_crit (checked: every bond's flag is below ``1e-6`` there) — and freezes
everything that must not change under ``grad``: Δt, the contact-list and
cell capacities, the static configuration.  ``model.trace(theta)`` then
returns the full ``pmma_3`` trace (GPa) on ``model.time`` (µs), the part
after ``t_split`` from a checkpointed ``lax.scan``
(:func:`jaxsph.time.scan.advance` with ``gauges_only``), differentiable in ``theta``:

- ``spall_strength`` (GPa), ``d_crit`` (cm), and any other leaf reachable by
  a name in :data:`PARAM_PATHS`.

A neighbour-list overflow during a differentiable run is an error (the
forward driver would re-allocate and re-run; under ``grad`` that would
silently change the function): :meth:`SpallModel.trace_checked`.
"""

from __future__ import annotations


import equinox as eqx
import jax.numpy as jnp
import numpy as np

from jaxsph import api
from jaxsph.time import driver
from jaxsph.time.scan import advance

__all__ = ["SpallModel", "PARAM_PATHS", "CalibrationError"]


class CalibrationError(RuntimeError):
    """The differentiable run cannot be trusted (overflow, flags before t_split, ...)."""


# name -> (getter on Params, scale from the user unit to internal units, unit)
PARAM_PATHS = {
    "spall_strength": (lambda p: p.damage.spall_strength, 0.01, "GPa"),  # GPa -> Mbar
    "d_crit": (lambda p: p.damage.law.d_crit, 1.0, "cm"),
}


class SpallModel:
    """Differentiable Panov forward model (see module docstring).

    Parameters
    ----------
    cfg : dict
        A Panov config (``jaxsph.config_for("panov", ...)``); ``damage.smooth``
        is switched on here.  A float64 ``cfg`` (the default ``run.dtype``)
        enables JAX's float64 in the constructor (through ``api.build``).
    t_split : float
        Run time (µs) up to which the (parameter-independent) run is done once.
    t_end : float
        End of the modelled trace (µs).
    gauge : str
        Gauge name (default ``pmma_3``).
    smooth : bool
        The differentiable mode (default).  ``False`` runs the hard model the
        same way — pure, ``vmap``-able over parameters, not differentiable:
        :class:`calibration.reference.HardReference`.
    """

    def __init__(self, cfg, t_split: float = 3.5, t_end: float = 9.5, gauge: str = "pmma_3",
                 checkpoint: bool = True, smooth: bool = True):
        cfg = api.set_config(cfg, "damage.smooth", bool(smooth))
        cfg = api.set_config(cfg, "run.t_end", f"{t_end} us")
        self.cfg = cfg
        sim = api.build(cfg)
        res = sim.meta["resolved"]
        out_dt = res["run.output_dt"]
        n_inner = int(round(out_dt / sim.dt))
        n_pre = int(round(t_split / out_dt))
        pre = driver.run(sim, n_pre * out_dt, out_dt, chunk_steps=res["run.chunk_steps"])
        flag_max = float(jnp.max(pre.sim.carry.state.flag))
        if flag_max > 1e-6:
            raise CalibrationError(f"t_split = {t_split} us is too late: bond flags reach {flag_max:.3g} by then "
                                   "(damage has started); choose an earlier t_split")
        self.sim = pre.sim
        self.gauge_index = [g.name for g in sim.gauges].index(gauge)
        self.n_inner = n_inner
        self.n_outer = int(round((t_end - n_pre * out_dt) / out_dt))
        self.t_pre = pre.time
        self.y_pre = pre.gauge_GPa(gauge)
        self.time = np.concatenate([pre.time, pre.time[-1] + out_dt * np.arange(1, self.n_outer + 1)])
        self.checkpoint = checkpoint
        self.t_split = float(pre.time[-1])
        self.dt = sim.dt
        self.n_forward = 0  # counters for reporting (incremented by callers)

    def params_with(self, theta: dict):
        """``Params`` with the named leaves replaced (user units)."""
        p = self.sim.params
        for name, val in theta.items():
            if name not in PARAM_PATHS:
                raise KeyError(f"unknown calibration parameter {name!r}; known: {', '.join(PARAM_PATHS)}")
            get, scale, _ = PARAM_PATHS[name]
            p = eqx.tree_at(get, p, jnp.asarray(val, get(p).dtype) * scale)
        return p

    def _run(self, theta):
        p = self.params_with(theta)
        carry, g = advance(self.sim.carry, p, self.sim.geom, self.sim.static, self.n_outer, self.n_inner,
                           gauges_only=True, checkpoint=self.checkpoint)
        y = jnp.concatenate([jnp.asarray(self.y_pre, g.dtype), 100.0 * g[:, self.gauge_index]])
        return y, carry.clist.overflow

    def trace_and_overflow(self, theta):
        """``(trace [T] GPa, overflow flag)``; pure, jit/grad/vmap-able."""
        return self._run(theta)

    def trace(self, theta):
        """The gauge trace (GPa) on :attr:`time`; pure, differentiable."""
        return self._run(theta)[0]

    def check_overflow(self, overflow):
        if bool(np.any(np.asarray(overflow))):
            raise CalibrationError("contact list overflowed during a differentiable run (capacities are frozen "
                                   "for grad); raise contact capacity / skin, or shorten the run")
