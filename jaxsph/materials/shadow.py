"""Lighting times around inert obstacles (programmed burn with shadowing;
DYNA's shadowing option; theory §4 *Explosives*).

Without obstacles a detonation reaches particle ``i`` at ``t_k + l_ik / D``,
``l_ik`` the straight line from source ``k`` (:func:`jaxsph.materials.
explosive.lighting_times`).  Behind an inert body the wave goes round it: the
arrival is the shortest path through the explosive, ``t_i = min_k (t_k +
L_ik / D)``.  Computed once at set-up (numpy), in two parts:

1. **Seen directly**: a particle whose straight line to a source does not
   cross an obstacle gets the straight-line time, the same formula as
   without shadowing (so an unobstructed charge keeps its times exactly).
2. **In the shadow**: the shortest path over the graph of explosive
   particles within ``reach`` spacings of each other, each edge a straight
   segment that crosses no obstacle, relaxed (Bellman–Ford, vectorised) from
   the particles seen directly.  A graph path is longer than the true
   geodesic by about the angle between the available edge directions, and
   the obstacle balls below are a quarter spacing fatter than the body:
   measured against the closed-form path round a disk, 0.95 % long on
   average at 2 mm, at most 1.14 spacings (``tests/test_detonation.py``).

Obstacles are the inert particles (the UL set's non-explosive particles and
any others passed in, e.g. a TL case), each a disk/ball of radius
``0.75 ℓ`` (ℓ its spacing: a lattice of such disks has no gap).  A segment
crosses an obstacle when a sample along it (every quarter of the smallest
explosive spacing) lies inside the ball of its nearest obstacle particle
(``scipy.spatial.cKDTree``, as the bond search).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["shadowed_lighting_times"]

BLOCK_RADIUS = 0.75  # obstacle ball radius, in units of the obstacle particle's spacing
REACH = 4.0  # graph edge reach, in explosive spacings


def _crossing(tree, radii, step):
    """``hits(a [S, d], b [S, d]) -> [S]`` bool: the segment ``a -> b`` has a
    sample (every ``step`` or closer) inside an obstacle ball."""
    def hits(a, b):
        out = np.zeros(a.shape[0], bool)
        if tree is None or a.shape[0] == 0:
            return out
        n = int(np.ceil(np.linalg.norm(b - a, axis=1).max() / step)) + 1
        for f in np.linspace(0.0, 1.0, n):
            d, k = tree.query(a + f * (b - a), distance_upper_bound=radii.max())
            out |= d < radii[np.minimum(k, radii.size - 1)]
        return out
    return hits


def shadowed_lighting_times(X, D, explosive, spacing, points, t_points, plane_points, plane_normals, t_planes,
                            obstacles=None, obstacle_spacing=None, reach=REACH):
    """``t_L [N]`` (µs; ``inf`` for non-explosive particles and for any the
    detonation cannot reach) of particles ``X [N, d]`` (cm) with detonation
    velocity ``D [N]`` (cm/µs), ``explosive [N]`` bool and lattice spacing
    ``spacing [N]`` (cm).  The non-explosive particles of ``X`` are
    obstacles, and so are ``obstacles [M, d]`` with ``obstacle_spacing [M]``
    (module docstring)."""
    X = np.asarray(X, float)
    D = np.broadcast_to(np.asarray(D, float), X.shape[:1])
    explosive = np.asarray(explosive, bool)
    spacing = np.broadcast_to(np.asarray(spacing, float), X.shape[:1])
    obs = [X[~explosive]]
    obs_l = [spacing[~explosive]]
    if obstacles is not None and len(obstacles):
        obs.append(np.asarray(obstacles, float).reshape(-1, X.shape[1]))
        obs_l.append(np.broadcast_to(np.asarray(obstacle_spacing, float), obs[-1].shape[:1]))
    obs, obs_l = np.concatenate(obs), np.concatenate(obs_l)
    ex = np.nonzero(explosive)[0]
    t = np.full(X.shape[0], np.inf)
    if ex.size == 0:
        return t
    Xe, De = X[ex], D[ex]
    pts = np.asarray(points, float).reshape(-1, X.shape[1])
    pp = np.asarray(plane_points, float).reshape(-1, X.shape[1])
    nn = np.asarray(plane_normals, float).reshape(-1, X.shape[1])
    hits = _crossing(cKDTree(obs) if obs.size else None, BLOCK_RADIUS * obs_l, 0.25 * float(spacing[ex].min()))

    # 1. seen directly: the straight-line time, where the straight line is clear
    te = np.full(ex.size, np.inf)
    for p, tk in zip(pts, np.asarray(t_points, float).reshape(-1)):
        r = np.linalg.norm(Xe - p, axis=1)
        clear = ~hits(np.broadcast_to(p, Xe.shape), Xe)
        te = np.where(clear, np.minimum(te, tk + r / De), te)
    for p, q, tk in zip(pp, nn, np.asarray(t_planes, float).reshape(-1)):
        s = np.einsum("nd,d->n", Xe - p, q)
        foot = Xe - s[:, None] * q
        clear = ~hits(foot, Xe)
        te = np.where(clear, np.minimum(te, tk + np.abs(s) / De), te)

    # 2. the shadow: shortest paths over clear segments between explosive particles
    I, J = cKDTree(Xe).query_pairs(reach * float(spacing[ex].max()), output_type="ndarray").T
    if I.size:
        ok = ~hits(Xe[I], Xe[J])
        I, J = I[ok], J[ok]
        w = np.linalg.norm(Xe[I] - Xe[J], axis=1) / (0.5 * (De[I] + De[J]))
        for _ in range(ex.size):
            new = te.copy()
            np.minimum.at(new, I, te[J] + w)
            np.minimum.at(new, J, te[I] + w)
            if np.array_equal(new, te):
                break
            te = new
    t[ex] = te
    return t
