"""Trace misfit: a smooth interpolant of the model trace and a windowed loss.

The experiment's time zero is unknown (theory §8, Panov case), so a model trace
is compared with a measured one after a time shift, with the convention

    t_model = t_meas + t_shift            (both in µs)

i.e. the measured sample at ``t_meas`` is compared with the model at
``t_meas + t_shift``.  The model trace is sampled on the run's uniform output
grid and evaluated off-grid with a C¹ cubic Hermite interpolant, so the loss is
continuously differentiable in ``t_shift`` and in the model values (and hence
in any parameter the model trace depends on).  Everything here is pure
``jax.numpy`` and works under ``jax.grad``/``jax.jit`` in float64.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["arrival_time", "cubic_hermite", "default_window", "trace_loss", "trace_residuals"]

_UNIFORM_RTOL = 1e-3  # gauges.csv writes time with 6 decimals (1e-6 µs)


def _concrete(x):
    """``x`` as a numpy array, or None when it is a tracer."""
    if isinstance(x, jax.core.Tracer):
        return None
    return np.asarray(x)


def cubic_hermite(t_query, t_grid, y_grid):
    """C¹ cubic Hermite (Catmull–Rom) interpolation on a uniform grid.

    Slopes are central differences at interior nodes and second-order
    one-sided differences at the two end nodes, so the interpolant reproduces
    any quadratic exactly.  Queries outside ``[t_grid[0], t_grid[-1]]`` take
    the end values (zero derivative there: the interpolant is only C⁰ at the
    two ends).

    Parameters
    ----------
    t_query : array_like [...]
        Where to evaluate (same unit as ``t_grid``).
    t_grid : array_like [n], n ≥ 3
        Uniform, increasing sample times; only its ends set the spacing.
        Non-uniformity beyond 1e-3 of the spacing is an error (checked when
        ``t_grid`` is concrete).
    y_grid : array_like [n]
        Sample values.

    Returns
    -------
    jax.Array [...]
        Interpolated values; differentiable in ``t_query`` and ``y_grid``.
    """
    t_grid = jnp.asarray(t_grid)
    y = jnp.asarray(y_grid)
    n = y.shape[0]
    if y.ndim != 1 or t_grid.shape != (n,) or n < 3:
        raise ValueError(f"t_grid {t_grid.shape} and y_grid {y.shape} must be 1-D, equal, n >= 3")
    tg = _concrete(t_grid)
    if tg is not None:
        h = (tg[-1] - tg[0]) / (n - 1)
        dev = np.max(np.abs(tg - (tg[0] + h * np.arange(n))))
        if not h > 0 or dev > _UNIFORM_RTOL * h:
            raise ValueError(f"t_grid is not uniform and increasing (spacing {h:.6g}, "
                             f"largest deviation {dev:.3g})")
    return _hermite(jnp.asarray(t_query), t_grid, y)


@jax.jit
def _hermite(t_query, t_grid, y):
    n = y.shape[0]
    t0 = t_grid[0]
    h = (t_grid[-1] - t0) / (n - 1)
    # slopes per grid step
    m = jnp.concatenate([
        0.5 * (-3.0 * y[:1] + 4.0 * y[1:2] - y[2:3]),
        0.5 * (y[2:] - y[:-2]),
        0.5 * (3.0 * y[-1:] - 4.0 * y[-2:-1] + y[-3:-2]),
    ])
    x = jnp.clip((t_query - t0) / h, 0.0, n - 1.0)
    k = jnp.clip(jnp.floor(x), 0, n - 2).astype(jnp.int32)
    s = x - k.astype(x.dtype)
    s2, s3 = s * s, s * s * s
    h00 = 2.0 * s3 - 3.0 * s2 + 1.0
    h10 = s3 - 2.0 * s2 + s
    h01 = -2.0 * s3 + 3.0 * s2
    h11 = s3 - s2
    return h00 * y[k] + h10 * m[k] + h01 * y[k + 1] + h11 * m[k + 1]


def arrival_time(t, y, level):
    """First time ``y`` reaches ``level`` (linear between samples), or None if
    it never does; the arrival that :func:`default_window` also uses."""
    y = np.asarray(y, float)
    if not np.any(y >= level):
        return None
    return float(_arrival(jnp.asarray(t, float), jnp.asarray(y), level))


def _arrival(t, y, level):
    """``arrival_time`` in jax (``t[0]`` when ``y`` never reaches ``level``)."""
    k = jnp.argmax(y >= level)
    km = jnp.maximum(k - 1, 0)
    dy = jnp.where(k > 0, y[k] - y[km], 1.0)
    return jnp.where(k > 0, t[km] + (level - y[km]) * (t[k] - t[km]) / dy, t[0])


def default_window(t_meas, y_meas, *, frac=0.2, before_us=0.5, after_us=2.9):
    """The window of the initial pulse, pull-back and spall reload.

    Following the thesis' comparison of the Panov gauge over its first few µs
    (theory §8): from ``before_us`` before the first time the measured stress
    reaches ``frac`` of its maximum (linearly interpolated between samples)
    to ``after_us`` after it.

    Parameters
    ----------
    t_meas : array_like [T]
        Measured times, µs, increasing.
    y_meas : array_like [T]
        Measured stress (any unit; compression positive).
    frac : float
        Arrival level as a fraction of ``max(y_meas)`` (default 0.2).
    before_us, after_us : float
        Window start before and end after the arrival, µs (default 0.5,
        2.9).  2.9 µs takes in the pulse, the pull-back and the reload of the
        Panov trace (reload 2.9 µs after arrival in jaxsph) and stops before
        the ringing of the fragmented zone: that part of a run is chaotic —
        measured on the 1-D model, AD and central FD of a gauge functional
        agree within 3 % up to 6.0 µs run time and disagree in sign at 6.6 µs,
        where FD itself no longer converges in the step.

    Returns
    -------
    (t0, t1) : tuple of 0-d jax arrays
        Window in measured time, µs.
    """
    return _window(jnp.asarray(t_meas), jnp.asarray(y_meas), frac, before_us, after_us)


@jax.jit
def _window(t, y, frac, before_us, after_us):
    t_arr = _arrival(t, y, frac * jnp.max(y))
    return t_arr - before_us, t_arr + after_us


@functools.partial(jax.jit, static_argnames="hard")
def _weighted_mse(t_meas, r, t0, t1, taper, scale, hard):
    if hard:
        w = jnp.where((t_meas >= t0) & (t_meas <= t1), 1.0, 0.0)
    else:
        w = jax.nn.sigmoid((t_meas - t0) / taper) * jax.nn.sigmoid((t1 - t_meas) / taper)
    return jnp.sum(w * r * r) / (jnp.sum(w) * scale * scale)


def _check_window(t_meas, window):
    """Raise if a concrete window holds no concrete measured sample."""
    t = _concrete(t_meas)
    ends = [_concrete(x) for x in window]
    if t is None or any(e is None for e in ends):
        return
    t0, t1 = (float(e) for e in ends)
    if not np.any((t >= t0) & (t <= t1)):
        raise ValueError(f"window ({t0:g}, {t1:g}) µs holds no measured sample")


def trace_loss(t_model, y_model, t_meas, y_meas, t_shift, window=None, scale=None, taper=None):
    """Normalised mean squared misfit of a model trace against a measured one.

    ``L = Σ w_i (y_model(t_i + t_shift) − y_i)² / (Σ w_i · scale²)`` over the
    measured samples ``(t_i, y_i)``, with the convention
    **t_model = t_meas + t_shift** and ``y_model(·)`` the
    :func:`cubic_hermite` interpolant of the model samples.

    Parameters
    ----------
    t_model : array_like [n]
        Model output times, µs, uniform (a run's ``time``).
    y_model : array_like [n]
        Model stress, GPa (compression positive).
    t_meas, y_meas : array_like [T]
        Measured times (µs) and stress (GPa).
    t_shift : float or 0-d array
        Time shift, µs: measured time ``t`` corresponds to model time
        ``t + t_shift``.  The loss is C¹ in it.
    window : (t0, t1), optional
        Samples compared, in *measured* time, µs.  Default
        :func:`default_window` of the measurement.
    scale : float, optional
        Stress scale, GPa; the loss is divided by ``scale**2``.  Default
        ``max |y_meas|`` over the whole measured trace.
    taper : float, optional
        Width (µs) of logistic window edges, ``w = σ((t − t0)/taper) ·
        σ((t1 − t)/taper)``; None (default) is the hard window ``w = 1`` on
        ``[t0, t1]``.  Either way ``w`` depends on measured time only, so the
        loss is smooth in ``t_shift``.

    Returns
    -------
    jax.Array, 0-d
        Dimensionless loss; 0 when the shifted model matches the measurement.
    """
    t_meas = jnp.asarray(t_meas)
    y_meas = jnp.asarray(y_meas)
    if window is None:
        window = default_window(t_meas, y_meas)
    if scale is None:
        scale = jnp.max(jnp.abs(y_meas))
    _check_window(t_meas, window)
    r = cubic_hermite(t_meas + t_shift, t_model, y_model) - y_meas
    return _weighted_mse(t_meas, r, window[0], window[1], 1.0 if taper is None else taper, scale,
                         taper is None)


def trace_residuals(t_model, y_model, t_meas, y_meas, t_shift, window=None):
    """Residuals ``y_model(t_i + t_shift) − y_i`` (GPa) of the samples in the window.

    The least-squares form of :func:`trace_loss` with a hard window, for
    Gauss–Newton fits and :func:`calibration.uncertainty.laplace`:
    ``mean(r**2) / scale**2`` equals ``trace_loss(..., taper=None)``.  The
    samples are selected with numpy, so ``t_meas``, ``y_meas`` and ``window``
    must be concrete (data, not traced); the result is differentiable in
    ``y_model`` and ``t_shift``.

    Returns
    -------
    jax.Array [m]
        One residual per measured sample with ``t0 <= t_i <= t1``.
    """
    t = np.asarray(t_meas, float)
    y = np.asarray(y_meas, float)
    if window is None:
        window = default_window(t, y)
    _check_window(t, window)
    t0, t1 = (float(x) for x in window)
    sel = (t >= t0) & (t <= t1)
    return cubic_hermite(jnp.asarray(t[sel]) + t_shift, t_model, y_model) - jnp.asarray(y[sel])
