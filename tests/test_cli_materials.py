"""``jaxsph materials`` and ``jaxsph show MATERIAL``; a written config keeps
only the material keys of the chosen models."""

import pytest

from jaxsph import api
from jaxsph.cli import main
from jaxsph.materials.library import EOS_MODELS, LIBRARY, STRENGTH_MODELS, material_keys


def test_materials_lists_every_entry(capsys):
    """Exit 0; one line per library entry with its default models, the
    file's sets and its variants (or the entry it varies)."""
    assert main(["materials"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert len(lines) == len(LIBRARY)
    for name, e in LIBRARY.items():
        line = next(ln for ln in lines if ln.split()[0] == name)
        assert f"eos={e['eos']}" in line and f"strength={e['strength']}" in line and e.title in line
        assert f"eos: {', '.join(e.sets['eos'])}" in line
    al = next(ln for ln in lines if ln.split()[0] == "aluminium")
    assert "variants: aluminium_thesis_printed" in al
    assert "variant of aluminium" in next(ln for ln in lines if ln.split()[0] == "aluminium_thesis_printed")


@pytest.mark.parametrize("name", sorted(LIBRARY))
def test_show_material_values_units_sources(capsys, name):
    """Exit 0; every key of the chosen EOS and strength model is printed with
    its value and unit, the sources are the database's; no key of another
    model appears; the default fracture law's table follows, with its sources."""
    assert main(["show", name]) == 0
    out = capsys.readouterr().out
    e, keys = LIBRARY[name], material_keys()
    shown = {ln.split()[0] for ln in out.splitlines() if ln.startswith("  ") and ln.split()[1:2] == ["="]}
    chosen = {"rho0", *EOS_MODELS[e["eos"]].PARAMS, *STRENGTH_MODELS[e["strength"]].PARAMS}
    fracture = e.fracture.get(e.fracture_law, {})
    assert shown == chosen | ({"T0", "cp", "taylor_quinney"} if e["cp"] > 0 else set()) | set(fracture)
    for src in e.fracture_sources.get(e.fracture_law, {}).values():
        assert src in out
    for k in chosen:
        line = next(ln for ln in out.splitlines() if ln.split()[:2] == [k, "="])
        assert line.split()[2] == str(e[k]) and keys[k][0] in line
    for k in chosen:
        assert e.sources[k] in out
    assert "source: " in out


def test_show_aluminium_units_and_variant(capsys):
    """The aluminium default has the corrected yield stress (290 MPa) and its
    printed-value variant the thesis' 0.452 MPa, each citing its source."""
    assert main(["show", "aluminium"]) == 0
    out = capsys.readouterr().out
    assert "sigma0           = 290.0        MPa" in out and "C                = 5240.0       m/s" in out
    assert "Steinberg's 6061-T6" in out
    assert main(["show", "aluminium_thesis_printed"]) == 0
    out = capsys.readouterr().out
    assert "= 0.452        MPa" in out and "source of sigma0: thesis Table 6.1-2 as printed" in out


@pytest.mark.parametrize("args,needle", [
    (["show", "unobtainium"], "unknown problem or material 'unobtainium'"),
    (["show", "pmma", "--eos", "jwl"], "material 'pmma' has no eos set 'jwl'"),
    (["show", "panov", "--eos", "jwl"], "--eos/--strength choose a material's set"),
])
def test_show_bad_name_one_line_error(capsys, args, needle):
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and needle in err and err.count("\n") == 1


def test_show_problem_still_prints_its_config(capsys):
    assert main(["show", "panov"]) == 0
    assert 'velocity = 304.0  # [m/s]' in capsys.readouterr().out


def test_config_toml_keeps_only_the_chosen_models_keys():
    """The written config of a material lists its choices, rho0, the chosen
    EOS's and strength model's keys and the thermal keys only; switching the
    EOS of a material switches the keys written (JWL: jwl_*, E0; no
    Grüneisen C); every key stays accepted on input."""
    def table(text, name):
        block = text.split(f"[materials.{name}]\n")[1].split("\n\n")[0]
        return {ln.split(" = ")[0] for ln in block.splitlines() if " = " in ln}

    thermal = {"T0", "cp", "taylor_quinney"}
    text = api.config_toml(api.config_for("panov"))
    assert table(text, "pmma") == {"eos", "strength", "rho0", "G", "sigma0", "Ep", "C", "S1", "S2", "S3",
                                   "gamma0", "a"} | thermal
    cfg = api.config_for("panov", materials__pmma__eos="jwl", materials__pmma__strength="fluid",
                         materials__ofhc_copper__K=1.0)  # K: accepted, unused by Grüneisen, not written
    text = api.config_toml(cfg)
    assert table(text, "pmma") == {"eos", "strength", "rho0", "jwl_A", "jwl_B", "jwl_R1", "jwl_R2",
                                   "jwl_omega", "E0", "det_velocity", "p_cj"} | thermal
    assert "K" not in table(text, "ofhc_copper")
