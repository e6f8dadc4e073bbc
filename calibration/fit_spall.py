"""Fit the spall strength Σ, the critical void-opening length D_crit and a
time shift to a plate-impact gauge trace, by gradients through the whole run.

::

    python -m calibration.fit_spall --trace calibration/data/panov_synthetic.csv --out runs/fit

Parametrisation: Σ and D_crit in log space with bounds
(``θ = exp(log lo + (log hi − log lo) σ(z))``), the time shift linear and
clipped to its bounds.  Optimisers (optax): L-BFGS with a zoom line search
(default) or Adam with an exponentially decaying learning rate.  The loss is
:func:`calibration.loss.trace_loss` (model evaluated at ``t_meas + t_shift``
with a C¹ interpolant) over :func:`calibration.loss.default_window`.

Before any simulation the trace is checked (:func:`prepare_trace`): readable,
the expected columns, finite, enough rows, time strictly increasing, a
signal, the arrival where the model can meet it, the fit window inside the
trace with enough samples; each problem is one :class:`TraceError` (the
command: one ``error: ...`` line, exit status 2).

Writes ``fit.json`` (``converged`` and its ``reason``, parameters at their
bounds, fitted values with units, loss history, iterations,
forward and gradient evaluations, wall time, Laplace uncertainties — or why
they are not available — and the
Σ–D_crit correlation, an acoustic spall estimate), ``fit.png`` (data vs
initial vs fitted trace) and ``landscape.png`` (the loss on a Σ × D_crit
grid, one ``vmap``-ed batch of forward runs).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxsph import api
from jaxsph.api import owned
from jaxsph.config import ConfigError
from jaxsph.files import atomic_write, save_figure
from jaxsph.output.writer import make_writable_dir
from jaxsph.precision import require_float64

from .acoustic import impedance
from .loss import arrival_time, cubic_hermite, default_window, trace_loss, trace_residuals
from .model import PARAM_PATHS, CalibrationError, SpallModel
from .reference import HardReference
from .traces import TraceError, check_signal_and_arrival, check_window, load_trace
from .uncertainty import laplace

__all__ = ["Fit", "fit", "main", "run_fit", "prepare_trace", "expected_plateau_GPa", "at_bounds", "outcome",
           "BOUNDS", "UNITS", "BOUND_FRACTION"]

# bounds and units of the fitted parameters (Σ, D_crit in log space)
BOUNDS = {"spall_strength": (0.2, 5.0), "d_crit": (1e-4, 0.1), "t_shift": (-1.0, 1.0)}
UNITS = {"spall_strength": "GPa", "d_crit": "cm", "t_shift": "us"}
DEFAULT_INIT = {"spall_strength": 0.8, "d_crit": 0.012, "t_shift": 0.0}
#: a fitted value within this fraction of its bound range (log range for Σ and
#: D_crit) from a bound is "at its bound": the fit is then not converged
BOUND_FRACTION = 0.01


def _to_z(name, val):
    if name == "t_shift":
        return float(val)
    lo, hi = (math.log(b) for b in BOUNDS[name])
    s = (math.log(val) - lo) / (hi - lo)
    s = min(max(s, 1e-9), 1 - 1e-9)
    return math.log(s / (1 - s))


def _from_z(name, z):
    if name == "t_shift":
        lo, hi = BOUNDS[name]
        return jnp.clip(z, lo, hi)
    lo, hi = (math.log(b) for b in BOUNDS[name])
    return jnp.exp(lo + (hi - lo) * jax.nn.sigmoid(z))


class Fit:
    """A calibration problem: a model, a measured trace, the free parameters."""

    def __init__(self, model: SpallModel, t_meas, y_meas, names, fixed=None, window=None):
        self.model = model
        self.t_meas = np.asarray(t_meas, float)
        self.y_meas = np.asarray(y_meas, float)
        self.names = list(names)
        self.fixed = dict(fixed or {})
        self.window = tuple(float(w) for w in (window or default_window(self.t_meas, self.y_meas)))
        self.t_model = jnp.asarray(model.time)
        #: the model parameters a correction acts on (log Σ, log D_crit among the fitted)
        self.corr_names = [n for n in self.names if n in PARAM_PATHS]
        #: the first-order defect correction of :func:`fit_corrected`, ``(δ [T], G [T, P], u* [P])``:
        #: the trace becomes ``y(θ) + δ + G (log θ − u*)`` on ``model.time`` (GPa); zero for a plain fit
        self.correction = (jnp.zeros_like(self.t_model), jnp.zeros((len(self.t_model), len(self.corr_names))),
                           jnp.zeros(len(self.corr_names)))
        self.n_forward = 0
        self.n_grad = 0
        self._lm = None  # the jitted residual / Jacobian pair, compiled once per problem
        self._yg = None  # the jitted trace and its log-parameter Jacobian (fit_corrected)

    def theta(self, z):
        """Physical parameters (dict) from the unconstrained vector ``z``."""
        th = dict(self.fixed)
        for k, name in enumerate(self.names):
            th[name] = _from_z(name, z[k])
        return th

    def z0(self, init):
        return jnp.asarray([_to_z(n, init[n]) for n in self.names])

    def _split(self, th):
        mp = {k: v for k, v in th.items() if k in PARAM_PATHS}
        return mp, th.get("t_shift", 0.0)

    def loss_theta(self, th):
        mp, shift = self._split(th)
        y, over = self.model.trace_and_overflow(mp)
        y = self.corrected(y, mp, self.correction)
        return trace_loss(self.t_model, y, self.t_meas, self.y_meas, shift, window=self.window), over

    def loss_z(self, z):
        L, over = self.loss_theta(self.theta(z))
        jax.debug.callback(self._count_forward)
        return L, over

    def _count_forward(self):
        self.n_forward += 1

    def corrected(self, y, mp, corr):
        """The model's trace ``y`` at the model parameters ``mp`` with the correction ``corr`` applied."""
        delta, G, u_star = corr
        if not self.corr_names:
            return y + delta
        u = jnp.log(jnp.stack([jnp.asarray(mp[n], delta.dtype) for n in self.corr_names]))
        return y + delta + G @ (u - u_star)

    def residuals(self, th, correction=None):
        """Residuals (GPa) in the window; ``correction`` (default
        :attr:`correction`) is applied to the model's trace first."""
        mp, shift = self._split(th)
        y = self.corrected(self.model.trace(mp), mp, self.correction if correction is None else correction)
        return trace_residuals(self.t_model, y, self.t_meas, self.y_meas, shift, window=self.window)


def _check(over):
    if bool(np.any(np.asarray(over))):
        raise CalibrationError("contact list overflowed in a differentiable run (capacities are frozen under grad)")


def fit(problem: Fit, init: dict, optimizer: str = "lbfgs", max_iter: int = 30, lr: float = 0.05,
        tol: float = 1e-10, log=print):
    """Minimise the loss; returns a dict (history, values, counts, wall time,
    ``converged`` and ``reason``: tolerance reached, or max-iter reached, or
    — LM — stalled; a non-finite final loss is not converged)."""
    z = problem.z0(init)
    hist = []
    t0 = time.perf_counter()
    f_only = lambda zz: problem.loss_z(zz)[0]  # noqa: E731
    if optimizer == "lbfgs":
        opt = optax.lbfgs(memory_size=10)
        vg = optax.value_and_grad_from_state(f_only)

        @jax.jit
        def one(z, state):
            (value, grad) = vg(z, state=state)
            updates, state = opt.update(grad, state, z, value=value, grad=grad, value_fn=f_only)
            return optax.apply_updates(z, updates), state, value, grad
    elif optimizer == "adam":
        sched = optax.exponential_decay(lr, transition_steps=max(1, max_iter // 3), decay_rate=0.3)
        opt = optax.adam(sched)

        @jax.jit
        def one(z, state):
            value, grad = jax.value_and_grad(f_only)(z)
            updates, state = opt.update(grad, state, z)
            return optax.apply_updates(z, updates), state, value, grad
    elif optimizer == "lm":
        return _fit_lm(problem, z, max_iter, tol, log, t0)
    else:
        raise ValueError(f"optimizer {optimizer!r}: expected lbfgs, adam or lm")
    # strongly typed state: opt.init's scalars are weakly typed and come back
    # strong from one update, which would trace and compile ``one`` (the
    # checkpointed scan and its gradient, about a minute) a second time
    state = jax.tree_util.tree_map(lambda x: jnp.asarray(x, dtype=x.dtype), opt.init(z))
    prev = None
    converged = False
    reason = (f"max-iter reached: {max_iter} iteration{'' if max_iter == 1 else 's'} without the loss settling "
              f"(relative change < {tol:g})")
    for it in range(max_iter):
        z_new, state, value, grad = one(z, state)
        problem.n_grad += 1
        value = float(value)
        th = {k: float(v) for k, v in problem.theta(z).items()}
        hist.append({"iteration": it, "loss": value, **th, "grad_norm": float(jnp.linalg.norm(grad))})
        log(f"iter {it:3d} loss {value:.6e} " + " ".join(f"{k}={v:.5g}" for k, v in th.items()))
        if not np.isfinite(value):
            raise CalibrationError(f"loss is not finite at iteration {it} ({th})")
        if prev is not None and abs(prev - value) < tol * max(abs(value), 1e-30) and it > 2:
            converged = True
            reason = (f"tolerance reached: relative loss change {abs(prev - value) / max(abs(value), 1e-30):.2g}"
                      f" < {tol:g} at iteration {it}")
            z = z_new
            break
        prev = value
        z = z_new
    L, over = jax.jit(problem.loss_z)(z)
    _check(over)
    wall = time.perf_counter() - t0
    th = {k: float(v) for k, v in problem.theta(z).items()}
    return _result(th, L, hist, wall, z, converged, reason)


def _result(th, L, hist, wall, z, converged, reason):
    """The optimiser's result dict; a non-finite final loss is never converged."""
    L = float(L)
    if not math.isfinite(L):
        converged, reason = False, f"non-finite loss ({L}) at the final parameters"
    return {"theta": th, "loss": L, "history": hist, "iterations": len(hist), "wall_s": wall, "z": z,
            "converged": converged, "reason": reason}


def _lm_functions(problem, corr):
    """``(rj, rf)``: ``rj(z) = (r, J, overflow)`` (the Jacobian by forward
    mode, one tangent per parameter, the residuals from the same pass) and
    ``rf(z) = (r, overflow)``, jitted once per problem with the correction
    an argument (a new correction is no new program)."""
    t = np.asarray(problem.t_meas, float)
    t0, t1 = problem.window
    sel = (t >= t0) & (t <= t1)
    key = (t.shape, float(t0), float(t1))
    if problem._lm is None or problem._lm[0] != key:  # the data's values are an argument, its sampling is not
        t_sel = jnp.asarray(t[sel])

        def r_over(zz, c, y_sel):
            mp, shift = problem._split(problem.theta(zz))
            y, over = problem.model.trace_and_overflow(mp)
            r = cubic_hermite(t_sel + shift, problem.t_model, problem.corrected(y, mp, c)) - y_sel
            return r, (r, over)

        def rj(zz, c, y_sel):
            J, (r, over) = jax.jacfwd(r_over, has_aux=True)(zz, c, y_sel)
            return r, J, over

        problem._lm = (key, jax.jit(rj), jax.jit(lambda zz, c, y_sel: r_over(zz, c, y_sel)[1]))
    y_sel = jnp.asarray(np.asarray(problem.y_meas, float)[sel])
    return (lambda zz: problem._lm[1](zz, corr, y_sel)), (lambda zz: problem._lm[2](zz, corr, y_sel))


def _fit_lm(problem, z, max_iter, tol, log, t0, lm_tol=1e-6):
    """Levenberg–Marquardt on the residuals in the unconstrained ``z``: the
    Jacobian by forward mode (one tangent per parameter, ``jax.jacfwd``),
    the step ``(JᵀJ + λ diag JᵀJ)⁻¹ Jᵀr``, λ ×10 on a rejected step and ÷3
    on an accepted one."""
    m = len(problem.names)
    rj, rf = _lm_functions(problem, problem.correction)
    lam = 1e-2
    r, J, over = rj(z)
    _check(over)
    problem.n_forward += 1
    problem.n_grad += 1
    cost = float(jnp.mean(r**2))
    scale2 = float(np.max(np.abs(problem.y_meas))) ** 2
    if not (scale2 > 0 and math.isfinite(cost)):
        raise CalibrationError(f"LM: the starting cost {cost} or the trace's peak {math.sqrt(scale2)} GPa "
                               "is not usable (non-finite or zero)")
    hist = []
    converged = False
    reason = (f"max-iter reached: {max_iter} iteration{'' if max_iter == 1 else 's'} without the cost settling "
              f"(relative decrease < {lm_tol:g})")
    for it in range(max_iter):
        th = {k: float(v) for k, v in problem.theta(z).items()}
        hist.append({"iteration": it, "loss": cost / scale2, **th, "lambda": lam})
        log(f"iter {it:3d} loss {cost / scale2:.6e} " + " ".join(f"{k}={v:.5g}" for k, v in th.items()))
        A = J.T @ J
        g = J.T @ r
        accepted = False
        for _ in range(8):
            step = jnp.linalg.solve(A + lam * jnp.diag(jnp.diag(A)) + 1e-12 * jnp.eye(m), g)
            r_new, over = rf(z - step)
            _check(over)
            problem.n_forward += 1
            c_new = float(jnp.mean(r_new**2))
            if np.isfinite(c_new) and c_new < cost:
                accepted = True
                break
            lam *= 10.0
        if not accepted:
            reason = (f"stalled: no step lowered the cost (8 tries, damping up to {lam:.2g}); "
                      "not checked to be a minimum")
            break
        z = z - step
        rel = (cost - c_new) / cost
        cost = c_new
        lam = max(lam / 3.0, 1e-7)
        r, J, over = rj(z)
        _check(over)
        problem.n_forward += 1
        problem.n_grad += 1
        if rel < lm_tol:
            converged, reason = True, f"tolerance reached: relative cost decrease {rel:.2g} < {lm_tol:g} at iteration {it}"
            break
    L = cost / scale2
    th = {k: float(v) for k, v in problem.theta(z).items()}
    out = _result(th, L, hist, time.perf_counter() - t0, z, converged, reason)
    return out


def _zero_correction(problem):
    delta, G, u = problem.correction
    return (jnp.zeros_like(delta), jnp.zeros_like(G), jnp.zeros_like(u))


def _fd_points(full, names, fd_step, signs=(1.0, -1.0)):
    """The finite-difference points ``full`` with each of ``names`` × e^{sign·fd_step}, name-major.  One
    function for the reference LM and the correction, so that their runs at the same point are the same
    floats (:class:`HardReference` reuses a run only for equal parameters)."""
    return [{**full, n: full[n] * math.exp(sg * fd_step)} for n in names for sg in signs]


def _first_order_correction(problem, ref, full, fd_step):
    """``(δ, G, u*)`` at ``full`` (all parameters, physical) and the reference's runs' RMS gap."""
    t_grid = np.asarray(problem.model.time)
    names = problem.corr_names
    mp, _ = problem._split(full)
    # the reference at θ* and at exp(±fd_step) in each parameter, in one batch: central differences in log θ
    # (the hard trace is slightly rough in Σ — measured 0.0003 GPa for +0.1 % against 0.0049 for +5 % —
    # so a step of a few per cent, centred so that the curvature does not enter)
    ys = ref.traces([full] + _fd_points(full, names, fd_step), t_grid)
    y_ref = ys[0]
    G_ref = ((ys[1::2] - ys[2::2]) / (2.0 * fd_step)).T
    u_star = jnp.log(jnp.asarray([full[n] for n in names], float))

    if problem._yg is None:  # compiled once per problem (the other model parameters are fixed by it)
        def y_of(u):
            return problem.model.trace({**mp, **{n: jnp.exp(u[k]) for k, n in enumerate(names)}})

        problem._yg = jax.jit(jax.jacfwd(lambda u: (lambda y: (y, y))(y_of(u)), has_aux=True))  # (G, y) in one pass
    G_fit, y_fit = problem._yg(u_star)
    problem.n_forward += 1
    problem.n_grad += 1
    delta = jnp.asarray(y_ref) - y_fit
    return (delta, jnp.asarray(G_ref) - G_fit, u_star), float(jnp.sqrt(jnp.mean(delta**2)))


def _reference_lm(problem, ref, th, max_iter, fd_step, log, prev=None, central=False):
    """Levenberg–Marquardt on the *hard reference's* residuals, in
    u = (log Σ, log D_crit, t_shift).  A trial step costs one hard run (its
    residuals); an accepted one then the Jacobian in log Σ, log D_crit for
    the next step, by differences of e^{±fd_step}, in parallel (threads,
    :class:`HardReference`): forward (two runs) while ``central`` is false,
    central (four) after.  The t_shift column is exact (the slope of the
    interpolated reference trace, forward mode).  Forward differences are
    the cheap start (on two CPUs the pair takes one run's wall time where
    the central four take two), but where the valley curves they steer
    short: a stop in forward mode switches to central differences and
    counts only if it recurs there.  The correction's central differences
    at the estimate (:func:`_first_order_correction`) reuse these runs.

    Settled when every parameter's step is under a tenth of its error bar
    as the fit will report it: the statistical error, and, given ``prev``
    (the previous reference's estimate), in quadrature the distance to it
    (the discretisation term, :func:`discretisation_spread`).  A tenth of
    the statistical error alone is below the hard model's roughness at
    0.0125 mm: measured on the shipped twin, the steps there fell by about
    half per iteration (15, 9.5, 5, 2.6, 1.3, 0.68, 0.34, 0.26 standard
    errors) while the discretisation term was 1.2 / 8 / 40 standard errors
    (Σ / D_crit / t_shift); or when no step lowers the cost, or a step
    lowers χ² by under 1.  Returns ``(theta, info)``."""
    names, corr_names = problem.names, problem.corr_names
    t_grid = np.asarray(problem.model.time)
    t = np.asarray(problem.t_meas, float)
    sel = (t >= problem.window[0]) & (t <= problem.window[1])
    t_sel = jnp.asarray(t[sel])
    y_sel = np.asarray(problem.y_meas, float)[sel]
    lo_hi = {n: BOUNDS[n] for n in names}

    def interp(shift, y):
        return cubic_hermite(t_sel + shift, problem.t_model, y)

    slope = jax.jit(lambda shift, y: jax.jvp(lambda s: interp(s, y), (shift,), (jnp.ones_like(shift),)))

    def residual(th):
        """The residuals at ``th``: one hard run (or none, if run before)."""
        full = {**problem.fixed, **th}
        y0 = ref.traces([full], t_grid)[0]
        shift = jnp.asarray(float(full.get("t_shift", 0.0)))
        r0, dr = slope(shift, jnp.asarray(y0))
        return np.asarray(r0) - y_sel, np.asarray(dr)

    def jacobian(th, r, dr, central):
        """The Jacobian at ``th`` in u: forward (or central) differences in log Σ,
        log D_crit (one hard run each, in parallel), the t_shift column exact."""
        signs = (1.0, -1.0) if central else (1.0,)
        full = {**problem.fixed, **th}
        ys = ref.traces(_fd_points(full, corr_names, fd_step, signs), t_grid)
        shift = jnp.asarray(float(full.get("t_shift", 0.0)))
        J = np.zeros((len(r), len(names)))
        for k, n in enumerate(names):
            if n == "t_shift":
                J[:, k] = dr
                continue
            i = len(signs) * corr_names.index(n)
            yp = np.asarray(slope(shift, jnp.asarray(ys[i]))[0]) - y_sel
            if central:
                ym = np.asarray(slope(shift, jnp.asarray(ys[i + 1]))[0]) - y_sel
                J[:, k] = (yp - ym) / (2.0 * fd_step)
            else:
                J[:, k] = (yp - r) / fd_step
        return J

    def step_to(th, du):
        out = dict(th)
        for k, n in enumerate(names):
            lo, hi = lo_hi[n]
            out[n] = (float(np.clip(th[n] + du[k], lo, hi)) if n == "t_shift"
                      else float(np.clip(th[n] * math.exp(du[k]), lo, hi)))
        return out

    r, dr = residual(th)
    J = jacobian(th, r, dr, central)
    cost = float(r @ r) / len(r)
    lam, hist, settled = 1e-2, [], False
    last_step = {n: 0.0 for n in names}
    for it in range(max_iter):
        A, g = J.T @ J, J.T @ r
        accepted = False
        for _ in range(6):
            du = -np.linalg.solve(A + lam * np.diag(np.diag(A)) + 1e-14 * np.eye(len(names)), g)
            th_new = step_to(th, du)
            r_new, dr_new = residual(th_new)  # a rejected step costs one run, not a Jacobian
            c_new = float(r_new @ r_new) / len(r_new)
            if np.isfinite(c_new) and c_new < cost:
                accepted = True
                break
            lam *= 10.0
        se = np.sqrt(np.clip(np.diag(np.linalg.pinv(A)), 0.0, None) * cost * len(r) / max(len(r) - len(names), 1))
        sigmas = {n: float(abs(du[k]) / se[k]) if se[k] > 0 else float("inf") for k, n in enumerate(names)}
        # the error bar the fit reports, in u: statistical ⊕ the distance to the previous reference's estimate
        disc = np.zeros(len(names)) if prev is None else np.asarray(
            [abs(th[n] - prev[n]) if n == "t_shift" else abs(math.log(th[n] / prev[n])) for n in names])
        bar = np.sqrt(se**2 + disc**2)
        steps = {n: float(abs(du[k]) / bar[k]) if bar[k] > 0 else float("inf") for k, n in enumerate(names)}
        hist.append({"iteration": it, "loss": cost, **th, "lambda": lam, "accepted": accepted,
                     "jacobian": "central" if central else "forward",
                     "step_stderr": sigmas, "step_error_bar": steps})
        if accepted:
            rel = (cost - c_new) / cost
            last_step = {n: abs(th_new[n] - th[n]) for n in names}
            th, r, dr, cost = th_new, r_new, dr_new, c_new
            lam = max(lam / 3.0, 1e-7)
            log(f"  reference {ref.spacing_mm:g} mm, iteration {it}: " + " ".join(f"{n}={th[n]:.5g}" for n in names)
                + f"  cost {cost:.4g} GPa², step {max(sigmas.values()):.2g} standard errors"
                + ("" if prev is None else f", {max(steps.values()):.2g} of the error bar"))
        # stopped: no step lowers the cost (a minimum to the hard model's roughness), the step is under a
        # tenth of the error bar, or it lowered χ² by under 1 ((m − p) × the relative fall, with the noise
        # variance s² = cost m/(m − p) the error bars take: a step no larger than the statistical resolution,
        # where the hard model's roughness steers the next ones — measured at 0.0125 mm, steps of ±0.35 of the
        # error bar for 8 iterations with χ² falling by 0.3–1.7 each).  Forward differences may stop short where the
        # valley curves (measured: Σ 0.86 against 0.97 GPa for central ones, twin truth 1.0 GPa), so a
        # forward-difference stop is confirmed with the central Jacobian before it counts
        if not accepted or max(steps.values()) < 0.1 or rel * (len(r) - len(names)) < 1.0:
            if central:
                settled = True
                break
            central = True
            lam = 1e-2 if not accepted else lam  # a fresh Jacobian: undo the rejections' damping
            log(f"  reference {ref.spacing_mm:g} mm: the forward-difference steps stopped; central differences")
        if it + 1 < max_iter:
            J = jacobian(th, r, dr, central)
    return th, {"history": hist, "settled": settled, "cost_GPa2": cost, "last_step": last_step}


def fit_corrected(problem: Fit, init: dict, references, *, max_outer: int = 8, inner_iter: int = 8,
                  fd_step: float = 0.04, log=print):
    """Fit the *reference* model (the hard model at a finer spacing) and
    leave the cheap one corrected to it.

    First a plain fit of the cheap differentiable model (LM, forward-mode
    Jacobians, ``inner_iter`` iterations at most) gives the start.  Then for
    each reference in turn (coarse to fine, e.g. 0.025 then 0.0125 mm),
    Levenberg–Marquardt on the reference's own residuals
    (:func:`_reference_lm`; a trial step is one hard run, an accepted one
    the Jacobian's two or four more, on one thread per CPU): the coarser
    references with central differences and ``3 * max_outer`` iterations at
    most, the finest with forward differences until they stop, then
    central ones, ``max_outer`` iterations at most; it stops when
    a step is under a tenth of the error bar (the statistical error, and
    from the second reference on the change from the previous reference's
    estimate), a step lowers χ² by under 1, or no step lowers the cost.
    Last, the first-order correction at the estimate
    (:func:`_first_order_correction`) makes the cheap model equal to the
    reference there in value and derivatives, so that
    :func:`uncertainty`, the plots, the landscape and a posterior
    (``--posterior nuts``) use the reference's trace through the
    differentiable model.

    A correction alone, refreshed between fits of the corrected cheap model
    (defect correction), also converges to the reference's optimum, but
    measured on the shipped twin it took 4 corrections per reference and
    wandered by 1–3 % between them (the cheap model's curvature differs):
    20 minutes against the few of this loop.  Returns the result dict of
    :func:`fit` with ``levels``: per reference its spacing, estimate,
    iterations, whether it settled, and its runs and their wall time."""
    t0 = time.perf_counter()
    problem.correction = _zero_correction(problem)
    res = _fit_lm(problem, problem.z0(init), inner_iter, 0.0, lambda *a: None, time.perf_counter(), lm_tol=1e-5)
    th = res["theta"]
    log("plain fit of the model: " + " ".join(f"{n}={th[n]:.5g}" for n in problem.names)
        + f"  ({res['iterations']} LM iterations)")
    levels = [{"spacing_mm": None, "theta": dict(th), "outer": [], "settled": True, "reference_runs": 0,
               "reference_wall_s": 0.0}]
    info, prev = None, None
    for k, ref in enumerate(references):
        # the coarser references are cheap: central differences from the start, and room to walk the valley
        # (measured, twin truth Σ 1.0 GPa from the plain fit's 0.2: 12 iterations at 0.025 mm); the finest
        # starts near its optimum and takes forward differences until they stop (_reference_lm)
        last = k == len(references) - 1
        th, info = _reference_lm(problem, ref, th, max_outer if last else 3 * max_outer, fd_step, log, prev=prev,
                                 central=not last)
        prev = dict(th)
        levels.append({"spacing_mm": ref.spacing_mm, "theta": dict(th), "outer": info["history"],
                       "settled": info["settled"], "last_step": info["last_step"], "reference_runs": ref.n_runs,
                       "reference_wall_s": round(ref.wall_s, 2)})
    if references:
        full = {**problem.fixed, **th}
        problem.correction, gap = _first_order_correction(problem, references[-1], full, fd_step)
        levels[-1]["correction_rms_GPa"] = gap
    res = dict(res)
    res["theta"] = th
    res["levels"] = levels
    res["wall_s"] = time.perf_counter() - t0
    if references:
        res["loss"] = info["cost_GPa2"] / float(np.max(np.abs(problem.y_meas))) ** 2
        res["history"] = res["history"] + [h for lv in levels[1:] for h in lv["outer"]]
        res["iterations"] = len(res["history"])
        if not levels[-1]["settled"]:
            res["converged"] = False
            res["reason"] = (f"max-iter reached: {max_outer} iteration{'' if max_outer == 1 else 's'} of the fit of "
                             f"the hard model at {levels[-1]['spacing_mm']:g} mm without settling")
        else:
            res["converged"] = True
            res["reason"] = f"settled on the hard model at {levels[-1]['spacing_mm']:g} mm"
    return res


def discretisation_spread(levels, names):
    """The change of each fitted parameter between the last two reference
    spacings (``None`` with one level): the estimate of what the finest
    reference still owes the converged scheme, taken as its error (it is
    an upper bound when the fitted values converge at least at first order
    in the spacing; measured on Panov 1-D: Σ moved −12 % from the 0.05 to
    the 0.025 mm model and +4.4 % from 0.0125 to 0.025 mm)."""
    levels = [lv for lv in levels if lv["spacing_mm"] is not None]
    if len(levels) < 2:
        return None
    a, b = levels[-2]["theta"], levels[-1]["theta"]
    return {n: abs(b[n] - a[n]) for n in names}


def settling(levels, names):
    """The last accepted step of the fit of the finest reference, in
    physical units (``None`` without a reference): how far the estimate may
    still be from the hard model's optimum, counted in the error bar."""
    last = [lv for lv in levels if lv["spacing_mm"] is not None]
    if not last:
        return None
    return {n: float(last[-1]["last_step"][n]) for n in names}


def uncertainty(problem: Fit, th: dict):
    """Laplace (Gauss–Newton) standard errors and correlation at ``th``:
    the Jacobian of the residuals by forward mode (one tangent per
    parameter — cheaper than reverse mode for 3 parameters).

    After :func:`fit_corrected` the corrected model has the reference's
    value and derivatives at the last correction's point, so these are the
    reference's error bars (the fit model's own sensitivities differ —
    measured 0.0045 against 0.0032 GPa RMS per 5 % of Σ at 0.05 and
    0.0125 mm — and would make them too narrow)."""
    names = problem.names
    corr = problem.correction
    # the fit's own compiled residual-and-Jacobian program (in the unconstrained z), the chain rule
    # back to the physical parameters: no second compilation of the model's forward mode
    z = problem.z0(th)
    dth = np.array([float(jax.grad(functools.partial(_from_z, n))(z[k])) for k, n in enumerate(names)])
    if np.all(np.isfinite(dth) & (dth != 0)):
        rj, _ = _lm_functions(problem, corr)
        r, J, over = rj(z)
        _check(over)
        return laplace(np.asarray(J) / dth, np.asarray(r), names)
    base = dict(problem.fixed)  # a parameter on its bound (dθ/dz = 0): the Jacobian in θ itself

    def r_of(vec):
        t = dict(base)
        for k, n in enumerate(names):
            t[n] = vec[k]
        return problem.residuals(t, corr)

    x = jnp.asarray([th[n] for n in names])
    return laplace(np.array(jax.jacfwd(r_of)(x)), np.asarray(r_of(x)), names)


def landscape(problem: Fit, th: dict, n: int = 8, span=(0.5, 2.0)):
    """Loss on an ``n × n`` grid of (Σ, D_crit) around ``th`` (log-spaced by
    ``span``), the time shift and the rest at ``th``; one vmapped batch."""
    s = th["spall_strength"] * np.geomspace(span[0], span[1], n)
    d = th["d_crit"] * np.geomspace(span[0], span[1], n)
    S, Dg = np.meshgrid(s, d, indexing="ij")

    def one(sv, dv):
        t = dict(th)
        t.update(spall_strength=sv, d_crit=dv)
        return problem.loss_theta(t)

    L, over = jax.jit(jax.vmap(one))(jnp.asarray(S.ravel()), jnp.asarray(Dg.ravel()))
    _check(over)
    problem.n_forward += n * n
    return s, d, np.asarray(L).reshape(n, n)


def acoustic_estimate(problem: Fit, th: dict):
    """The window-corrected acoustic spall estimate from the *measured*
    stress gauge: see :func:`calibration.acoustic.spall_strength_from_window_stress`."""
    from jaxsph.materials import LIBRARY

    from .acoustic import spall_strength_from_window_stress

    t, y = problem.t_meas, problem.y_meas
    w = (t >= problem.window[0]) & (t <= problem.window[1] + 0.5)
    tw, yw = t[w], y[w]
    # a 0.05 µs moving average first: the rules below must not fire on noise
    nav = max(1, int(round(0.05 / max(np.median(np.diff(tw)), 1e-12))))
    ys = np.convolve(yw, np.ones(nav) / nav, mode="same")
    k = int(np.argmax(ys))
    peak = float(np.median(ys[ys >= 0.95 * ys[k]]))  # plateau
    # pull-back minimum: after the trace falls below 90 % of the plateau, the
    # lowest point before it rises by 10 % of the plateau again (the reload)
    k0 = k + int(np.argmax(ys[k:] < 0.9 * peak))
    run_min = np.minimum.accumulate(ys[k0:])
    rise = np.nonzero(ys[k0:] >= run_min + 0.1 * peak)[0]
    stop = k0 + (rise[0] if len(rise) else len(ys) - k0)
    y_min = float(np.min(ys[k0:max(stop, k0 + 1)]))
    cu, pm = LIBRARY["ofhc_copper"], LIBRARY["pmma"]
    est = spall_strength_from_window_stress(peak, y_min, cu["rho0"], cu["C"] / 1e3, pm["rho0"], pm["C"] / 1e3)
    return {"sigma_peak_GPa": peak, "sigma_min_GPa": y_min, "spall_strength_acoustic_GPa": float(est),
            "note": "bulk sound speeds C of the EOS table; linear acoustics (see calibration.acoustic)"}


def _plots(out, problem, res0_y, fit_y, shift0, shift, land):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .loss import cubic_hermite

    tm = problem.t_model
    fig, ax = plt.subplots(figsize=(7.5, 4.2))
    ax.plot(problem.t_meas, problem.y_meas, ".", ms=1.5, color="0.6", label="data")
    for y, sh, lab in ((res0_y, shift0, "initial"), (fit_y, shift, "fitted")):
        ax.plot(problem.t_meas, np.asarray(cubic_hermite(jnp.asarray(problem.t_meas) + sh, tm, y)), lw=1.3, label=lab)
    for w in problem.window:
        ax.axvline(w, color="k", ls=":", lw=0.8)
    ax.set_xlabel("time of the measured trace (µs)")
    ax.set_ylabel("pmma_3 stress (GPa)")
    ax.set_xlim(problem.window[0] - 0.5, problem.window[1] + 0.5)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    save_figure(fig, os.path.join(out, "fit.png"), dpi=120)
    plt.close(fig)
    if land is not None:
        s, d, L = land
        fig, ax = plt.subplots(figsize=(5.5, 4.5))
        cs = ax.contourf(s, d * 1e4, np.log10(L.T), levels=20)
        fig.colorbar(cs, label="log10 loss")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("spall strength Σ (GPa)")
        ax.set_ylabel("D_crit (µm)")
        fig.tight_layout()
        save_figure(fig, os.path.join(out, "landscape.png"), dpi=120)
        plt.close(fig)


def initial_shift(t_model, y_model, t_meas, y_meas, frac=0.2):
    """Start value of ``t_shift`` (µs): the shift that puts the model's arrival
    on the measured one, both taken where the stress first reaches ``frac`` of
    the measured peak (:func:`calibration.loss.arrival_time`).  The arrival
    comes before ``t_split`` and does not depend on Σ or D_crit, so this is
    data, not a guess; a shift of 0 instead leaves the rise hundreds of ns
    apart and the first steps of a fit then move Σ and D_crit to make up
    for it (measured: LM to Σ = 0.2 GPa, its bound, in 3 iterations).
    Returns ``(shift or None, description)``."""
    level = frac * float(np.max(y_meas))
    ta_model, ta_meas = arrival_time(t_model, y_model, level), arrival_time(t_meas, y_meas, level)
    if ta_model is None or ta_meas is None:
        return None, "default (no arrival in the model before t_split or in the trace)"
    lo, hi = BOUNDS["t_shift"]
    shift = float(np.clip(ta_model - ta_meas, lo + 1e-3, hi - 1e-3))
    return shift, f"arrival-aligned (model {ta_model:.4f} us, measured {ta_meas:.4f} us)"


def expected_plateau_GPa(cfg) -> float:
    """Window stress (GPa) of the pulse's plateau expected for the impact of
    ``cfg`` by linear acoustics: flyer impedance ``Z_f`` at ``flyer.velocity``
    on a target ``Z_t``, transmitted into a window ``Z_w``,
    ``σ_w = 2 Z_w / (Z_t + Z_w) · Z_f Z_t v / (Z_f + Z_t)`` (``Z = ρ0 C``, the
    bulk sound speed).  A yardstick for "is there a signal" only: for the
    Panov shot it gives 0.73 GPa where the shock run's plateau is about 1.0 GPa."""
    mats = cfg["materials"]

    def z(part):
        m = mats[cfg[part]["material"]]
        return impedance(m["rho0"], m["C"] / 1e3)

    zf, zt, zw = z("flyer"), z("target"), z("window")
    v = float(cfg["flyer"]["velocity"])  # m/s
    return float(2 * zw / (zt + zw) * zf * zt * v / (zf + zt) / 1e9)


#: the fracture law the fit's model runs by default — copper's, from its material entry
#: (``[fracture.cochran-banner-nonlocal]`` of ``jaxsph/materials/data/ofhc_copper.toml``), spelled out for
#: the benchmarks that set it on other configurations; a test keeps the two equal
DEFAULT_LAW = (("damage.model", "cochran-banner-nonlocal"), ("damage.growth", "traction"),
               ("damage.softening", "stress"), ("damage.length", "1.0 mm"), ("damage.overstress", 0.5))


def _model_config(dim=1, spacing_mm=0.05, damage_model=None, width=None, softening=None, settings=()):
    """The Panov config of the fit's model: ``damage_model`` (default: the
    target material's law, :data:`DEFAULT_LAW`; another law takes its
    parameters from the material's table for it), then ``settings``
    (``--set`` pairs, any key of the Panov schema)."""
    cfg = api.config_for("panov", dim=dim, sph__spacing=f"{spacing_mm} mm")
    if damage_model is not None:
        cfg = api.set_config(cfg, "damage.model", damage_model)
    if damage_model == "cochran-banner-thesis":
        cfg = api.set_config(cfg, "damage.area", "interaction")
    if width is not None:
        cfg = api.set_config(cfg, "damage.width", width)
    if softening is not None:
        cfg = api.set_config(cfg, "damage.softening", softening)
    for k, v in settings:
        cfg = api.set_config(cfg, k, v)
    return cfg


def parse_settings(items) -> list:
    """``["damage.length=0.5 mm", ...]`` -> ``[(key, value)]``; one-line
    ``ValueError`` on an item without ``=``.  The keys are checked by the
    config (an unknown key, a bad unit or value is a ``ConfigError``)."""
    out = []
    for kv in items or ():
        k, sep, v = kv.partition("=")
        if not sep or not k.strip():
            raise ValueError(f"--set {kv!r}: expected KEY=VALUE (a key of `jaxsph show panov`)")
        out.append((k.strip(), v.strip()))
    return out


def parse_references(text) -> tuple:
    """``"0.025,0.0125"`` -> ``(0.025, 0.0125)``; ``"none"`` or ``""`` -> ``()``."""
    if text is None or str(text).strip().lower() in ("", "none"):
        return ()
    try:
        vals = tuple(float(x) for x in str(text).split(",") if x.strip())
    except ValueError:
        raise ValueError(f"--reference {text!r}: expected spacings in mm, e.g. 0.025,0.0125, or none") from None
    if not all(math.isfinite(v) and v > 0 for v in vals):
        raise ValueError(f"--reference {text!r}: spacings must be positive")
    return vals


def check_options(params=("spall_strength", "d_crit", "t_shift"), window_after=None, max_iter=30, landscape_n=8):
    """One-line ``ValueError`` on an option the fit cannot use (before any work)."""
    if window_after is not None and not (0.0 < window_after < 20.0):
        raise ValueError(f"--window-after = {window_after} us: expected a time after the arrival in (0, 20) us")
    for p in params:
        if p not in BOUNDS:
            raise ValueError(f"unknown parameter {p!r}; fit one of {', '.join(BOUNDS)}")
    if not params:
        raise ValueError(f"--params is empty; fit one or more of {', '.join(BOUNDS)}")
    if not max_iter >= 1:
        raise ValueError(f"--max-iter = {max_iter}: expected at least 1")
    if not landscape_n >= 0:
        raise ValueError(f"--landscape = {landscape_n}: expected 0 (none) or a grid size")


def prepare_trace(trace_path, cfg, *, column=None, window_after=None, t_split=3.5):
    """Load and check a measured trace for a fit of the model ``cfg``, before
    any simulation: :func:`calibration.traces.load_trace` (readable, the
    columns, finite, ``MIN_SAMPLES`` rows, time strictly increasing, units),
    then a signal of at least ``MIN_SIGNAL_FRACTION`` of
    :func:`expected_plateau_GPa`, the arrival in the measured-time range the
    model's (before ``t_split``) can be shifted onto within ``BOUNDS["t_shift"]``,
    and the fit window inside the trace with ``MIN_WINDOW_SAMPLES`` samples.
    Returns ``(trace, window, arrival_us)``; raises :class:`TraceError`."""
    path = os.fspath(trace_path)
    if not os.path.exists(path):
        raise TraceError(f"--trace {path!r}: no such file")
    tr = load_trace(path, column=column)
    lo, hi = BOUNDS["t_shift"]  # t_model = t_meas + t_shift, the model's arrival in (0, t_split)
    ta = check_signal_and_arrival(tr, expected_plateau_GPa(cfg), (-hi, t_split - lo))
    window = default_window(tr.time_us, tr.stress_GPa, **({} if window_after is None else {"after_us": window_after}))
    window = tuple(float(w) for w in window)
    check_window(tr, window)
    return tr, window, ta


def at_bounds(theta: dict, names, frac: float = BOUND_FRACTION) -> dict:
    """The fitted parameters within ``frac`` of their bound range (log range
    for Σ and D_crit) from a bound: ``{name: {"bound", "limit", "value", "unit"}}``."""
    out = {}
    for n in names:
        lo, hi = BOUNDS[n]
        v = float(theta[n])
        if n == "t_shift":
            s = (v - lo) / (hi - lo)
        else:
            s = (math.log(v) - math.log(lo)) / (math.log(hi) - math.log(lo)) if v > 0 else 0.0
        if s <= frac or s >= 1 - frac:
            side, lim = ("lower", lo) if s <= frac else ("upper", hi)
            out[n] = {"bound": side, "limit": lim, "value": v, "unit": UNITS[n]}
    return out


def outcome(res: dict, unc, names, unc_error=None) -> dict:
    """Whether a fit converged, and why (not): the optimiser's stop
    (``res["converged"]``, ``res["reason"]``), no parameter at its bound
    (:func:`at_bounds`), and finite error bars (``unc`` from
    :func:`uncertainty`, or None with ``unc_error`` the reason).  Returns
    ``{"converged", "reason", "at_bounds", "stderr_available": {name: bool},
    "stderr_note"}``."""
    converged = bool(res["converged"])
    reasons = [res["reason"]]
    bounds = at_bounds(res["theta"], names)
    if bounds:
        converged = False
        reasons.append(", ".join(f"{n} at its {b['bound']} bound {b['limit']:g} {b['unit']}"
                                 for n, b in bounds.items()))
    if unc is None:
        ok = {n: False for n in names}
        note = f"not available: {unc_error}"
    else:
        ok = {n: bool(np.isfinite(unc["stderr"][i])) for i, n in enumerate(names)}
        note = None
        if not all(ok.values()):
            note = "not available: " + (unc.get("warning") or "non-finite Gauss-Newton covariance")
    if not all(ok.values()):
        converged = False
        reasons.append(f"error bars of {', '.join(n for n in names if not ok[n])} {note}")
    return {"converged": converged, "reason": "; ".join(reasons), "at_bounds": bounds, "stderr_available": ok,
            "stderr_note": note}


def _json_safe(x):
    """Non-finite floats -> None (JSON has no inf/NaN), numpy scalars -> Python."""
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, np.ndarray):
        return _json_safe(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


#: the reference spacings (mm) of the default fit: the hard model at 0.025 mm, then at 0.0125 mm, fitted
#: from the differentiable model's plain fit at 0.1 mm (docs/calibration.md: the 0.05 mm model fits the
#: 0.025 mm twin only to three times its noise, and its fitted Σ lies tens of per cent away)
DEFAULT_REFERENCES = (0.025, 0.0125)
#: the differentiable model's spacing (mm) of the default fit
DEFAULT_SPACING = 0.1


def run_fit(trace_path, out, *, dim=1, params=("spall_strength", "d_crit", "t_shift"), init=None,
            spacing_mm=DEFAULT_SPACING, optimizer="lm", max_iter=30, landscape_n=0, column=None, width=None,
            t_split=3.5, damage_model=None, window_after=None, softening=None, settings=(),
            references=DEFAULT_REFERENCES, max_outer=8, posterior=None, nuts_samples=200, nuts_chains=4,
            log=print):
    """The whole command: check the trace, fit, uncertainty, landscape, plots,
    fit.json (enables JAX's float64).  Returns fit.json's dict, with
    ``converged`` and ``reason`` (see :func:`outcome`).

    ``references`` (mm, coarse to fine; ``()`` for none): the fit is
    defect-corrected to the hard model at these spacings
    (:func:`fit_corrected`, Levenberg–Marquardt), the error bars take the
    reference's Jacobian and add the change between the last two
    references (:func:`discretisation_spread`) in quadrature.  Without
    references the model at ``spacing_mm`` is fitted as it is, by
    ``optimizer``."""
    require_float64("calibration.fit_spall.run_fit")
    t_start = time.perf_counter()
    params = list(params)
    check_options(params, window_after, max_iter, landscape_n)
    references = tuple(float(r) for r in references)
    if any(r >= spacing_mm for r in references):
        raise ValueError(f"reference spacings {references} mm must be finer than the fit's {spacing_mm} mm")
    shift_given = "t_shift" in (init or {})
    init = {**DEFAULT_INIT, **(init or {})}
    cfg = _model_config(dim, spacing_mm, damage_model, width, softening, settings)
    tr, window, ta_meas = prepare_trace(trace_path, cfg, column=column, window_after=window_after, t_split=t_split)
    t_end = float(window[1]) + BOUNDS["t_shift"][1] + 0.1
    model = SpallModel(cfg, t_split=t_split, t_end=t_end)
    if "t_shift" in params:  # the exact form of prepare_trace's arrival check, now that the model's is known
        ta_model = arrival_time(model.t_pre, model.y_pre, 0.2 * float(np.max(tr.stress_GPa)))
        lo, hi = BOUNDS["t_shift"]
        if ta_model is not None and not lo <= ta_model - ta_meas <= hi:
            raise TraceError(f"{tr.source}: the measured arrival at {ta_meas:.4f} us needs a time shift of "
                             f"{ta_model - ta_meas:.4f} us to meet the model's ({ta_model:.4f} us), outside the "
                             f"t_shift bounds {lo:g}..{hi:g} us; put the trace's time zero near the impact")
    shift_init = "given" if shift_given else "default"
    if not shift_given and "t_shift" in params:
        shift, shift_init = initial_shift(model.t_pre, model.y_pre, tr.time_us, tr.stress_GPa)
        if shift is not None:
            init["t_shift"] = shift
        log(f"initial t_shift = {init['t_shift']:.4f} us: {shift_init}")
    fixed = {k: init[k] for k in ("spall_strength", "d_crit", "t_shift") if k not in params}
    problem = Fit(model, tr.time_us, tr.stress_GPa, params, fixed=fixed, window=window)
    log(f"fitting {', '.join(params)} to {tr.source} ({len(tr.time_us)} samples, window "
        f"{problem.window[0]:.3f}-{problem.window[1]:.3f} us); model {dim}-D, spacing {spacing_mm} mm")
    refs = [HardReference(cfg, r, t_end + 0.05, t_split=t_split) for r in references]
    if refs:
        log(f"fitting the hard model at {', '.join(f'{r:g}' for r in references)} mm, from a plain fit of the "
            f"differentiable model at {spacing_mm:g} mm")
        res = fit_corrected(problem, init, refs, max_outer=min(max_outer, max_iter), inner_iter=max_iter, log=log)
    else:
        res = fit(problem, init, optimizer=optimizer, max_iter=max_iter, log=log)
    th = res["theta"]
    names = problem.names
    try:
        unc, unc_error = uncertainty(problem, th), None
    except ValueError as e:  # non-finite Jacobian or residuals at the end point
        unc, unc_error = None, str(e)
    oc = outcome(res, unc, names, unc_error)
    disc = discretisation_spread(res.get("levels", []), names)
    land = landscape(problem, th, n=landscape_n) if landscape_n else None
    y0 = model.trace({k: v for k, v in init.items() if k in PARAM_PATHS})
    mp1 = {k: v for k, v in th.items() if k in PARAM_PATHS}
    y1 = problem.corrected(model.trace(mp1), mp1, problem.correction)
    os.makedirs(out, exist_ok=True)
    try:
        _plots(out, problem, np.asarray(y0), np.asarray(y1), init["t_shift"], th.get("t_shift", 0.0), land)
    except ValueError as e:  # e.g. a landscape without one finite loss: fit.json is still written
        log(f"plots not written: {e}")
    stderr = {k: (float(unc["stderr"][i]) if oc["stderr_available"][k] else None) for i, k in enumerate(names)}
    settle = settling(res.get("levels", []), names)
    total = {k: (None if stderr[k] is None else
                 math.sqrt(stderr[k] ** 2 + (disc[k] ** 2 if disc else 0.0) + (settle[k] ** 2 if settle else 0.0)))
             for k in names}
    try:
        acoustic = acoustic_estimate(problem, th)
    except ValueError as e:
        acoustic = {"note": f"not available: {e}"}
    out_json = {
        "converged": oc["converged"], "reason": oc["reason"], "at_bounds": oc["at_bounds"],
        "trace": tr.source, "trace_header": tr.meta,
        "model": {"dim": dim, "spacing_mm": spacing_mm, "t_split_us": model.t_split, "dt_us": model.dt,
                  "damage_model": api.resolve_config(cfg)["damage.model"], "smooth_width": float(model.sim.params.damage.width),
                  "settings": {k: v for k, v in settings},
                  "references_mm": list(references),
                  "meaning": (f"the hard model at {references[-1]:g} mm (defect-corrected fit)" if references
                              else f"the differentiable model at {spacing_mm:g} mm as it is")},
        "levels": res.get("levels", []),
        "window_us": list(problem.window),
        "optimizer": optimizer, "iterations": res["iterations"], "max_iter": max_iter,
        "optimizer_stop": res["reason"],
        "forward_evaluations": problem.n_forward, "gradient_evaluations": problem.n_grad,
        "wall_s": round(time.perf_counter() - t_start, 2), "fit_wall_s": round(res["wall_s"], 2),
        "initial": {k: {"value": init[k], "unit": UNITS[k]} for k in names},
        "initial_t_shift": shift_init,
        "fitted": {k: {"value": th[k], "unit": UNITS[k], "stderr": total[k], "stderr_statistical": stderr[k],
                       "discretisation": None if disc is None else disc[k],
                       "settling": None if settle is None else settle[k],
                       **({} if stderr[k] is not None else {"stderr_note": oc["stderr_note"]})} for k in names},
        "fixed": {k: {"value": v, "unit": UNITS[k]} for k, v in fixed.items()},
        "loss": res["loss"],
        "history": res["history"],
        "acoustic_cross_check": acoustic,
    }
    if unc is not None:
        out_json["correlation"] = {"names": names, "matrix": np.asarray(unc["corr"]).tolist()}
        out_json["laplace"] = {"s2_GPa2": float(unc["s2"]), "dof": int(unc["dof"]), "cond": float(unc["cond"]),
                               "ill_conditioned": bool(unc["ill_conditioned"]), "warning": unc["warning"]}
    if land is not None:
        out_json["landscape"] = {"spall_strength_GPa": land[0].tolist(), "d_crit_cm": land[1].tolist(),
                                 "loss": land[2].tolist()}
    out_json = _json_safe(out_json)
    text = json.dumps(out_json, indent=2, allow_nan=False)
    with atomic_write(os.path.join(out, "fit.json")) as f:
        f.write(text)

    def pm(k):
        return f"± {total[k]:.2g}" if total[k] is not None else "(error bar n/a)"

    log("fitted: " + ", ".join(f"{k} = {th[k]:.5g} {pm(k)} {UNITS[k]}" for k in names)
        + f"; {res['iterations']} iterations, {problem.n_forward} forward / {problem.n_grad} gradient evaluations,"
        f" {out_json['wall_s']} s; wrote {out}/")
    if posterior == "nuts":  # through the problem as fitted: with a reference, the corrected model
        from .posterior import sample_fit, write_outputs

        t_post = time.perf_counter()
        post = sample_fit(problem, th, n_samples=nuts_samples, n_chains=nuts_chains, n_warmup=nuts_samples, log=log)
        write_outputs(post, out, {"trace": tr.source, "start": th, "model": out_json["model"],
                                  "window_us": list(problem.window), "wall_s": round(time.perf_counter() - t_post, 2)})
        log(f"wrote {out}/posterior.json, corner.png")
    if oc["converged"]:
        log(f"converged: {oc['reason']}")
    else:
        log(f"NOT converged: {oc['reason']} — the values are not a fitted optimum and their error bars "
            "are not to be trusted")
    return out_json


def main(argv=None, prog="python -m calibration.fit_spall"):
    """Command line entry (also ``jaxsph fit``, with ``prog`` its name);
    enables JAX's float64 (the model runs in float64), not at import.
    Exit status 0 after a fit (its last line and ``fit.json`` say whether it
    converged), 2 with one ``error: ...`` line on bad input (checked before
    any simulation) or a fit that cannot go on, 130 on an interrupt."""
    ap = argparse.ArgumentParser(prog=prog, description=__doc__.split("\n\n")[0])
    ap.add_argument("--trace", required=True,
                    help="measured trace: CSV time_us,stress_GPa | HDF5 | jaxsph gauges.csv/result.h5 (required)")
    ap.add_argument("--column", default=None,
                    help="gauge column of a jaxsph gauges.csv / result.h5 (default: a stress column, else pmma_3, "
                         "else the only stress gauge)")
    ap.add_argument("--dim", type=int, default=1, choices=(1, 2, 3), help="model dimension (default: 1)")
    ap.add_argument("--params", default="spall_strength,d_crit,t_shift",
                    help="parameters to fit, comma list (default: spall_strength,d_crit,t_shift)")
    ap.add_argument("--init", default="", help="e.g. spall_strength=0.8,d_crit=0.012,t_shift=0 (default: Σ 0.8 GPa, "
                    "D_crit 0.012 cm, the shift from the arrival)")
    ap.add_argument("--spacing", type=float, default=DEFAULT_SPACING,
                    help="spacing (mm) of the differentiable model (default: %(default)s)")
    ap.add_argument("--reference", default=",".join(f"{r:g}" for r in DEFAULT_REFERENCES),
                    help="spacings (mm, coarse to fine) of the hard model the fit is defect-corrected to, or 'none' "
                    "for a plain fit of the model at --spacing (default: %(default)s)")
    ap.add_argument("--optimizer", default="lm", choices=("lbfgs", "adam", "lm"),
                    help="optimiser of a plain fit (--reference none; default: lm); a corrected fit uses lm")
    ap.add_argument("--max-iter", type=int, default=30, help="optimiser iterations at most (default: 30)")
    ap.add_argument("--damage", default=None, help="damage law of the model (default: the nonlocal law, "
                    "cochran-banner-nonlocal with its settings; cochran-banner = the old law)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="any key of the Panov config for the model and its references, e.g. "
                    "--set damage.length=0.5mm (repeatable)")
    ap.add_argument("--width", type=float, default=None,
                    help="relative width of the differentiable mode (default: damage.width = 0.02)")
    ap.add_argument("--softening", default=None, choices=("connectivity", "stress", "reference"),
                    help="damage.softening of the model (default: the Panov problem's)")
    ap.add_argument("--window-after", type=float, default=None,
                    help="window end after the measured arrival, µs (default: calibration.loss.default_window)")
    ap.add_argument("--landscape", type=int, default=0, help="landscape grid size n (n × n; 0 = none; default: 0)")
    ap.add_argument("--posterior", choices=("nuts",), default=None, help="after the fit, sample the posterior by "
                    "NUTS through the (corrected) model (calibration.posterior): posterior.json, corner.png")
    ap.add_argument("--nuts-samples", type=int, default=200, help="NUTS draws per chain (default 200)")
    ap.add_argument("--nuts-chains", type=int, default=4, help="NUTS chains (default 4)")
    ap.add_argument("--out", required=True, help="output directory: fit.json, fit.png, landscape.png (required)")
    ap.add_argument("--force", action="store_true", help="overwrite an earlier fit in --out (fit.json, fit.png, "
                    "landscape.png; default: refuse)")
    a = ap.parse_args(argv)
    from jaxsph.precision import PrecisionError

    params = [p.strip() for p in a.params.split(",") if p.strip()]
    out_existed = os.path.exists(a.out)
    try:
        # every input checked, and --out opened, before the (minutes-long) fit starts
        init = parse_init(a.init)
        settings = parse_settings(a.set)
        references = parse_references(a.reference)
        check_options(params, a.window_after, a.max_iter, a.landscape)
        if a.posterior:
            __import__("calibration.posterior").posterior.check_options(a.nuts_samples, a.nuts_chains)
        with owned(a.out, [prog] + list(argv or sys.argv[1:])):  # one fit (or run) at a time in --out
            check_out(a.out, a.force)
            require_float64("calibration.fit_spall")
            cfg = _model_config(a.dim, a.spacing, a.damage, a.width, a.softening, settings)
            api.resolve_config(cfg)  # every --set key and value checked before the fit
            prepare_trace(a.trace, cfg, column=a.column, window_after=a.window_after)
            if a.force:  # nothing of the earlier fit is left beside the new one (e.g. landscape.png with --landscape 0)
                for f in FIT_OUTPUTS:
                    if os.path.exists(os.path.join(a.out, f)):
                        os.remove(os.path.join(a.out, f))
            run_fit(a.trace, a.out, dim=a.dim, params=params,
                    init=init, spacing_mm=a.spacing, optimizer=a.optimizer, max_iter=a.max_iter,
                    landscape_n=a.landscape, column=a.column, damage_model=a.damage, width=a.width,
                    window_after=a.window_after, softening=a.softening, settings=settings, references=references,
                    posterior=a.posterior, nuts_samples=a.nuts_samples, nuts_chains=a.nuts_chains)
    except (TraceError, CalibrationError, ValueError, OSError, PrecisionError, ConfigError) as e:
        _drop_if_created(a.out, out_existed)
        print(f"error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        _drop_if_created(a.out, out_existed)
        print("error: interrupted; no fit.json written", file=sys.stderr)
        return 130
    return 0


def _drop_if_created(out, existed):
    """Remove ``out`` if this command created it and left it empty."""
    if not existed and os.path.isdir(out) and not os.listdir(out):
        os.rmdir(out)


FIT_OUTPUTS = ("fit.json", "fit.png", "landscape.png")


def parse_init(text: str) -> dict:
    """``"spall_strength=0.8,d_crit=0.012"`` -> ``{name: float}``; one-line
    ``ValueError`` on a malformed item, an unknown name or a non-finite value."""
    init = {}
    for kv in filter(None, (x.strip() for x in text.split(","))):
        k, sep, v = kv.partition("=")
        k = k.strip()
        if not sep or not k:
            raise ValueError(f"--init {kv!r}: expected NAME=VALUE (names: {', '.join(BOUNDS)})")
        if k not in BOUNDS:
            raise ValueError(f"--init {k}: unknown parameter; known: {', '.join(BOUNDS)}")
        try:
            x = float(v)
        except ValueError:
            raise ValueError(f"--init {kv!r}: {v.strip()!r} is not a number (in {UNITS[k]})") from None
        if not math.isfinite(x):
            raise ValueError(f"--init {kv!r}: not a finite number")
        init[k] = x
    return init


def check_out(out: str, force: bool = False):
    """Refuse an ``out`` that is a file, cannot be written, or holds an
    earlier fit (unless ``force``); create it."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise ValueError(f"--out {out!r} is a file")
    old = [f for f in FIT_OUTPUTS if os.path.exists(os.path.join(out, f))]
    if old and not force:
        raise ValueError(f"--out {out!r} holds an earlier fit ({', '.join(old)}); use --force to overwrite")
    try:
        make_writable_dir(out)
    except OSError as e:
        raise ValueError(f"--out {out!r}: cannot write there ({e.strerror})") from None


if __name__ == "__main__":
    sys.exit(main())
