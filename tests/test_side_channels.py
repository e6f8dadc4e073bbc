"""No side channels steer the run: typed fields instead of ``sim.meta``,
``getattr(geom, "halo")`` and ``hasattr(mod, "simulate")``.

- the chunk loop, the driver and the run writer read no ``meta[...]`` / ``meta.get(...)``
  (what steers them is a named field of :class:`~jaxsph.builder.Simulation`);
- the halo field of a geometry is read only by :mod:`jaxsph.sph.ghosts`
  (``halo_of`` / ``exchange``), the physics modules call it;
- a problem's run path is its declared ``KIND``, not the presence of a
  ``simulate`` function.
"""

from __future__ import annotations

import ast
import os

import pytest

ROOT = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "jaxsph")

META_FREE = ("time/loop.py", "time/driver.py", "output/writer.py")
HALO_OWNER = "sph/ghosts.py"


def _tree(rel):
    with open(os.path.join(ROOT, rel), encoding="utf-8") as f:
        return ast.parse(f.read(), rel)


def _is_meta(node):
    return (isinstance(node, ast.Attribute) and node.attr == "meta") or (isinstance(node, ast.Name)
                                                                         and node.id == "meta")


def meta_reads(tree):
    """Lines of ``meta[...]`` and ``meta.<method>(...)`` (``x.meta`` or a name ``meta``)."""
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Subscript) and _is_meta(node.value):
            out.append(node.lineno)
        elif isinstance(node, ast.Attribute) and _is_meta(node.value):
            out.append(node.lineno)
    return sorted(set(out))


def string_attribute_calls(tree, fn, name):
    """Lines of ``fn(obj, "name", ...)`` (``fn`` = ``getattr`` / ``hasattr``)."""
    out = []
    for node in ast.walk(tree):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == fn
                and len(node.args) >= 2 and isinstance(node.args[1], ast.Constant) and node.args[1].value == name):
            out.append(node.lineno)
    return out


def _modules():
    for d, _, files in os.walk(ROOT):
        for f in files:
            if f.endswith(".py"):
                yield os.path.relpath(os.path.join(d, f), ROOT)


def test_the_checks_see_what_they_look_for():
    """The AST checks find the patterns they forbid (so a pass means something)."""
    tree = ast.parse('a = sim.meta["x"]\nb = sim.meta.get("y", 0)\nc = meta["z"]\nd = getattr(geom, "halo", None)\n'
                     'e = hasattr(mod, "simulate")\n')
    assert meta_reads(tree) == [1, 2, 3]
    assert string_attribute_calls(tree, "getattr", "halo") == [4]
    assert string_attribute_calls(tree, "hasattr", "simulate") == [5]


@pytest.mark.parametrize("rel", META_FREE)
def test_driver_and_writer_read_no_meta(rel):
    assert meta_reads(_tree(rel)) == [], f"jaxsph/{rel} reads sim.meta at lines {meta_reads(_tree(rel))}"


def test_halo_read_only_through_sph_ghosts():
    bad = {rel: string_attribute_calls(_tree(rel), "getattr", "halo") for rel in _modules() if rel != HALO_OWNER}
    assert {k: v for k, v in bad.items() if v} == {}, "use jaxsph.sph.ghosts.halo_of / exchange"
    assert string_attribute_calls(_tree(HALO_OWNER), "getattr", "halo"), "sph.ghosts owns the halo field"


def test_no_run_path_by_hasattr():
    bad = {rel: string_attribute_calls(_tree(rel), "hasattr", "simulate") for rel in _modules()}
    assert {k: v for k, v in bad.items() if v} == {}


def test_every_problem_declares_its_kind():
    from jaxsph.problems import KINDS, PROBLEMS

    for name, mod in PROBLEMS.items():
        assert getattr(mod, "KIND", None) in KINDS, f"problem {name!r} declares no KIND in {KINDS}"
        assert (mod.KIND == "ul") == callable(getattr(mod, "simulate", None)), name


def test_simulation_fields_are_typed():
    """The steering fields are dataclass fields with safe defaults, and the
    reference update is a frozen value."""
    import dataclasses

    from jaxsph.builder import ReferenceUpdate, Simulation

    fields = {f.name: f for f in dataclasses.fields(Simulation)}
    for name in ("initial_energy", "reference_update", "post", "gauge_specs", "summary_extra", "sharding",
                 "plot_gauges", "plot_damage", "spall_body"):
        assert name in fields, name
    ru = ReferenceUpdate(0.1, 2.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        ru.threshold = 0.2


def test_build_fills_the_typed_fields():
    """A 1-D Panov build: the gauge specs and initial energy on their fields,
    none of the steering keys in ``meta``, the body ranges those of the build."""
    from jaxsph import api

    sim = api.build(api.config_for("panov", run__dim=1, sph__spacing=0.5, run__t_end=0.1))
    assert sim.gauge_specs and sim.reference_update is None and sim.post is None
    assert sim.initial_energy == sim.meta["initial_energy"] > 0
    assert sim.spall_body == "target" and callable(sim.plot_gauges) and sim.plot_damage is None
    for key in ("post", "gauge_specs", "summary_extra", "reference_update", "reference_update_dt", "partition",
                "halo", "mesh", "spall_body", "plot_gauges", "plot_damage"):
        assert key not in sim.meta, key
    assert [(n, a, z) for n, a, z in sim.body_ranges()] == [(b["name"],) + tuple(b["slice"])
                                                             for b in sim.meta["bodies"]]


def test_model_switches_are_classes():
    """``damage.break = bond-break-N`` and ``damage.volume`` pick classes, not a switch inside one."""
    from jaxsph import damage as dmg
    from jaxsph import registry

    for k, cls in ((1, dmg.BondBreak1), (2, dmg.BondBreak2), (3, dmg.BondBreak3)):
        c = registry.BREAKS[f"bond-break-{k}"]({}, float)
        assert type(c) is cls and c.variant == k and isinstance(c, dmg.BondBreak)
    law = registry.DAMAGE_LAWS["cochran-banner"]
    assert type(law({"damage.volume": "bond", "damage.d_crit": 7e-4}, float)) is dmg.CochranBanner
    assert type(law({"damage.volume": "particles", "damage.d_crit": 7e-4}, float)) is dmg.CochranBannerParticles


MAX_FUNCTION_LINES = 80  # issue: "no function longer than ~80 lines" (signature and docstring included)


def long_functions(tree, limit=MAX_FUNCTION_LINES):
    """``(name, line, length)`` of every function or method longer than ``limit`` lines."""
    return [(n.name, n.lineno, n.end_lineno - n.lineno + 1) for n in ast.walk(tree)
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.end_lineno - n.lineno + 1 > limit]


def test_the_length_check_sees_a_long_function():
    body = "\n".join(f"    x{i} = {i}" for i in range(81))
    assert long_functions(ast.parse(f"def f():\n{body}\n")) == [("f", 1, 82)]
    assert long_functions(ast.parse("def g():\n    return 1\n")) == []


def test_no_function_is_longer_than_a_screen():
    found = [(rel, *hit) for rel in _modules() for hit in long_functions(_tree(rel))]
    assert found == [], f"functions over {MAX_FUNCTION_LINES} lines (name, line, length): {found}"
