"""Inter-particle bond damage (theory §5) and fragments.

- :mod:`.base` — the interface the step uses (:class:`AbstractDamage`),
  :class:`NoDamage`;
- :mod:`.model` — :class:`BondDamage`, composed of one final class per
  choice from :mod:`.initiation` (traction, growth gate), :mod:`.growth`
  (laws), :mod:`.area`, :mod:`.breaks`, :mod:`.softening`;
- :mod:`.averaging` — nonlocal averaging over ℓ_c, the
  ``cochran-banner-nonlocal`` law and the nonlocal traction;
- :mod:`.fragments` — connected components over intact bonds.
"""

from .area import ConstantArea, InteractionArea, NormalisedArea, normalised_area
from .averaging import CochranBannerNonlocal, NonlocalTraction, nonlocal_mean, nonlocal_weights
from .base import AbstractDamage, BondWeights, NoDamage, broken, lost_particles, particle_damage
from .breaks import Angular, BondBreak, BondBreak1, BondBreak2, BondBreak3, MaximumDamage, NoBreak
from .ductile import JohnsonCookDuctile, flaw_field, weibull_cv
from .fragments import find_fragments, first_break_plane, fragments_of, mott_curve
from .growth import (CochranBanner, CochranBannerParticles, CochranBannerThesis, CochranBannerTotal,
                     CochranBannerVolume, Linear, ModA, ModB)
from .initiation import FlagGate, MeanStressTraction, NormalTraction, ThesisTraction, TractionGate
from .model import BondDamage
from .softening import Connectivity, ReferenceSoftening, StressSoftening

__all__ = ["AbstractDamage", "NoDamage", "BondDamage", "BondWeights", "broken", "lost_particles", "particle_damage",
           "find_fragments", "first_break_plane", "fragments_of", "mott_curve",
           "Linear", "CochranBanner", "CochranBannerParticles", "CochranBannerVolume", "CochranBannerThesis",
           "CochranBannerTotal", "ModA",
           "ModB", "NormalTraction", "ThesisTraction", "MeanStressTraction", "FlagGate", "TractionGate", "NormalisedArea",
           "InteractionArea", "ConstantArea", "normalised_area", "NoBreak", "MaximumDamage", "BondBreak", "BondBreak1",
           "BondBreak2", "BondBreak3", "Angular",
           "Connectivity", "StressSoftening", "ReferenceSoftening", "CochranBannerNonlocal", "NonlocalTraction",
           "nonlocal_mean", "nonlocal_weights", "JohnsonCookDuctile", "flaw_field", "weibull_cv"]
