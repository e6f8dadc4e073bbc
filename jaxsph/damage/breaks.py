"""Bond-break criteria (``damage.break``; thesis §8.4.1.2, §8.4.2.3; theory §5).

Applied per particle after growth, before the copies of a bond are made
equal (max over the pair):

- :class:`NoBreak` (default);
- :class:`MaximumDamage`: every bond on one side of a particle (sign of
  ``n·x̂``) takes that side's maximum damage;
- :class:`BondBreak1` / :class:`BondBreak2` / :class:`BondBreak3` (1-D
  neighbour ordering; :class:`BondBreak` their base): per side, the 1st and
  2nd neighbours by reference distance; BB1: 1st broken → 2nd broken; BB2:
  2nd → 1st; BB3: either → both;
- :class:`Angular`: a broken bond breaks every bond of the particle within
  the cone ``θ_D/2`` of it (``theta`` the full cone angle, rad).
"""

from __future__ import annotations

import abc
from typing import ClassVar

import equinox as eqx
import jax
import jax.numpy as jnp

__all__ = ["AbstractBreakCriterion", "NoBreak", "MaximumDamage", "BondBreak", "BondBreak1", "BondBreak2", "BondBreak3",
           "Angular"]


class AbstractBreakCriterion(eqx.Module):
    @abc.abstractmethod
    def apply(self, D, geom, nvec):
        """``D [N, K]`` after the criterion; ``nvec [N, K, d]`` bond directions."""

    def check(self, dim: int) -> None:
        """Refuse a criterion that cannot run in ``dim`` dimensions."""


class NoBreak(AbstractBreakCriterion):
    def apply(self, D, geom, nvec):
        return D


class MaximumDamage(AbstractBreakCriterion):
    def apply(self, D, geom, nvec):
        side = jnp.sum(nvec * jnp.eye(nvec.shape[-1], dtype=D.dtype)[0], -1) > 0
        mx_pos = jnp.max(jnp.where(side & geom.mask, D, 0.0), axis=1, keepdims=True)
        mx_neg = jnp.max(jnp.where(~side & geom.mask, D, 0.0), axis=1, keepdims=True)
        return jnp.where(geom.mask, jnp.where(side, mx_pos, mx_neg), 0.0)


class BondBreak(AbstractBreakCriterion):
    """The bond-break criteria (1-D only): a subclass says which of a side's
    1st and 2nd neighbour bonds a broken one breaks (:meth:`hits`)."""

    variant: ClassVar[int]  # 1, 2 or 3 (messages)

    @abc.abstractmethod
    def hits(self, b1, b2):
        """``(hit1, hit2)``: break the 1st / 2nd bond, given ``b1`` / ``b2`` broken."""

    def check(self, dim: int) -> None:
        if dim != 1:
            raise ValueError(f"bond-break-{self.variant} is 1-D only (thesis §8.4.1.2); dim = {dim}")

    def apply(self, D, geom, nvec):
        dx = geom.dX[..., 0]
        r = jnp.where(geom.mask, jnp.abs(dx), jnp.inf)
        out = D
        rows = jnp.arange(r.shape[0])
        for side in (dx > 0, dx < 0):
            rs = jnp.where(side, r, jnp.inf)
            k1 = jnp.argmin(rs, axis=1)
            rs2 = rs.at[rows, k1].set(jnp.inf)
            k2 = jnp.argmin(rs2, axis=1)
            ok2 = jnp.isfinite(jnp.min(rs2, axis=1))
            b1 = (D[rows, k1] >= 1.0) & ok2
            b2 = (D[rows, k2] >= 1.0) & ok2
            hit1, hit2 = self.hits(b1, b2)
            out = out.at[rows, k2].set(jnp.where(hit2, 1.0, out[rows, k2]))
            out = out.at[rows, k1].set(jnp.where(hit1, 1.0, out[rows, k1]))
        return jnp.where(geom.mask, out, 0.0)


class BondBreak1(BondBreak):
    """BB1: the 1st bond broken breaks the 2nd."""

    variant: ClassVar[int] = 1

    def hits(self, b1, b2):
        return jnp.zeros_like(b2), b1


class BondBreak2(BondBreak):
    """BB2: the 2nd bond broken breaks the 1st."""

    variant: ClassVar[int] = 2

    def hits(self, b1, b2):
        return b2, jnp.zeros_like(b1)


class BondBreak3(BondBreak):
    """BB3: either broken breaks both."""

    variant: ClassVar[int] = 3

    def hits(self, b1, b2):
        return b2, b1


class Angular(AbstractBreakCriterion):
    theta: jax.Array  # rad, full cone angle θ_D

    def apply(self, D, geom, nvec):
        b = (D >= 1.0) & geom.mask
        cosang = jnp.einsum("nka,nja->nkj", nvec, nvec)
        near = cosang >= jnp.cos(0.5 * self.theta)
        hit = jnp.any(near & b[:, None, :], axis=-1)
        return jnp.where(hit & geom.mask, 1.0, D)
