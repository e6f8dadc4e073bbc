"""Nonlocal averaging over a physical length ℓ_c and the two
models that use it: the growth law :class:`CochranBannerNonlocal`
(``damage.model = cochran-banner-nonlocal``) and the traction wrapper
:class:`NonlocalTraction` (``damage.nonlocal_traction``).

The averaging rows ``(idx [N, M], w [N, M])`` depend on the reference
positions only; they are set-up data that each model computes for itself in
``prepare(X, V0, body)`` (called once by ``builder.assemble``) and carries as
leaves (Pijaudier-Cabot & Bažant 1987): Gaussian weights
``V0_k exp(-r²/2s²)``, ``s = ℓ_c/sqrt(2π)`` (so that the 1-D marginal of the
normalised kernel is ``1/ℓ_c`` at its centre: an opening ``δ`` concentrated on
one plane averages to ``δ/ℓ_c``), cut at ``3 s``, over real particles of the
same body (ghosts are not in the rows), each row normalised to 1 (a free
surface averages over the material there is).  ``ℓ_c = 0``: the identity.

**The law.**  The Cochran–Banner rate law (:class:`~.growth.CochranBanner`)
with the void-opening rate over a fixed gauge length ``ℓ_c``
(``damage.length``, a material parameter, not the spacing)::

    ẇ_i = ℓ_c max(ē_i, 0),  ē = ℓ_c-average of e_i
    e_i = d Σ_j W0_ij V0_j (l̇/l)_ij / Σ_j W0_ij V0_j   (all reference bonds, signed; d the dimension)
    dD_ij/dt = (ẇ_ij/c̄)^{2/3} c̄ / D_crit,  ẇ_ij = ½(ẇ_i + ẇ_j)

The factor ``d`` makes ``e`` the volumetric rate: over an isotropic star of
bonds the mean of ``n·d·n`` is ``tr d / d``, so without it the same
uniaxial strain opened at ``ε̇/2`` in 2-D and ``ε̇/3`` in 3-D (Panov 2-D and
3-D against 1-D: 3.46 / 7.13 % RMS without it, 0.40 / 1.02 % with it,
tests/test_panov_modes.py).  An isochoric stretch (plastic flow) opens no
voids.  In a distributed zone ``ẇ = ℓ_c ε̇``; once one plane opens at ``δ̇``,
``ẇ = δ̇`` at it — spacing-free in both regimes (tests/test_damage.py).
``ℓ_c = 0``: ``ẇ_i = ℓ_i max(e_i, 0)`` (the local control, spacing-dependent).
Measured on Panov 1-D with ``damage.growth = traction`` and
``damage.softening = stress`` (benchmarks/fracture_convergence_results.md);
with the connectivity weight a smooth D has no mechanical effect and nothing
localises.

The rows are computed from ``length`` at set-up: a later change of the
``length`` leaf (e.g. a gradient) acts through the factor ``ℓ_c`` of ``ẇ``
only, not through the rows.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..sph.ghosts import exchange
from .growth import AbstractGrowthLaw, BondFields, pow23
from .initiation import AbstractTraction

__all__ = ["nonlocal_weights", "nonlocal_mean", "CochranBannerNonlocal", "NonlocalTraction"]


def nonlocal_weights(X, V0, body, length):
    """Averaging rows ``(idx [N, M] int32, w [N, M] float64)`` over ``ℓ_c =
    length`` (cm) for reference positions ``X [N, d]`` (cm), volumes
    ``V0 [N]`` and body ids ``body [N]`` (see module docstring); padding
    points at the row's own particle with weight 0."""
    X = np.asarray(X, float)
    V0 = np.asarray(V0, float)
    n = len(X)
    if length <= 0:
        return np.arange(n, dtype=np.int32)[:, None], np.ones((n, 1))
    from scipy.spatial import cKDTree

    s = length / math.sqrt(2.0 * math.pi)
    lists = cKDTree(X).query_ball_point(X, 3.0 * s)
    lists = [[k for k in row if body[k] == body[i]] for i, row in enumerate(lists)]
    M = max(len(r) for r in lists)
    idx = np.zeros((n, M), np.int32)
    w = np.zeros((n, M))
    for i, row in enumerate(lists):
        row = np.asarray(row, int)
        r2 = np.sum((X[row] - X[i]) ** 2, axis=1)
        wi = V0[row] * np.exp(-0.5 * r2 / s**2)
        idx[i, : len(row)] = row
        idx[i, len(row):] = i
        w[i, : len(row)] = wi / wi.sum()
    return idx, w


def nonlocal_mean(y, idx, w):
    """``ȳ_i = Σ_k w_ik y_k`` over the rows ``(idx, w)``; ``y [N, ...]``, any trailing shape."""
    wb = w.reshape(w.shape + (1,) * (y.ndim - 1))
    return jnp.sum(wb * y[idx], axis=1)


def _rows(length, X, V0, body):
    idx, w = nonlocal_weights(X, V0, body, float(length))
    # device_put, not jnp.asarray: that lifts a numpy array through a compiled program (tests/test_compilations.py)
    return jnp.asarray(idx, jnp.int32), jax.device_put(w)


class CochranBannerNonlocal(AbstractGrowthLaw):
    """Cochran–Banner rate law with the void-opening rate over ``ℓ_c`` (module docstring)."""

    d_crit: jax.Array  # cm, critical void-opening length
    length: jax.Array  # cm, gauge length ℓ_c (0: the particle spacing, local)
    idx: jax.Array | None = None  # [N, M] int, averaging rows (set by prepare)
    w: jax.Array | None = None  # [N, M] weights, rows sum to 1
    dim: int = eqx.field(static=True, default=1)  # the run's dimension (set by prepare)

    def prepare(self, X, V0, body):
        idx, w = _rows(self.length, X, V0, body)
        return CochranBannerNonlocal(d_crit=self.d_crit, length=self.length, idx=idx, w=w, dim=int(X.shape[1]))

    def opening_rate(self, b: BondFields):
        """Per-particle void-opening rate ``ẇ_i [N]`` (cm/µs; module docstring)."""
        if self.idx is None:
            raise ValueError("CochranBannerNonlocal needs prepare(X, V0, body) (builder.assemble calls it)")
        rate = (b.l - b.lprev) / (b.lprev * b.dt)
        wt = jnp.where(b.mask, b.w0 * b.V0e[b.nbr], 0.0)
        # d × the mean over the bonds: the volumetric rate tr d (the mean of n·d·n over an isotropic bond
        # star is tr d / d), so that uniaxial strain opens at ε̇ in 1-D, 2-D and 3-D alike
        e = self.dim * jnp.sum(wt * jnp.where(b.mask, rate, 0.0), axis=1) / jnp.maximum(jnp.sum(wt, axis=1), 1e-300)
        lc = jnp.asarray(self.length, e.dtype)
        ebar = nonlocal_mean(e, self.idx, self.w)
        return jnp.where(lc > 0, lc * jnp.maximum(ebar, 0.0), b.spacing * jnp.maximum(e, 0.0))

    def grow(self, g, D, S, b, width):
        # every bond's stretch rate, damaged or not, so a crack's opening is
        # seen after (1 - D) has removed the bond from its particles' F
        wdot_p = self.opening_rate(b)
        wdot_h = exchange(wdot_p, b)  # [own; halo] in one shard (BondFields.halo)
        wdot = 0.5 * (wdot_p[:, None] + jnp.concatenate([wdot_h, wdot_h[b.ghost_src]])[b.nbr])
        S = S + g * wdot * b.dt
        D = D + g * b.dt * pow23(wdot / b.c, width) * b.c / self.d_crit
        return D, S


class NonlocalTraction(AbstractTraction):
    """Initiation from the stress averaged over ``ℓ_c``: ``inner``'s end
    tractions of ``σ̄`` (``damage.nonlocal_traction``)."""

    inner: AbstractTraction
    length: jax.Array  # cm
    idx: jax.Array | None = None  # [N, M] int (set by prepare)
    w: jax.Array | None = None  # [N, M]

    def prepare(self, X, V0, body):
        idx, w = _rows(self.length, X, V0, body)
        return NonlocalTraction(inner=self.inner.prepare(X, V0, body), length=self.length, idx=idx, w=w)

    def stress(self, sigma):
        if self.idx is None:
            raise ValueError("NonlocalTraction needs prepare(X, V0, body) (builder.assemble calls it)")
        return nonlocal_mean(sigma, self.idx, self.w)

    def ends(self, sigma, sigma_e, nvec, nbr):
        return self.inner.ends(sigma, sigma_e, nvec, nbr)
