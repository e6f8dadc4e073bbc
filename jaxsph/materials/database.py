"""The material database: one TOML file per material in ``materials/data``.

Each file holds a material's density, its default model choices, and one
table per published parameter set (``[eos.<model>]``, ``[strength.<model>]``,
``[thermal]``, ``[fracture.<law>]``), **each with its source**;
``[variants.<tag>]`` overrides some
values (with their own source) and becomes a library entry of its own,
``<file>_<tag>`` — so where a source disagrees with the thesis both are kept
and the file says which is the default.  A variant may also set a key the
base entry lacks, if it is a ``[thermal]`` key or a parameter of one of the
file's model sets (so ``ofhc_copper_jc`` adds ``cp`` while ``ofhc_copper``
itself stays isothermal).  Values are in the config's
documented units (``jaxsph show`` prints them with their units).

A ``[fracture.<law>]`` table holds the ``damage.*`` values of one damage
law for this material (key names without ``damage.``: ``spall_strength``,
``d_crit``, ``growth``, ...); ``default.fracture`` names the material's
law.  They are not material config keys: a run's ``damage.*`` keys default
to them (:func:`jaxsph.registry.damage_section`, which also checks that a
table sets only keys its law reads).  A variant may set ``fracture`` (its
law) and any key of that law's table in the base file, overriding it there.

:func:`load` reads the files once (a pure loader: the keys each model
allows come from :mod:`jaxsph.materials.library`, which calls it);
:data:`LIBRARY` in :mod:`jaxsph.materials.library` is the flat view (the
choice keys plus every parameter), :func:`sources` the citation of each
value.
"""

from __future__ import annotations

import functools
import tomllib
from importlib import resources

__all__ = ["Entry", "load", "sources"]

class Entry(dict):
    """A flat material entry (key -> value) with ``.sources`` (key -> source),
    ``.title``, ``.sets`` (``{"eos": [...], "strength": [...]}``),
    ``.set_sources`` (``"eos.jwl"`` -> the table's source, tables without
    keys included), ``.file`` (the data file's stem), ``.variant`` (its
    tag, or ``None``), ``.fracture`` (law -> ``{key: value}`` of its
    ``[fracture.<law>]`` table), ``.fracture_sources`` (law -> ``{key:
    source}``) and ``.fracture_law`` (the default law, or ``None``)."""

    sources: dict
    title: str
    sets: dict
    set_sources: dict
    note: str
    file: str
    variant: str | None
    fracture: dict
    fracture_sources: dict
    fracture_law: str | None


def _entry(name, raw, params_of):
    where0 = f"materials/data/{name}.toml"
    out, src = Entry(), {}
    out.title, out.note = raw.get("name", name), raw.get("note", "")
    out.file, out.variant = name, None
    if "rho0" not in raw or "default" not in raw:
        raise ValueError(f"{where0}: needs rho0 and default = {{ eos = ..., strength = ... }}")
    out["rho0"], src["rho0"] = raw["rho0"], raw.get("source", "")
    out.sets = {kind: sorted(raw.get(kind, {})) for kind in ("eos", "strength", "fracture")}
    out.set_sources = {f"{kind}.{model}": tab.get("source", "") for kind in ("eos", "strength", "fracture")
                       for model, tab in raw.get(kind, {}).items()}
    out.fracture, out.fracture_sources = {}, {}
    for law, tab in raw.get("fracture", {}).items():
        if "source" not in tab:
            raise ValueError(f"{where0} [fracture.{law}]: every parameter set cites its source (add source = \"...\")")
        out.fracture[law] = {k: v for k, v in tab.items() if k not in ("source", "note")}
        out.fracture_sources[law] = {k: tab["source"] for k in out.fracture[law]}
    out.fracture_law = raw["default"].get("fracture")
    if out.fracture_law is not None and out.fracture_law not in out.fracture:
        raise ValueError(f"{where0}: default fracture = {out.fracture_law!r} has no "
                         f"[fracture.{out.fracture_law}] table")
    tables = [("thermal", None, raw.get("thermal", {}))]
    tables += [(kind, model, tab) for kind in ("eos", "strength") for model, tab in raw.get(kind, {}).items()]
    for kind, model, tab in tables:
        where = f"{where0} [{kind}{'.' + model if model else ''}]"
        allowed = params_of(kind, model)
        if tab and "source" not in tab:
            raise ValueError(f"{where}: every parameter set cites its source (add source = \"...\")")
        for k, v in tab.items():
            if k in ("source", "note"):
                continue
            if k not in allowed:
                raise ValueError(f"{where}: unknown key {k!r} (the model's keys: {', '.join(sorted(allowed))})")
            if k in out and out[k] != v:
                raise ValueError(f"{where}: {k} = {v} disagrees with {out[k]} from another set of this file; "
                                 f"put one of them in a [variants.<tag>] table")
            out[k], src[k] = v, tab["source"]
    for kind in ("eos", "strength"):
        choice = raw["default"].get(kind)
        if choice not in out.sets[kind]:
            raise ValueError(f"{where0}: default {kind} = {choice!r} has no [{kind}.{choice}] table")
        out[kind] = choice
    out.sources = src
    return out


def _variant(name, base, tag, over, params_of):
    where = f"materials/data/{name}.toml [variants.{tag}]"
    # a variant may also set a key the base leaves out (e.g. cp, to carry temperature for a
    # temperature-dependent strength set) if it belongs to the thermal block or to a model this file has
    known = set(base) | params_of("thermal", None)
    known |= {k for kind in ("eos", "strength") for model in base.sets[kind] for k in params_of(kind, model)}
    if "source" not in over:
        raise ValueError(f"{where}: cite its source")
    var = Entry(base)
    var.sources, var.sets, var.set_sources = dict(base.sources), base.sets, base.set_sources
    var.title, var.note = f"{base.title} ({tag})", over.get("note", "")
    var.file, var.variant = name, tag
    # fracture: the variant's law (``fracture``), and its keys override that law's table
    var.fracture_law = over.get("fracture", base.fracture_law)
    if var.fracture_law is not None and var.fracture_law not in base.fracture:
        raise ValueError(f"{where}: fracture = {var.fracture_law!r} has no [fracture.{var.fracture_law}] table")
    var.fracture = {law: dict(tab) for law, tab in base.fracture.items()}
    var.fracture_sources = {law: dict(tab) for law, tab in base.fracture_sources.items()}
    law_keys = set(base.fracture.get(var.fracture_law, {}))
    for k, v in over.items():
        if k in ("source", "note", "fracture"):
            continue
        if k in law_keys:
            if k in known:
                raise ValueError(f"{where}: {k!r} is both a material key and a key of [fracture.{var.fracture_law}]")
            var.fracture[var.fracture_law][k] = v
            var.fracture_sources[var.fracture_law][k] = over["source"]
            continue
        if k not in known:
            raise ValueError(f"{where}: {k!r} is not a key of {name} (nor of its models, [thermal] or the "
                             f"[fracture.{var.fracture_law}] table of its fracture law)")
        if k in ("eos", "strength") and v not in base.sets[k]:
            raise ValueError(f"{where}: {k} = {v!r} has no [{k}.{v}] table")
        var[k], var.sources[k] = v, over["source"]
    return var


def _read(params_of):
    files = sorted((p for p in resources.files("jaxsph.materials").joinpath("data").iterdir()
                    if p.name.endswith(".toml")), key=lambda p: p.name)
    entries = {}
    for f in files:
        name = f.name[:-5]
        raw = tomllib.loads(f.read_text(encoding="utf-8"))
        entries[name] = base = _entry(name, raw, params_of)
        for tag, over in raw.get("variants", {}).items():
            entries[f"{name}_{tag}"] = _variant(name, base, tag, over, params_of)
    return entries


@functools.lru_cache(maxsize=None)
def load(params_of) -> dict[str, Entry]:
    """Every material entry, by library name.  ``params_of(kind, model)`` is
    the set of keys a table ``[kind.model]`` (``kind`` ``"eos"``,
    ``"strength"`` or ``"thermal"``, ``model`` ``None``) may set, a
    ``ValueError`` for an unknown model (the model tables are
    :mod:`jaxsph.materials.library`'s: this loader imports no model)."""
    return _read(params_of)


def sources(name: str, params_of) -> dict:
    """Key -> source of the library entry ``name``."""
    return load(params_of)[name].sources
