"""Fragments: connected components of particles over intact bonds (theory §5).

Run on the host after (or between) jitted chunks: the bond graph is small
(``N × K``) and scipy's connected components is exact and fast.  Bonds to
ghost particles connect a particle to the *source* of the ghost (a mirror
image of the same material), so symmetry planes do not cut fragments.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from .base import bond_values

__all__ = ["Fragments", "find_fragments", "mott_curve"]


@dataclasses.dataclass
class Fragments:
    """``labels [N]`` fragment id per particle; per fragment (sorted by mass,
    descending): ``mass`` (g, per unit area/length in 1-D/2-D), ``count``,
    ``velocity [F, d]`` centre-of-mass velocity (cm/µs)."""

    labels: np.ndarray
    mass: np.ndarray
    count: np.ndarray
    velocity: np.ndarray

    @property
    def n(self) -> int:
        return len(self.mass)


def find_fragments(nbr, mask, D, ghost_src, mass, v, n_real=None) -> Fragments:
    """Connected components over bonds with ``D < 1``.

    ``nbr, mask, D [N, K]``; ``ghost_src [G]``; ``mass [N]``; ``v [N, d]``.
    """
    # scipy on first use (not at the import of jaxsph: a run's writer imports it while the first chunk compiles)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    nbr = np.asarray(nbr)
    n = nbr.shape[0] if n_real is None else n_real
    intact = np.asarray(mask) & (bond_values(np.asarray(D), np.asarray(mask), "D") < 1.0)
    src = np.concatenate([np.arange(n), np.asarray(ghost_src, int)])
    i, k = np.nonzero(intact)
    j = src[nbr[i, k]]
    g = coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    nc, labels = connected_components(g, directed=False)
    mass = np.asarray(mass, float)
    m = np.bincount(labels, weights=mass, minlength=nc)
    cnt = np.bincount(labels, minlength=nc)
    v = np.asarray(v, float)
    mv = np.stack([np.bincount(labels, weights=mass * v[:, a], minlength=nc) for a in range(v.shape[1])], axis=1)
    order = np.argsort(-m, kind="stable")
    relabel = np.empty(nc, int)
    relabel[order] = np.arange(nc)
    return Fragments(labels=relabel[labels], mass=m[order], count=cnt[order], velocity=(mv / m[:, None])[order])


def mott_curve(masses):
    """Cumulative number of fragments with mass ≥ m: returns ``(m, N(≥m))``
    sorted by descending mass (the Mott plot)."""
    m = np.sort(np.asarray(masses, float))[::-1]
    return m, np.arange(1, len(m) + 1)


def fragments_of(sim) -> Fragments:
    """Fragments of a simulation's current state (see :func:`find_fragments`)."""
    st = sim.carry.state
    g = sim.geom
    return find_fragments(g.nbr, g.mask, st.D, g.ghost_src, g.mass, st.v, n_real=sim.static.n)


def first_break_plane(sim, body: str = "target", axis: int = 0, window_us: float = 0.05):
    """Where a body first broke: ``(x, t)`` with ``x`` the mean reference
    position (along ``axis``, cm) of the mid-points of the bonds of ``body``
    that broke within ``window_us`` of the first break at time ``t`` (µs), or
    ``(None, None)`` if none broke.  Bonds to ghosts count at their mirror
    position (the mid-point lies inside the body)."""
    st = sim.carry.state
    g = sim.geom
    tb = bond_values(np.asarray(st.t_break), np.asarray(g.mask), "t_break")
    sl = [(a, z) for name, a, z in sim.body_ranges() if name == body]
    if not sl:
        raise ValueError(f"no body {body!r}; bodies: {', '.join(name for name, _, _ in sim.body_ranges())}")
    a, z = sl[0]
    tb = np.where(np.asarray(g.mask), tb, np.inf)[a:z]
    if not np.isfinite(tb).any():
        return None, None
    t0 = float(tb.min())
    i, k = np.nonzero(tb <= t0 + window_us)
    i = i + a
    X = np.asarray(g.X)
    j = np.asarray(g.nbr)[i, k]
    Xe = np.concatenate([X, X[np.asarray(g.ghost_src)] * np.asarray(g.ghost_sign) + np.asarray(g.ghost_offset)])
    mid = 0.5 * (X[i, axis] + Xe[j, axis])
    return float(mid.mean()), t0
