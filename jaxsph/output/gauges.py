"""Gauges: one table of the fields a gauge can read, and their weighted means.

:data:`GAUGE_TABLE` maps each gauge field name to a :class:`GaugeField`:
the function that gives the per-particle values ``[N]`` (internal units) from
``(state, geom, params, static)``, the scale from internal to output units and
the output unit string.  Everything else is derived from it: the valid names
(:data:`GAUGE_FIELDS`, checked by the problem builders), :func:`particle_field`
and :func:`gauge_values` (called inside the jitted scan, with
``static.gauge_fields`` a tuple of names, so the table lookup happens at trace
time), and the units of ``gauges.csv``, ``result.h5`` and ``summary.json``
(:func:`gauge_units`).

A new gauge field is one function and one table entry.
"""

from __future__ import annotations

import functools
from typing import Callable, NamedTuple

import jax
import jax.numpy as jnp

from ..damage.base import particle_damage
from ..materials.material import body_material, per_body
from ..sph.linalg import det

__all__ = ["GaugeField", "GAUGE_TABLE", "GAUGE_FIELDS", "particle_field", "gauge_values", "gauge_units",
           "gauge_tables_toml"]


class GaugeField(NamedTuple):
    """One row of the gauge table."""

    fn: Callable  # (state, geom, params, static) -> [N], internal units
    scale: float  # output value = scale * internal value
    unit: str  # output unit ("1": dimensionless)


# ---- per-particle fields [N] (internal units) ----

def _stress(state, geom, params, static, *, axis):
    """Longitudinal Cauchy stress **compression positive**, ``-σ_aa``,
    including artificial viscosity."""
    if axis >= static.dim:
        # implied out-of-plane deviatoric component (uniaxial / plane strain)
        s = state.s
        sa = -0.5 * s[:, 0, 0] if static.dim == 1 else -(s[:, 0, 0] + s[:, 1, 1])
        return state.p + state.q - sa
    return -state.cauchy(with_q=True)[:, axis, axis]


def _velocity(state, geom, params, static, *, axis):
    """Velocity component ``v_a`` (zero out of plane)."""
    return state.v[:, axis] if axis < static.dim else jnp.zeros_like(state.p)


def _density(state, geom, params, static):
    """Current density ``ρ0 / det F``, ``ρ0`` of each particle's material."""
    (rho0,) = per_body(static, lambda mi, p: (jnp.broadcast_to(params.materials[mi].rho0, p.shape),), state.p,
                       mat=body_material(geom))
    return rho0 / det(state.F)


# internal units: Mbar, cm/µs, cm, g/cc, Mbar (energy per volume)
GAUGE_TABLE: dict[str, GaugeField] = {
    **{f"stress_{c}{c}": GaugeField(functools.partial(_stress, axis=a), 100.0, "GPa") for a, c in enumerate("xyz")},
    **{f"velocity_{c}": GaugeField(functools.partial(_velocity, axis=a), 1e4, "m/s") for a, c in enumerate("xyz")},
    "displacement_x": GaugeField(lambda state, geom, params, static: state.u[:, 0], 10.0, "mm"),
    "pressure": GaugeField(lambda state, geom, params, static: state.p, 100.0, "GPa"),
    "density": GaugeField(_density, 1.0, "g/cc"),
    "eps_p": GaugeField(lambda state, geom, params, static: state.eps_p, 1.0, "1"),
    "internal_energy": GaugeField(lambda state, geom, params, static: state.E, 100.0, "GJ/m3"),
    "damage": GaugeField(lambda state, geom, params, static: particle_damage(state.D, geom.mask), 1.0, "1"),
}

GAUGE_FIELDS = tuple(GAUGE_TABLE)


def _entry(name) -> GaugeField:
    try:
        return GAUGE_TABLE[name]
    except KeyError:
        raise ValueError(f"unknown gauge field {name!r}; valid: {', '.join(GAUGE_FIELDS)}") from None


def particle_field(name, state, geom, params, static):
    """Per-particle field ``[N]`` (internal units) for gauges and snapshots.
    ``stress_xx`` is the longitudinal Cauchy stress **compression positive**,
    ``-σ_xx``, including artificial viscosity."""
    return _entry(name).fn(state, geom, params, static)


def gauge_units(name):
    """``(scale from internal, unit label)`` of a gauge field."""
    g = _entry(name)
    return g.scale, g.unit


def gauge_values(state, geom, params, static):
    """``[Ng]`` gauge readings (internal units): the weighted mean of each
    gauge's field over its particles (``geom.gauge_idx``, ``geom.gauge_w``)."""
    if not static.gauge_fields:
        return jnp.zeros((0,), state.u.dtype)
    vals = []
    for g, name in enumerate(static.gauge_fields):
        f = particle_field(name, state, geom, params, static)
        vals.append(jnp.sum(f[geom.gauge_idx[g]] * geom.gauge_w[g]))
    ax = getattr(static, "axis_name", None)  # one shard (jaxsph.halo): its rows' part of each gauge
    return jnp.stack(vals) if ax is None else jax.lax.psum(jnp.stack(vals), ax)


def _toml(v) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple)) or hasattr(v, "tolist"):
        v = v.tolist() if hasattr(v, "tolist") else v
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return repr(v)


def gauge_tables_toml(specs: dict, config_text: str = "") -> str:
    """``[gauges.NAME]`` TOML tables of the gauge ``specs`` (name -> spec, as
    built by :func:`jaxsph.problems.common.gauges_from`) that ``config_text``
    does not already hold: appended to ``config.toml``, so the file names the
    default gauges too and a rerun reads the same particles."""
    import tomllib

    have = set(tomllib.loads(config_text).get("gauges", {})) if config_text else set()
    lines = []
    for name, spec in specs.items():
        if name in have:
            continue
        lines.append(f"\n[gauges.{name}]")
        lines += [f"{k} = {_toml(v)}" for k, v in spec.items()]
    if not lines:
        return ""
    head = ("\n# the gauges as built (the problem's defaults included): body, then layer (0-based from the "
            "impact side), position or particles (indices within the body), and the field")
    return head + "\n".join(lines) + "\n"
