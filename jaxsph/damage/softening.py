"""What damage does to a bond's share of the TL-SPH sums (``damage.softening``).

A damaged bond counts with weight ``(1 - D)`` in *every* sum (force, ``F``,
``Ḟ``, ``L``): with the force alone scaled, a nearly broken bond still
strains its particles fully and crushes them (measured: J = 0.72 at the
spall plane, CFL stop).  The models differ in the correction matrix and in
the force:

- :class:`Connectivity` (default): the correction matrix is rebuilt from the
  weighted bonds (exact for linear fields at any damage; a uniformly damaged
  particle still carries its full stress), regularised in 2-D/3-D where the
  intact bonds stop spanning the space;
- :class:`StressSoftening`: as connectivity, and the bond's force once more
  times ``(1 - D)`` — nominal stress ``(1 - D) σ``, continuum-damage softening
  (``F``, ``Ḟ`` and the energy equation keep ``1 - D``: the work of the force
  so removed is booked in the energy ledger, ``time.step.softening_work``);
- :class:`ReferenceSoftening`: the reference correction for every bond, so
  damage scales ``F - I``, ``Ḟ`` and the force alike (a particle held by a
  few damaged bonds does not measure the crack opening as its own strain;
  docs/problems.md, *Ring*).
"""

from __future__ import annotations

import abc

import equinox as eqx

from ..solvers import tlsph

__all__ = ["AbstractSoftening", "Connectivity", "StressSoftening", "ReferenceSoftening"]


class AbstractSoftening(eqx.Module):
    @abc.abstractmethod
    def correction(self, geom, wb, static):
        """``(L [N, d, d], g̃ [N, K, d])`` for bond weights ``wb``."""

    def force_weight(self, wb, D):
        """``[N, K]`` weight of a bond in the internal force."""
        return wb


def _renormalised(geom, wb, static):
    # regularised where the intact bonds stop spanning the space (a
    # crack-face particle with a few bonds along one line): there M⁻¹
    # grows without bound and F jumps with every change of weight
    # (measured: J 1.007 -> 0.926 in one step, then a CFL stop in the
    # expanding ring); exact M⁻¹ while conditioning >= 0.3
    L = tlsph.correction_matrix(geom, wb, static.correction, regularise=static.dim > 1)
    return L, tlsph.corrected_gradient(geom, L)


class Connectivity(AbstractSoftening):
    def correction(self, geom, wb, static):
        return _renormalised(geom, wb, static)


class StressSoftening(AbstractSoftening):
    def correction(self, geom, wb, static):
        return _renormalised(geom, wb, static)

    def force_weight(self, wb, D):
        # with the weight in L alone the correction cancels a uniform damage
        return wb * (1.0 - D)


class ReferenceSoftening(AbstractSoftening):
    def correction(self, geom, wb, static):
        return geom.L0, geom.gt0
