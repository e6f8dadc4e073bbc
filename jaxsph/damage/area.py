"""The normalising area ``A_ij`` of the Cochran–Banner opening ``D_CB = dV/A``
(``damage.area``; theory §5).

- :class:`NormalisedArea` (default): dimension-consistent, see
  :func:`normalised_area`;
- :class:`InteractionArea`: the Swegle interaction area ``V0_i V0_j |∇₀W_ij|``
  (the thesis' choice);
- :class:`ConstantArea`: one value (cm², thesis §8.4.2.2).
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax
import jax.numpy as jnp

from ..sph.kernels import make_kernel

__all__ = ["AbstractArea", "NormalisedArea", "InteractionArea", "ConstantArea", "normalised_area"]


def normalised_area(r, h, spacing_i, spacing_j, dim, kernel):
    """Dimension-consistent normalising area of a bond (cm²).

    The thesis' ``|A_ij| = V0_i V0_j |∇₀W_ij|`` carries the kernel's
    dimension-dependent normalisation: per unit of a particle's cross-section
    ``ℓ^{d-1}`` it is ``b_d (ℓ/h)^{d+1} |f'(q)|``, so the same bond in the same
    uniaxial-strain field gets a 3.5× smaller area (a larger ``D_CB``) in 3-D
    than in 1-D at ``h = 1.3 ℓ`` — the dimension dependence the thesis found.
    This area is the 1-D interaction area of a bond of the same length,
    ``ℓ_i ℓ_j |W'_1D(r, h)|``, times the cross-section ``(ℓ_i ℓ_j)^{(d-1)/2}``:
    identical to the thesis' in 1-D, and in 2-D/3-D it gives a bond the
    ``D_CB`` that the same bond has in 1-D.
    """
    k1 = make_kernel(kernel, 1)
    a1 = spacing_i * spacing_j * jnp.abs(k1.dw_dr(r, h))
    return a1 * (spacing_i * spacing_j) ** (0.5 * (dim - 1))


class AbstractArea(eqx.Module):
    @abc.abstractmethod
    def of(self, geom, shape):
        """``[N, K]`` area (cm²; 1 on padding slots)."""


class NormalisedArea(AbstractArea):
    def of(self, geom, shape):
        return jnp.where(geom.mask, geom.area_norm, 1.0)


class InteractionArea(AbstractArea):
    def of(self, geom, shape):
        return jnp.where(geom.mask, geom.area0, 1.0)


class ConstantArea(AbstractArea):
    value: jax.Array  # cm²

    def of(self, geom, shape):
        return jnp.where(geom.mask, jnp.broadcast_to(self.value, shape), 1.0)
