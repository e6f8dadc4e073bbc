"""A material: reference density, equation of state and strength model.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..sph.ghosts import halo_of
from .eos.base import AbstractEOS
from .strength.base import AbstractStrength
from .thermal import Thermal

__all__ = ["Material", "per_body", "body_material"]


class Material(eqx.Module):
    """A material: reference density, EOS, strength model and (optionally)
    a thermal block, which makes temperature particle state."""

    rho0: jax.Array  # g/cm³
    eos: AbstractEOS
    strength: AbstractStrength
    name: str = eqx.field(static=True, default="material")
    thermal: Thermal | None = None

    @property
    def history_names(self) -> tuple[str, ...]:
        """Per-particle history this material carries: its strength model's,
        and ``temperature`` when it has a thermal block."""
        names = tuple(type(self.strength).history)
        if self.thermal is not None and "temperature" not in names:
            names += ("temperature",)
        return names

    def initial_history(self, name, n, dtype):
        if name == "temperature" and self.thermal is not None:
            return self.thermal.initial(n, dtype)
        return self.strength.initial_history(name, n, dtype)


def body_material(geom):
    """``[N]`` material index per row in one shard of an explicit-halo run
    (:mod:`jaxsph.halo`: a slab may cut a body), else ``None``."""
    h = halo_of(geom)
    return None if h is None else h.mat


def per_body(static, fn, *arrays, mat=None):
    """Apply ``fn(material_index, *slices)`` body by body
    (``static.body_slices``) and concatenate.  With ``mat [N]``
    (:func:`body_material`) every material of ``static.body_slices`` on all
    rows, selected per row."""
    if mat is not None:
        sel = None
        for _, _, mi in static.body_slices:
            o = fn(mi, *arrays)
            m = mat == mi
            sel = o if sel is None else tuple(jnp.where(m.reshape(m.shape + (1,) * (a.ndim - 1)), a, b)
                                              for a, b in zip(o, sel))
        return sel
    outs = []
    for start, stop, mi in static.body_slices:
        outs.append(fn(mi, *(a[start:stop] for a in arrays)))
    return tuple(jnp.concatenate(parts) for parts in zip(*outs))
