"""Programmed burn of a high explosive (thesis §4.7.1, theory §4 *Explosives*).

Lighting time of particle ``i``: ``t_L,i = min_k (t_det,k + l_ik / D)``, the
earliest arrival over the detonation sources ``k`` (points and planes), with
``l_ik`` the straight-line distance (to a point) or the distance to a plane.
With ``Detonation.shadow`` the path goes *around inert obstacles* instead
(DYNA's shadowing option: :mod:`jaxsph.materials.shadow`): the non-explosive
particles of the set and ``Detonation.obstacles`` block the straight line,
and a particle in their shadow is lit along the shortest path through the
explosive.

Burn fraction (DYNA3D / LS-DYNA programmed burn)::

    F1 = (t - t_L) D / (1.5 h)   for t > t_L, else 0
    F2 = β (1 - V),   β = ρ0 D² / P_CJ
    F  = min(1, max(F1, F2)),     p = F p_JWL(V, E)

``h`` is the particle's initial smoothing length (the burn front is spread
over 1.5 h whatever the products do afterwards).  ``F`` is history: it is
kept as the running maximum, so expanding products (``F2 < 0``) never unburn.

Units: cm, µs, Mbar.  ``D`` and ``P_CJ`` are the JWL EOS's config keys
``det_velocity`` and ``p_cj`` (``materials/data/comp_b.toml``, ``tnt.toml``).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["Detonation", "lighting_times", "ProgrammedBurn", "make_burn"]


class Detonation(eqx.Module):
    """Detonation sources: ``points [P, d]`` lit at ``t_points [P]`` and
    planes through ``plane_points [Q, d]`` with unit normals ``plane_normals
    [Q, d]`` lit at ``t_planes [Q]`` (cm, µs).  ``shadow``: lighting times
    around inert obstacles (module docstring); ``obstacles [M, d]`` with
    ``obstacle_spacing [M]`` (cm): inert particles outside the set that is
    burnt (e.g. a TL body), besides its own non-explosive particles."""

    points: jax.Array
    t_points: jax.Array
    plane_points: jax.Array
    plane_normals: jax.Array
    t_planes: jax.Array
    shadow: bool = eqx.field(static=True, default=False)
    obstacles: np.ndarray | None = None
    obstacle_spacing: np.ndarray | None = None

    @staticmethod
    def make(dim, points=(), t_points=None, planes=(), t_planes=None, dtype=jnp.float64, *, shadow=False,
             obstacles=None, obstacle_spacing=None):
        """``planes``: a sequence of ``(point, normal)``; normals are normalised."""
        pts = np.asarray(points, float).reshape(-1, dim)
        tp = np.zeros(len(pts)) if t_points is None else np.asarray(t_points, float).reshape(-1)
        pp = np.asarray([p for p, _ in planes], float).reshape(-1, dim)
        nn = np.asarray([n for _, n in planes], float).reshape(-1, dim)
        nn = nn / np.maximum(np.linalg.norm(nn, axis=1, keepdims=True), 1e-300)
        tq = np.zeros(len(pp)) if t_planes is None else np.asarray(t_planes, float).reshape(-1)
        if len(tp) != len(pts) or len(tq) != len(pp) or len(pts) + len(pp) == 0:
            raise ValueError("detonation: give at least one point or plane, and one time per source")
        if obstacles is not None:
            obstacles = np.asarray(obstacles, float).reshape(-1, dim)
            if obstacle_spacing is None:
                raise ValueError("detonation: obstacles need obstacle_spacing (cm, one value or one per obstacle)")
            obstacle_spacing = np.broadcast_to(np.asarray(obstacle_spacing, float), obstacles.shape[:1]).copy()
            shadow = True
        a = lambda x: jnp.asarray(x, dtype)  # noqa: E731
        return Detonation(a(pts), a(tp), a(pp), a(nn), a(tq), shadow=bool(shadow), obstacles=obstacles,
                          obstacle_spacing=obstacle_spacing)


def lighting_times(X, D, det: Detonation):
    """``t_L [N]`` (µs) of particles at ``X [N, d]`` (cm) with detonation
    velocity ``D`` (``[N]`` or scalar, cm/µs): the earliest arrival over the
    sources, straight-line distance (theory §4)."""
    big = jnp.asarray(jnp.inf, X.dtype)
    t = jnp.full(X.shape[:1], big)
    if det.points.shape[0]:
        r = jnp.sqrt(jnp.sum((X[:, None, :] - det.points[None]) ** 2, axis=-1))  # [N, P]
        t = jnp.minimum(t, jnp.min(det.t_points[None] + r / jnp.asarray(D)[..., None], axis=1))
    if det.plane_points.shape[0]:
        r = jnp.abs(jnp.einsum("nqd,qd->nq", X[:, None, :] - det.plane_points[None], det.plane_normals))
        t = jnp.minimum(t, jnp.min(det.t_planes[None] + r / jnp.asarray(D)[..., None], axis=1))
    return t


class ProgrammedBurn(eqx.Module):
    """Per-particle burn data ``[N]``: lighting time ``t_light`` (µs),
    detonation velocity ``D`` (cm/µs), ``beta = ρ0 D²/P_CJ``, burn width
    ``width = 1.5 h0`` (cm) and ``explosive`` (bool; other particles have
    ``F = 1``, i.e. the plain EOS)."""

    t_light: jax.Array
    D: jax.Array
    beta: jax.Array
    width: jax.Array
    explosive: jax.Array

    def fraction(self, t, V, F_old):
        """``F^{n+1} = max(F_old, min(1, max(F1, F2)))`` at time ``t`` and
        relative volume ``V [N]``."""
        started = t > self.t_light
        F1 = jnp.where(started, (t - jnp.where(started, self.t_light, t)) * self.D / self.width, 0.0)
        F2 = self.beta * (1.0 - V)
        F = jnp.clip(jnp.maximum(F1, F2), 0.0, 1.0)
        return jnp.where(self.explosive, jnp.maximum(F_old, F), 1.0)


def make_burn(X, h0, materials, body_material, det: Detonation | None, dtype, spacing=None):
    """The :class:`ProgrammedBurn` of particles ``X [N, d]`` with initial
    smoothing lengths ``h0 [N]``; ``body_material [N]`` indexes ``materials``.
    A particle is explosive when its EOS has ``D_cj > 0`` (JWL with
    ``det_velocity``) and a detonation is given.  ``spacing [N]`` (cm): the
    particles' lattice spacing, needed with ``det.shadow`` (the obstacles'
    size)."""
    n = X.shape[0]
    D = np.zeros(n)
    beta = np.zeros(n)
    for k, m in enumerate(materials):
        Dk, Pk = float(getattr(m.eos, "D_cj", 0.0)), float(getattr(m.eos, "P_cj", 0.0))
        sel = np.asarray(body_material) == k
        if Dk > 0:
            D[sel] = Dk
            beta[sel] = float(m.rho0) * Dk**2 / Pk
    explosive = (D > 0) & (det is not None)
    Dj = jnp.asarray(np.where(explosive, D, 1.0), dtype)
    if det is not None and det.shadow:
        from .shadow import shadowed_lighting_times
        if spacing is None:
            raise ValueError("make_burn: a shadowed detonation needs the particles' spacing")
        t_l = jnp.asarray(shadowed_lighting_times(
            np.asarray(X), np.asarray(Dj), explosive, spacing, np.asarray(det.points), np.asarray(det.t_points),
            np.asarray(det.plane_points), np.asarray(det.plane_normals), np.asarray(det.t_planes),
            det.obstacles, det.obstacle_spacing), dtype)
    elif det is not None:
        t_l = lighting_times(jnp.asarray(X, dtype), Dj, det)
    else:
        t_l = jnp.full((n,), -jnp.inf, dtype)
    a = lambda x: jnp.asarray(x, dtype)  # noqa: E731
    return ProgrammedBurn(t_light=jnp.where(jnp.asarray(explosive), t_l, -jnp.inf).astype(dtype), D=Dj, beta=a(beta),
                          width=a(1.5 * np.asarray(h0)), explosive=jnp.asarray(explosive))
