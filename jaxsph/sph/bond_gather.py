"""Bond gathers whose reverse-mode transposes are gathers too (issue #14).

JAX transposes a gather ``a[idx]`` into a scatter-add, a serial loop on CPU
that also ends XLA's fusions.  The bond table stores every bond on both ends
(``partner_row/partner_slot``: the other copy, an involution on the valid
slots, a ghost bond's copy sitting in its source's row), so the transposes
can be written as gathers through that map:

- :func:`masked_partner_values` ``y = where(mask, a[partner] · s, 0)``
  (``s`` the ghost reflection ``nbr_sign`` or none) is its own transpose:
  the partner of a valid slot is valid, and a bond's two copies carry the
  same reflection (``X -> sX + o`` and its inverse share ``s``);
- :func:`bond_gather` ``y = ext(a)[nbr]`` (``ext`` the ghost extension of a
  real field ``a [N, ...]``: scalar, vector, tensor or positions) has the
  transpose ``ā_i = Σ_k where(mask, ȳ[partner(i, k)] · s_ik, ȳ_ik)``: the
  valid slots by the partner map (a bond of ``j`` to ghost ``e`` of ``i`` is
  the partner of ``i``'s bond to a ghost of ``j`` with the same reflection),
  the padding slots where they point (at the row itself, ``nbr[i, k] = i``).

The forward computations are the plain gathers' ops, so a call site switched
to them runs forward unchanged bit for bit (checked with
``benchmarks/behaviour_check.py``); only the VJP differs (equal to JAX's to
round-off, ``tests/test_bond_gather.py``).  The step does not use them: on
CPU the scatter-adds are 1.6 % of a step's VJP and the gradient measured
5-13 % slower with these (README, *Gradient cost and memory*); they are kept
for accelerators, where scatter-adds are atomics (not measured).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .ghosts import extend_scalar, extend_tensor, extend_vector, extended_positions

__all__ = ["bond_gather", "masked_partner_values", "partner_index"]


def partner_index(geom):
    """``[N, K]`` flat index ``partner_row · K + partner_slot`` of each slot's
    other copy (int64 when ``N K`` does not fit int32)."""
    n, k = geom.partner_row.shape
    idx_t = geom.partner_row.dtype if n * k < 2**31 else jnp.int64
    return geom.partner_row.astype(idx_t) * k + geom.partner_slot.astype(idx_t)


def _take(a, flat):
    """``a[partner]`` for ``a [N, K, ...]``: one gather by the flat index."""
    n, k = flat.shape
    return a.reshape((n * k,) + a.shape[2:]).at[flat].get(mode="promise_in_bounds")


def _bmask(mask, a):
    return mask.reshape(mask.shape + (1,) * (a.ndim - 2))


# ---- the partner copy's value, masked -----------------------------------------

@jax.custom_vjp
def _masked_partner(a, flat, mask, sign):
    b = _take(a, flat)
    if sign is not None:
        b = b * sign
    return jnp.where(_bmask(mask, b), b, 0.0)


def _masked_partner_fwd(a, flat, mask, sign):
    return _masked_partner(a, flat, mask, sign), (flat, mask, sign)


def _masked_partner_bwd(res, ct):
    flat, mask, sign = res
    return _masked_partner(ct, flat, mask, sign), None, None, None


_masked_partner.defvjp(_masked_partner_fwd, _masked_partner_bwd)


def masked_partner_values(a, geom, sign=None):
    """``where(mask, a[partner_row, partner_slot] · sign, 0)`` for a per-bond
    array ``a [N, K, ...]``; ``sign [N, K, ...]`` (optional, e.g. the ghost
    reflection ``geom.nbr_sign``) must be equal on both copies of a bond.
    Its VJP is the same gather (see the module docstring)."""
    return _masked_partner(a, partner_index(geom), geom.mask, sign)


# ---- a real field at the bond partners, ghosts extended -------------------------

_EXTEND = {"scalar": extend_scalar, "vector": extend_vector, "tensor": extend_tensor,
           "position": extended_positions}


def _reflection(geom, kind):
    """The ghost reflection of a bond's partner value, ``None`` without ghosts."""
    if geom.ghost_src.shape[0] == 0 or kind == "scalar":
        return None
    s = geom.nbr_sign  # [N, K, d]
    return s[..., :, None] * s[..., None, :] if kind == "tensor" else s


class _Bonds(NamedTuple):
    """The bond-table fields :func:`bond_gather` reads (``geom`` stand-in)."""

    nbr: jax.Array
    mask: jax.Array
    partner_row: jax.Array
    partner_slot: jax.Array
    ghost_src: jax.Array
    ghost_sign: jax.Array
    ghost_offset: jax.Array
    nbr_sign: jax.Array


def bond_gather(a, geom, kind="vector"):
    """``ext(a)[nbr] [N, K, ...]``: the real field ``a [N, ...]`` at every
    bond's partner, ghosts carrying the reflected value (``kind``:
    ``"scalar"``, ``"vector"``, ``"tensor"`` as :mod:`.ghosts`' ``extend_*``,
    ``"position"`` as :func:`~.ghosts.extended_positions`).  The forward is
    ``ext(a)[geom.nbr]``; the VJP is a gather through the partner map."""
    b = _Bonds(geom.nbr, geom.mask, geom.partner_row, geom.partner_slot, geom.ghost_src, geom.ghost_sign,
               geom.ghost_offset, geom.nbr_sign)
    return _bond_gather(kind, a, b)


def _bond_gather_impl(kind, a, b):
    return _EXTEND[kind](a, b)[b.nbr]


_bond_gather = jax.custom_vjp(_bond_gather_impl, nondiff_argnums=(0,))


def _bond_gather_fwd(kind, a, b):
    return _bond_gather_impl(kind, a, b), b


def _bond_gather_bwd(kind, b, ct):
    g = _take(ct, partner_index(b))
    s = _reflection(b, kind)
    if s is not None:
        g = g * s
    return jnp.sum(jnp.where(_bmask(b.mask, ct), g, ct), axis=1), None


_bond_gather.defvjp(_bond_gather_fwd, _bond_gather_bwd)
