"""Small dense linear algebra on batches of ``d × d`` matrices (``d <= 3``)
and the deviatoric helpers of plasticity, in closed form (no LAPACK calls).

A ``d × d`` matrix applied to one vector per bond (``[N, d, d] × [N, K, d]``)
is :func:`matvec`, a sum of ``d`` column products, not ``einsum``: XLA:CPU
lowers that batched ``dot_general`` to one small matrix product per
particle, 2–6× slower than the fused loop of :func:`matvec` (measured on the
throughput block).  Sums *over* bonds stay ``einsum``: there the
``dot_general`` beats a reduction over the bond axis (4×).
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["det", "inv", "safe_inverse", "matvec", "deviator", "s_double_dot", "von_mises"]


def det(M):
    """Determinant of ``[..., d, d]``, ``d <= 3``, in closed form (no LAPACK
    custom call: cheaper for batches of tiny matrices, and it avoided a
    hang of XLA:CPU seen with batched LAPACK calls inside the 3-D damage step)."""
    d = M.shape[-1]
    if d == 1:
        return M[..., 0, 0]
    if d == 2:
        return M[..., 0, 0] * M[..., 1, 1] - M[..., 0, 1] * M[..., 1, 0]
    return (M[..., 0, 0] * (M[..., 1, 1] * M[..., 2, 2] - M[..., 1, 2] * M[..., 2, 1])
            - M[..., 0, 1] * (M[..., 1, 0] * M[..., 2, 2] - M[..., 1, 2] * M[..., 2, 0])
            + M[..., 0, 2] * (M[..., 1, 0] * M[..., 2, 1] - M[..., 1, 1] * M[..., 2, 0]))


def inv(M):
    """Inverse of ``[..., d, d]``, ``d <= 3``, by the adjugate (see :func:`det`)."""
    d = M.shape[-1]
    D = det(M)[..., None, None]
    if d == 1:
        return 1.0 / D
    if d == 2:
        adj = jnp.stack([jnp.stack([M[..., 1, 1], -M[..., 0, 1]], -1),
                         jnp.stack([-M[..., 1, 0], M[..., 0, 0]], -1)], -2)
        return adj / D
    c = lambda i, j: M[..., i, j]  # noqa: E731
    rows = []
    for i in range(3):
        row = []
        for j in range(3):
            # adj[i, j] = cofactor[j, i]
            a, b = [k for k in range(3) if k != j], [k for k in range(3) if k != i]
            minor = c(a[0], b[0]) * c(a[1], b[1]) - c(a[0], b[1]) * c(a[1], b[0])
            row.append(((-1) ** (i + j)) * minor)
        rows.append(jnp.stack(row, -1))
    return jnp.stack(rows, -2) / D


def safe_inverse(M, fallback_tol=1e-3):
    """Inverse of ``[N, d, d]``; where ``|det M|`` is tiny relative to the
    scale of ``M`` (too few bonds left, e.g. after fracture) fall back to the
    identity (uncorrected gradient), never NaN."""
    d = M.shape[-1]
    eye = jnp.eye(d, dtype=M.dtype)
    dM = det(M)
    scale = jnp.max(jnp.abs(M), axis=(-2, -1)) ** d
    ok = jnp.abs(dM) > fallback_tol * jnp.maximum(scale, 1e-30)
    Msafe = jnp.where(ok[:, None, None], M, eye)
    return jnp.where(ok[:, None, None], inv(Msafe), eye)


def matvec(a, v):
    """``a v`` for ``[..., i, j] × [..., j]``, broadcasting (e.g. ``L_i g_ij``:
    ``a [N, 1, d, d]``, ``v [N, K, d]``), as a sum of ``d`` column products."""
    d = v.shape[-1]
    out = a[..., :, 0] * v[..., 0, None]
    for j in range(1, d):
        out = out + a[..., :, j] * v[..., j, None]
    return out


def deviator(a):
    """3-D-consistent deviator of a ``[..., d, d]`` rate with zero implied
    out-of-plane components (uniaxial / plane strain): ``a - tr(a)/3 I``."""
    d = a.shape[-1]
    tr = jnp.trace(a, axis1=-2, axis2=-1)
    return a - (tr / 3.0)[..., None, None] * jnp.eye(d, dtype=a.dtype)


def s_double_dot(s):
    """``s : s`` including the implied out-of-plane deviatoric components."""
    d = s.shape[-1]
    inplane = jnp.sum(s * s, axis=(-2, -1))
    if d == 1:
        return inplane + 0.5 * s[..., 0, 0] ** 2
    if d == 2:
        return inplane + (s[..., 0, 0] + s[..., 1, 1]) ** 2
    return inplane


def von_mises(s):
    """``σ_eq = sqrt(3/2 s:s)`` (safe gradient at 0)."""
    ss = s_double_dot(s)
    safe = jnp.where(ss > 0, ss, 1.0)
    return jnp.where(ss > 0, jnp.sqrt(1.5 * safe), 0.0)
