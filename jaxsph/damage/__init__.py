"""Inter-particle bond damage (SPEC §5) and fragments."""

from .bonds import broken, particle_damage
from .fragments import find_fragments, first_break_plane, fragments_of, mott_curve

__all__ = ["broken", "particle_damage", "find_fragments", "first_break_plane", "fragments_of", "mott_curve"]
