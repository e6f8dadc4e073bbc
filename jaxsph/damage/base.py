"""The damage interface: what the step asks of a fracture model.

A fracture model is an :class:`AbstractDamage` held in ``Params.damage``,
chosen once when the simulation is built (``jaxsph.registry``); the step
never asks which model it is.  It supplies

- the **bond weights** of every TL-SPH sum (force, ``F``, ``Ḟ``, the
  correction matrix) and the corrected gradients (theory §2, §5);
- the **force weight** (the weight of a bond in the momentum sum);
- the **update** of the per-bond history (``D``, ``flag``, ``S``, ``l_touch``)
  from the previous step's fields (thesis Table 7.4-1);
- what contact sees of a damaged bond.

:class:`NoDamage` is the undamaged solid: the bond list and the reference
correction never change.
"""

from __future__ import annotations

import abc
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

__all__ = ["AbstractDamage", "NoDamage", "BondWeights", "broken", "particle_damage", "lost_particles", "bond_values",
           "BOND_HISTORY_FILL"]

# the per-bond history of :class:`jaxsph.state.State` and each field's value while no bond has
# taken damage (a model that keeps no history carries them with width 0: :func:`bond_values`)
BOND_HISTORY_FILL = {"D": 0.0, "flag": 0.0, "S": 0.0, "t_break": float("inf"), "l_touch": float("inf")}


def bond_values(a, mask, name: str):
    """A per-bond history field of the state (``name``: ``D``, ``flag``,
    ``S``, ``t_break``, ``l_touch``) as ``[N, K]``, the shape of ``mask``.

    A fracture model that never changes them (:class:`NoDamage`,
    :attr:`AbstractDamage.bond_history` False) gets them with width 0,
    ``[N, 0]`` (five ``[N, K]`` arrays per carry: 3.2 kB per particle in
    float64 at K = 80); their ``[N, K]`` view is then the undamaged value
    everywhere (:data:`BOND_HISTORY_FILL`), a broadcast that holds no
    memory (numpy outside ``jit``, so the host side compiles nothing)."""
    if a.shape[1] == mask.shape[1]:
        return a
    if a.shape[1] != 0:
        raise ValueError(f"bond field {name} has {a.shape[1]} slots, the bond table {mask.shape[1]}")
    if isinstance(a, jax.core.Tracer) or isinstance(mask, jax.core.Tracer):
        return jnp.broadcast_to(jnp.asarray(BOND_HISTORY_FILL[name], a.dtype), mask.shape)
    return np.broadcast_to(np.asarray(BOND_HISTORY_FILL[name], a.dtype), mask.shape)


def broken(D, mask):
    """``[N, K]`` bool: bonds that no longer hold (``D >= 1``)."""
    return mask & (D >= 1.0)


def particle_damage(D, mask):
    """Per-particle damage: fraction of a particle's bonds that are broken ``[N]``."""
    nb = jnp.maximum(jnp.sum(mask, axis=1), 1)
    return jnp.sum(broken(bond_values(D, mask, "D"), mask), axis=1) / nb


def lost_particles(broken_bonds, mask):
    """``[N]`` bool: particles that have lost every bond (``broken_bonds [N, K]``
    from :func:`broken`).  They keep their last ``F`` and carry no strength
    or tension (theory §2)."""
    return ~jnp.any(mask & ~broken_bonds, axis=1)


class BondWeights(NamedTuple):
    """What the sums of one step use: ``wb [N, K]`` the bond weight,
    ``L [N, d, d]`` the correction matrix, ``gt [N, K, d]`` the corrected
    gradients, ``broken [N, K]`` and ``lost [N]``."""

    wb: jax.Array
    L: jax.Array
    gt: jax.Array
    broken: jax.Array
    lost: jax.Array


class AbstractDamage(eqx.Module):
    """Interface of a fracture model (see module docstring)."""

    @abc.abstractmethod
    def bond_weights(self, state, geom, static) -> BondWeights:
        """Weights and corrected gradients for this step."""

    @abc.abstractmethod
    def force_weight(self, bw: BondWeights, D):
        """``[N, K]`` weight of each bond in the internal force."""

    @abc.abstractmethod
    def update(self, state, geom, params, static, x_ext, x, J):
        """``(D, flag, S, l_touch)`` for the next step."""

    def prepare(self, X, V0, body) -> "AbstractDamage":
        """The model with the set-up data that depends on the reference
        configuration (``X [N, d]`` cm, ``V0 [N]``, ``body [N]`` ids; numpy,
        real particles), e.g. nonlocal averaging rows.  Called once by
        ``builder.assemble``; default: the model itself."""
        return self

    def check(self, dim: int) -> None:
        """Refuse a model that cannot run in ``dim`` dimensions (ValueError)."""

    @property
    def history_names(self) -> tuple[str, ...]:
        """Per-particle history (``State.history``) the model carries; default none."""
        return ()

    def advance_history(self, state, dt) -> dict:
        """Its history after a step from ``state`` (zeros at t = 0); default: nothing."""
        return {}

    @property
    def bond_history(self) -> bool:
        """Whether the model evolves the per-bond history (``D``, ``flag``,
        ``S``, ``t_break``, ``l_touch``); one that does not gets it with
        width 0 (:func:`bond_values`)."""
        return True

    @property
    @abc.abstractmethod
    def contact_damage(self) -> bool:
        """Whether a damaged bond already gives its pair contact weight ``D``."""

    @property
    @abc.abstractmethod
    def smooth_width(self):
        """Relative width of the differentiable mode, or ``None`` (hard model)."""


class NoDamage(AbstractDamage):
    """Bonds never change: the reference correction for every step.  It
    keeps no per-bond history (``bond_history`` False: the state's ``D``,
    ``flag``, ``S``, ``t_break``, ``l_touch`` are ``[N, 0]``)."""

    def bond_weights(self, state, geom, static) -> BondWeights:
        br = broken(bond_values(state.D, geom.mask, "D"), geom.mask)
        return BondWeights(geom.mask.astype(state.u.dtype), geom.L0, geom.gt0, br, lost_particles(br, geom.mask))

    @property
    def bond_history(self) -> bool:
        return False

    def force_weight(self, bw, D):
        return bw.wb

    def update(self, state, geom, params, static, x_ext, x, J):
        return state.D, state.flag, state.S, state.l_touch

    @property
    def contact_damage(self) -> bool:
        return False

    @property
    def smooth_width(self):
        return None
