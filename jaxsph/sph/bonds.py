"""Reference-configuration bonds (TL-SPH neighbour lists) and symmetry ghosts.

Bonds are found once, at set-up, in the reference configuration (SPEC §2):
``j`` is a bond partner of ``i`` when ``|X_j - X_i| < κ h_ij``
(``h_ij = (h_i + h_j)/2``), ``j ≠ i`` and both belong to the same body.  They
are stored as static padded arrays ``nbr[N, K]`` with ``mask[N, K]``.

Symmetry planes are mirror *ghost* particles: ghost ``g`` is the reflection of
real particle ``src[g]`` through one or more planes, so that its displacement,
velocity and stress are the reflected ones (``u_g = R u_src``,
``T_g = R T_src R``).  Partner indices in ``nbr`` address the *extended*
arrays ``[real (N) ; ghosts (G)]``.  Reflections are involutions, so the
partner copy of bond ``(i, e=(s, R))`` is bond ``(s, (i, R))`` — the
``partner_row/partner_slot`` arrays let both copies of a bond share state
(damage), ghosts included.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.spatial import cKDTree

from .ghosts import GhostSet, no_ghosts

__all__ = ["BondTable", "build_bonds", "brute_force_bonds"]


@dataclasses.dataclass(frozen=True)
class BondTable:
    """Padded bond list (numpy, built once).

    ``nbr, mask [N, K]``: partner index into the extended arrays and validity
    (padding points at ``i`` itself with ``mask = False``);
    ``partner_row, partner_slot [N, K]``: where the other copy of the bond
    lives; ``dX [N, K, d]`` = ``X_j - X_i``.
    """

    nbr: np.ndarray
    mask: np.ndarray
    partner_row: np.ndarray
    partner_slot: np.ndarray
    dX: np.ndarray

    @property
    def K(self) -> int:
        return self.nbr.shape[1]

    @property
    def n_bonds(self) -> int:
        """Physical bonds among real particles (each counted once) plus bonds to ghosts."""
        return int(self.mask.sum())


def _transform_key(sign, offset, scale):
    return (tuple(int(a) for a in sign), tuple(int(round(o / scale)) for o in offset))


def _ext_keys(n: int, d: int, ghosts: GhostSet, scale: float):
    """``(source, transform)`` key of each extended particle, and the key of
    the inverse transform (``X = S X' - S o``) used to find partner copies."""
    ident = _transform_key(np.ones(d), np.zeros(d), scale)
    keys = [(i, ident) for i in range(n)]
    inv = [ident] * n
    for s, sg, o in zip(ghosts.src, ghosts.sign, ghosts.offset):
        keys.append((int(s), _transform_key(sg, o, scale)))
        inv.append(_transform_key(sg, -sg * o, scale))
    return keys, inv


def build_bonds(
    X: np.ndarray, h: np.ndarray, body: np.ndarray, kappa: float, ghosts: GhostSet | None = None
) -> BondTable:
    """Bonds within ``κ h_ij`` inside each body (k-d tree, set-up time only).

    ``X [N, d]`` reference positions, ``h [N]`` smoothing lengths, ``body [N]``
    body ids.  Raises ``ValueError`` naming a particle that has no bond.
    """
    X = np.asarray(X, float)
    n, d = X.shape
    if ghosts is None:
        ghosts = no_ghosts(d)
    Xe = np.concatenate([X, ghosts.X])
    he = np.concatenate([h, h[ghosts.src]])
    be = np.concatenate([body, body[ghosts.src]])
    tree = cKDTree(Xe)
    lists = tree.query_ball_point(X, r=kappa * he.max())
    rows = []
    for i, cand in enumerate(lists):
        cand = np.asarray(sorted(cand), dtype=int)
        r = np.linalg.norm(Xe[cand] - X[i], axis=1)
        keep = (cand != i) & (be[cand] == body[i]) & (r < kappa * 0.5 * (h[i] + he[cand]))
        rows.append(cand[keep])
    counts = np.array([len(r) for r in rows])
    if n and counts.min() == 0:
        i = int(np.argmin(counts))
        raise ValueError(
            f"particle {i} (body {int(body[i])}, X = {X[i].tolist()} cm) has no bonds: "
            f"the smoothing length h = {h[i]:.4g} cm is too small for the spacing (need κh > spacing)"
        )
    K = int(counts.max()) if n else 0
    nbr = np.tile(np.arange(n)[:, None], (1, K))
    mask = np.zeros((n, K), bool)
    for i, r in enumerate(rows):
        nbr[i, : len(r)] = r
        mask[i, : len(r)] = True
    dX = np.where(mask[..., None], Xe[nbr] - X[:, None, :], 0.0)

    scale = 1e-6 * max(float(np.ptp(Xe)) if Xe.size else 1.0, 1e-12)
    keys, inv = _ext_keys(n, d, ghosts, scale)
    index = {k: e for e, k in enumerate(keys)}
    slot_of = [{int(e): k for k, e in enumerate(r)} for r in rows]
    prow = np.tile(np.arange(n)[:, None], (1, K))
    pslot = np.zeros((n, K), int)
    for i, r in enumerate(rows):
        for k, e in enumerate(r):
            s = keys[e][0]
            mirror_i = index.get((i, inv[e]))
            if mirror_i is None or mirror_i not in slot_of[s]:
                raise RuntimeError(f"bond ({i}, {e}) has no partner copy; ghost band too narrow")
            prow[i, k] = s
            pslot[i, k] = slot_of[s][mirror_i]
    return BondTable(nbr=nbr, mask=mask, partner_row=prow, partner_slot=pslot, dX=dX)


def brute_force_bonds(X, h, body, kappa):
    """All-pairs reference bond set ``{(i, j)}`` (for tests)."""
    X = np.asarray(X, float)
    out = set()
    for i in range(len(X)):
        for j in range(len(X)):
            if i != j and body[i] == body[j] and np.linalg.norm(X[i] - X[j]) < kappa * 0.5 * (h[i] + h[j]):
                out.add((i, j))
    return out
