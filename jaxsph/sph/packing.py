"""Particle packings of disks, annuli and cylinders with exact total volume.

Each function returns ``(X [n, d], V [n])``: positions (cm) and particle
volumes (cm² in 2-D, cm³ in 3-D) whose sum is the region's exact area or
volume (to round-off).  Pass ``spacing = V ** (1/d)`` to the builders
(:class:`jaxsph.builder.Body`, :func:`jaxsph.solvers.ulsph.build`): the
particle mass is then ``ρ V`` exactly, so the total mass is exact too.

- :func:`radial` — the thesis' radial packing (Appendix D, ``rad_mesh``):
  a centre particle (for a disk) and concentric rings of equal radial
  thickness, each ring ``k`` of ``n_k = round(2π r_k / ℓ)`` particles of
  equal volume (the ring's area over ``n_k``), placed at the ring's mid
  radius, alternate rings offset by half a pitch.  A disk of radius ``R``
  with ``K`` rings has ring thickness ``Δr = R/(K + ½)``: the centre
  particle is the disk of radius ``Δr/2``.  (The thesis counted the iron's
  ring particles with the charge's spacing; here each ring has its own
  ``n_k`` from the nominal spacing ``ℓ``, so the pitch along a ring is
  ``≈ ℓ`` everywhere.)
- :func:`radial4` — the radial packing made symmetric under the mirrors
  ``x → -x`` and ``y → -y`` (so that a quarter of it, :func:`quadrant`,
  is a symmetry sector): every ring has a multiple of 4 particles
  (``n_k = 4 round(2π r_k / 4ℓ)``), all at the half-pitch angles
  ``(j + ½) 2π/n_k``, none on the axes, and a disk has no centre particle
  (rings of thickness ``R/K`` from the centre: the first holds 4).
- :func:`square`, :func:`hexagonal` — lattices clipped to the annulus
  ``r_in ≤ r < r_out`` (centres inside), every particle given the same
  volume ``area / n`` (the lattice's own cell volume differs from it by the
  boundary's staircase, 1–2 % at ten particles across).
- :func:`rows` — 3-D: a 2-D packing repeated in rows ``z = z0 + (k + ½)Δz``,
  ``Δz = L / round(L/ℓ)``, volume ``V_2d Δz`` (exact ``π (r_out² - r_in²) L``).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["radial", "radial4", "square", "hexagonal", "rows", "quadrant", "annulus_area", "PACKINGS"]


def annulus_area(r_in, r_out):
    return math.pi * (r_out**2 - r_in**2)


def radial(r_in, r_out, spacing):
    """Radial packing of the annulus ``r_in ≤ r ≤ r_out`` (a disk for
    ``r_in = 0``: centre particle + rings).  Returns ``(X [n, 2], V [n])``."""
    if not (0 <= r_in < r_out) or spacing <= 0:
        raise ValueError(f"radial packing: need 0 <= r_in < r_out and spacing > 0 (got {r_in}, {r_out}, {spacing})")
    pts, vols = [], []
    if r_in == 0:
        K = max(1, int(round(r_out / spacing - 0.5)))
        dr = r_out / (K + 0.5)
        pts.append(np.zeros((1, 2)))
        vols.append(np.array([math.pi * (0.5 * dr) ** 2]))
        edges = 0.5 * dr + dr * np.arange(K + 1)
        edges[-1] = r_out
    else:
        K = max(1, int(round((r_out - r_in) / spacing)))
        edges = np.linspace(r_in, r_out, K + 1)
    for k in range(K):
        a, b = edges[k], edges[k + 1]
        rm = 0.5 * (a + b)
        n = max(1, int(round(2 * math.pi * rm / spacing)))
        th = 2 * math.pi * (np.arange(n) + 0.5 * (k % 2)) / n
        pts.append(np.stack([rm * np.cos(th), rm * np.sin(th)], 1))
        vols.append(np.full(n, math.pi * (b * b - a * a) / n))
    return np.concatenate(pts), np.concatenate(vols)


def radial4(r_in, r_out, spacing):
    """Radial packing symmetric under ``x → -x`` and ``y → -y`` (module
    docstring).  Returns ``(X [n, 2], V [n])``, ``n`` a multiple of 4."""
    if not (0 <= r_in < r_out) or spacing <= 0:
        raise ValueError(f"radial4 packing: need 0 <= r_in < r_out and spacing > 0 (got {r_in}, {r_out}, {spacing})")
    K = max(1, int(round((r_out - r_in) / spacing)))
    edges = np.linspace(r_in, r_out, K + 1)
    pts, vols = [], []
    for k in range(K):
        a, b = edges[k], edges[k + 1]
        rm = 0.5 * (a + b)
        n = 4 * max(1, int(round(2 * math.pi * rm / (4 * spacing))))
        th = 2 * math.pi * (np.arange(n) + 0.5) / n
        pts.append(np.stack([rm * np.cos(th), rm * np.sin(th)], 1))
        vols.append(np.full(n, math.pi * (b * b - a * a) / n))
    return np.concatenate(pts), np.concatenate(vols)


def quadrant(X, V):
    """The particles of a packing with ``x > 0`` and ``y > 0`` (the quarter
    sector between the symmetry planes ``x = 0`` and ``y = 0``).  Raises
    ``ValueError`` if the packing is not symmetric under both mirrors or
    has a particle on a plane (its own mirror image)."""
    X, V = np.asarray(X), np.asarray(V)
    ell = float(np.min(V)) ** (1.0 / X.shape[1])
    if np.any(np.abs(X[:, :2]) < 1e-9 * max(ell, 1.0)):
        raise ValueError("quadrant: a particle lies on a symmetry plane (x = 0 or y = 0)")
    key = lambda P, W: np.lexsort(np.round(np.column_stack([P, W]) / (1e-9 * ell)).T)  # noqa: E731
    for ax in (0, 1):
        M = X.copy()
        M[:, ax] = -M[:, ax]
        a, b = key(X, V), key(M, V)
        if not np.allclose(X[a], M[b], rtol=0, atol=1e-9 * ell) or not np.allclose(V[a], V[b], rtol=1e-12):
            raise ValueError(f"quadrant: the packing is not symmetric under the mirror of axis {ax}")
    q = (X[:, 0] > 0) & (X[:, 1] > 0)
    return X[q], V[q]


def _clip(P, r_in, r_out):
    r = np.linalg.norm(P, axis=1)
    X = P[(r >= r_in) & (r < r_out)]
    if len(X) == 0:
        raise ValueError("packing: no particle inside the annulus (spacing too coarse)")
    return X, np.full(len(X), annulus_area(r_in, r_out) / len(X))


def square(r_in, r_out, spacing):
    """Cell-centred square lattice clipped to the annulus; equal volumes,
    exact total area."""
    m = int(math.ceil(r_out / spacing)) + 1
    ax = spacing * (np.arange(-m, m) + 0.5)
    gx, gy = np.meshgrid(ax, ax, indexing="ij")
    return _clip(np.stack([gx.ravel(), gy.ravel()], 1), r_in, r_out)


def hexagonal(r_in, r_out, spacing):
    """Hexagonal (triangular) lattice of pitch ``spacing`` clipped to the
    annulus (a particle at the centre); equal volumes, exact total area."""
    dy = spacing * math.sqrt(3) / 2
    my = int(math.ceil(r_out / dy)) + 1
    mx = int(math.ceil(r_out / spacing)) + 2
    P = []
    for j in range(-my, my + 1):
        x = spacing * (np.arange(-mx, mx + 1) + 0.5 * (j % 2))
        P.append(np.stack([x, np.full_like(x, j * dy)], 1))
    return _clip(np.concatenate(P), r_in, r_out)


PACKINGS = {"radial": radial, "radial4": radial4, "square": square, "hexagonal": hexagonal}


def rows(packing, r_in, r_out, z0, z1, spacing):
    """3-D cylinder (or tube) ``z0 ≤ z ≤ z1`` as rows of a 2-D packing
    (``packing`` a name of :data:`PACKINGS` or a function).  Returns
    ``(X [n, 3], V [n])``, ``Σ V = π (r_out² - r_in²)(z1 - z0)``."""
    fn = PACKINGS[packing] if isinstance(packing, str) else packing
    X2, V2 = fn(r_in, r_out, spacing)
    L = z1 - z0
    nz = max(1, int(round(L / spacing)))
    dz = L / nz
    z = z0 + dz * (np.arange(nz) + 0.5)
    X = np.concatenate([np.column_stack([X2, np.full(len(X2), zk)]) for zk in z])
    return X, np.tile(V2 * dz, nz)
