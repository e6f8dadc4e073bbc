"""Symmetry planes as mirror ghost particles (theory §6).

Ghost ``g`` is the reflection of real particle ``src[g]`` through one or more
planes: ``X_g = sign * X_src + offset``, and its displacement, velocity and
stress are the reflected ones (``u_g = R u_src``, ``T_g = R T_src R``).
Arrays over *extended* particles ``[real (N) ; ghosts (G)]`` are made from
real ones by the ``extend_*`` functions.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

__all__ = ["SymmetryPlane", "GhostSet", "make_ghosts", "no_ghosts", "extend_scalar", "extend_vector", "extend_tensor",
           "extended_positions", "halo_of", "exchange"]


@dataclasses.dataclass(frozen=True)
class SymmetryPlane:
    """Mirror plane ``X[axis] = position`` (cm)."""

    axis: int
    position: float


@dataclasses.dataclass(frozen=True)
class GhostSet:
    """Mirror ghosts ``X_g = sign * X_src + offset``.  ``src [G]`` real source
    index, ``sign [G, d]`` the diagonal of the reflection, ``offset [G, d]``,
    ``X [G, d]`` reference positions."""

    src: np.ndarray
    sign: np.ndarray
    offset: np.ndarray
    X: np.ndarray

    @property
    def n(self) -> int:
        return len(self.src)


def make_ghosts(X: np.ndarray, planes: tuple[SymmetryPlane, ...], band: float) -> GhostSet:
    """Reflect every particle within ``band`` of each plane (also ghosts made
    by earlier planes, which gives the edge/corner ghosts in 3-D)."""
    n, d = X.shape
    src = np.arange(n)
    sign = np.ones((n, d))
    off = np.zeros((n, d))
    pos = X.copy()
    for pl in planes:
        near = np.abs(pos[:, pl.axis] - pl.position) < band
        new_pos = pos[near].copy()
        new_pos[:, pl.axis] = 2.0 * pl.position - new_pos[:, pl.axis]
        new_sign = sign[near].copy()
        new_sign[:, pl.axis] *= -1.0
        new_off = off[near].copy()
        new_off[:, pl.axis] = 2.0 * pl.position - new_off[:, pl.axis]
        src = np.concatenate([src, src[near]])
        sign = np.concatenate([sign, new_sign])
        off = np.concatenate([off, new_off])
        pos = np.concatenate([pos, new_pos])
    return GhostSet(src=src[n:], sign=sign[n:], offset=off[n:], X=pos[n:])


def no_ghosts(d: int) -> GhostSet:
    return GhostSet(np.zeros(0, int), np.ones((0, d)), np.zeros((0, d)), np.zeros((0, d)))


def halo_of(geom):
    """The halo-exchange strategy of ``geom`` (a geometry, or any view of one
    with a ``halo`` field): one shard's :class:`~jaxsph.collectives.Halo` in
    an explicit-halo run (:mod:`jaxsph.halo`), ``None`` unsharded or under
    GSPMD (and for views without the field, e.g. the set-up's row chunks).
    The one place that reads the field: physics modules call this module."""
    return getattr(geom, "halo", None)


def exchange(a, geom):
    """In one shard of an explicit-halo run (:func:`halo_of` set): ``[own;
    halo]`` rows of a per-row array, the halo exchanged; otherwise ``a``."""
    h = halo_of(geom)
    return a if h is None else jnp.concatenate([a, h.exchange(a)])


def extend_scalar(a, geom):
    """``[N] -> [Ne]``: append ghost copies."""
    a = exchange(a, geom)
    return jnp.concatenate([a, a[geom.ghost_src]])


def extend_vector(a, geom):
    """``[N, d] -> [Ne, d]``: ghosts carry the reflected vector ``R a``."""
    a = exchange(a, geom)
    return jnp.concatenate([a, a[geom.ghost_src] * geom.ghost_sign])


def extend_tensor(a, geom):
    """``[N, d, d] -> [Ne, d, d]``: ghosts carry ``R a R``."""
    sg = geom.ghost_sign
    a = exchange(a, geom)
    return jnp.concatenate([a, a[geom.ghost_src] * sg[:, :, None] * sg[:, None, :]])


def extended_positions(x, geom):
    if geom.ghost_src.shape[0] == 0 and halo_of(geom) is None:
        return x
    x = exchange(x, geom)
    return jnp.concatenate([x, x[geom.ghost_src] * geom.ghost_sign + geom.ghost_offset])
