"""Inter-particle bond damage (SPEC §5, thesis §7–8).

This module holds the damage state helpers used by the core.  With
``Static.damage == "none"`` damage stays zero and every bond is intact.
"""

from __future__ import annotations

import jax.numpy as jnp

__all__ = ["broken", "update", "particle_damage"]


def broken(D, mask):
    """``[N, K]`` bool: bonds that no longer hold (``D >= 1``)."""
    return mask & (D >= 1.0)


def particle_damage(D, mask):
    """Per-particle damage: fraction of a particle's bonds that are broken ``[N]``."""
    nb = jnp.maximum(jnp.sum(mask, axis=1), 1)
    return jnp.sum(broken(D, mask), axis=1) / nb


def update(state, geom, params, static, x_ext, x):
    """Return ``(D, flag)`` for the next step (identity when damage is off)."""
    if static.damage == "none":
        return state.D, state.flag
    raise NotImplementedError(f"damage model {static.damage!r}")
