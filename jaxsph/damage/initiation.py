"""Bond traction and the initiation gate (theory §5 *Initiation*).

For bond i–j with current unit vector ``n = (x_j - x_i)/|x_j - x_i|`` the end
tractions are ``T_i`` (from ``σ_i``, along ``n``) and ``T_j`` (from ``σ_j``,
along ``-n``), from Cauchy stresses without artificial viscosity;
``T_ij = (T_i + T_j)/2``.  A bond is **flagged** when ``T_ij > Σ`` (the flag
is history).  The traction models (``damage.initiation``):

- :class:`NormalTraction` (default): ``T_i = n·σ_i·n``, the direct stress;
- :class:`ThesisTraction`: the thesis' shortcut ``T_i = |σ_i n| sign((σ_i n)·n)``
  (includes shear; ``sign(0) = 0``);
- :class:`MeanStressTraction` (``mean``): ``T_i = -p_i``, the mean stress
  (hydrostatic tension) of the end particle, the same for every bond of a
  particle.  Spall is void growth under hydrostatic tension, which is what
  Cochran and Banner's law describes; the bond's direct stress
  ``n·σ·n = -p + n·s·n`` also counts the deviatoric stress, which in a
  uniaxial hoop stretch (an expanding ring) reaches the flow stress
  ``2Y/√3`` (plane strain) at zero mean stress.

The growth gate (``damage.growth``): :class:`FlagGate` (the thesis: a flagged
bond grows whenever its law says) or :class:`TractionGate` (only while the
present traction at *both* ends exceeds Σ, so the release from a nearby crack
arrests it — with the mean the damaged zone ate its released neighbours as
a front, measured in the expanding ring).

:class:`~.averaging.NonlocalTraction` wraps a traction model to take it from
the stress averaged over ``ℓ_c`` (``damage.nonlocal_traction``).
"""

from __future__ import annotations

import abc

import equinox as eqx
import jax.numpy as jnp

from ..solvers.tlsph import at_bonds
from ..sph.ghosts import extend_scalar, extend_tensor

__all__ = ["AbstractTraction", "NormalTraction", "ThesisTraction", "MeanStressTraction", "AbstractGate", "FlagGate", "TractionGate"]


def _end_vectors(sigma, sigma_e, nvec, nbr):
    sn_i = jnp.einsum("nab,nkb->nka", sigma, nvec)
    sn_j = jnp.einsum("nkab,nkb->nka", sigma_e[nbr], -nvec)
    return sn_i, sn_j


class AbstractTraction(eqx.Module):
    def prepare(self, X, V0, body):
        """The traction with its set-up data (see ``AbstractGrowthLaw.prepare``); default: none."""
        return self

    def stress(self, sigma):
        """The stress ``[N, d, d]`` the end tractions are taken from; default: ``σ`` itself."""
        return sigma

    def bond_ends(self, state, geom, nvec):
        """``(T_i, T_j)`` ``[N, K]`` of the bonds from the state (stress without
        artificial viscosity); default: :meth:`ends` of :meth:`stress`."""
        sigma = self.stress(state.cauchy(with_q=False))
        return self.ends(sigma, extend_tensor(sigma, geom), nvec, geom.nbr)

    @abc.abstractmethod
    def ends(self, sigma, sigma_e, nvec, nbr):
        """``(T_i, T_j)`` ``[N, K]`` from ``σ [N, d, d]``, the extended
        ``σ_e [Ne, d, d]`` and the bond directions ``nvec [N, K, d]``."""


class NormalTraction(AbstractTraction):
    def ends(self, sigma, sigma_e, nvec, nbr):
        sn_i, sn_j = _end_vectors(sigma, sigma_e, nvec, nbr)
        return jnp.sum(sn_i * nvec, -1), jnp.sum(sn_j * -nvec, -1)


class ThesisTraction(AbstractTraction):
    def ends(self, sigma, sigma_e, nvec, nbr):
        sn_i, sn_j = _end_vectors(sigma, sigma_e, nvec, nbr)

        def t(sn, nn):
            mag = jnp.sqrt(jnp.maximum(jnp.sum(sn * sn, -1), 1e-300))
            return mag * jnp.sign(jnp.sum(sn * nn, -1))
        return t(sn_i, nvec), t(sn_j, -nvec)


class MeanStressTraction(AbstractTraction):
    """``T_i = -p_i``: the end particle's mean stress (see the module docstring)."""

    def bond_ends(self, state, geom, nvec):
        m = -state.p
        return jnp.broadcast_to(m[:, None], geom.mask.shape), at_bonds(extend_scalar(m, geom), geom)

    def ends(self, sigma, sigma_e, nvec, nbr):
        # the pressure is not the trace of the in-plane σ in 1-D/2-D (s_zz = -(s_xx + s_yy));
        # the config refuses the one wrapper (NonlocalTraction) that would call this
        raise NotImplementedError("MeanStressTraction takes the pressure from the state: call bond_ends")


class AbstractGate(eqx.Module):
    @abc.abstractmethod
    def open(self, flag, Ti, Tj, above, allowed):
        """``[N, K]`` growth gate: ``flag`` the updated history flag,
        ``above(T)`` the (smooth or hard) indicator ``T > Σ``, ``allowed``
        the mask of bonds that may be damaged."""


class FlagGate(AbstractGate):
    def open(self, flag, Ti, Tj, above, allowed):
        return flag


class TractionGate(AbstractGate):
    def open(self, flag, Ti, Tj, above, allowed):
        return above(jnp.minimum(Ti, Tj)) * allowed
