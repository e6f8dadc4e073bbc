"""The material-point driver (``jaxsph.materials.driver``) against closed forms.

Perfect plasticity (``E_p = 0``) and linear hardening have exact answers on
each path (small-step radial return is exact for linear hardening, and the
strain is logarithmic, so the answers hold at finite strain); the heating
test checks theory §4's ``Ṫ = χ σ_eq ε̇_p / (ρ C_p)``.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph.materials import LIBRARY, make_material
from jaxsph.materials.driver import drive

CU = LIBRARY["ofhc_copper"]


def _cu(dtype=jnp.float64, **over):
    return make_material("cu", dict(CU, **over), dtype)


@pytest.mark.parametrize("dtype, tol", [(jnp.float64, 1e-10), (jnp.float32, 2e-4)])
def test_uniaxial_strain_perfect_plasticity(dtype, tol):
    """Uniaxial strain (plate-impact path), perfectly plastic copper, 10 %
    compression: on the yield surface ``σ_yy - σ_xx = Y`` and
    ``ε_p = (2/3)(|ε| - Y/(2G))`` (the deviatoric strain beyond the Hugoniot
    elastic limit is all plastic). Exact: relative 1e-10 in float64, 2e-4
    in float32 (round-off of ~400 steps)."""
    cu = _cu(dtype, Ep=0.0)
    r = drive(cu, "uniaxial-strain", -1e-3, -0.1, steps=400)
    Y, G = float(cu.strength.sigma0), float(cu.strength.G)
    np.testing.assert_allclose(float(r.syy[-1] - r.sxx[-1]), Y, rtol=tol)
    np.testing.assert_allclose(float(r.eps_p[-1]), 2.0 / 3.0 * (0.1 - Y / (2 * G)), rtol=tol)
    assert r.sxx.dtype == dtype


def test_pure_shear_yields_at_y_over_root3():
    """Pure shear, perfectly plastic copper to γ = 0.1: ``σ_xy = Y/√3`` (von
    Mises) once yielded, ``ε_p = (γ - Y/(√3 G))/√3``, ``J = 1``; exact to
    1e-10 relative."""
    cu = _cu(Ep=0.0)
    r = drive(cu, "pure-shear", 1e-3, 0.1, steps=400)
    Y, G = float(cu.strength.sigma0), float(cu.strength.G)
    np.testing.assert_allclose(float(r.sxy[-1]), Y / np.sqrt(3), rtol=1e-10)
    np.testing.assert_allclose(float(r.eps_p[-1]), (0.1 - Y / (np.sqrt(3) * G)) / np.sqrt(3), rtol=1e-10)
    np.testing.assert_allclose(np.asarray(r.J), 1.0, rtol=0, atol=1e-14)


def test_uniaxial_stress_linear_hardening():
    """Uniaxial stress, copper with linear hardening (thesis set, E_p
    500 MPa), 5 % compression: the lateral stress vanishes (the Newton
    solve, |σ_yy| < 1e-12 Mbar), the axial stress sits on the yield surface
    ``|σ_xx| = σ0 + E_p ε_p`` (1e-10), and the elastic slope is Young's
    modulus ``9KG/(3K+G)`` with ``K = ρ0 C²`` (the Grüneisen bulk modulus at
    μ = 0) within 2e-3 (EOS curvature over the first 0.02 % strain)."""
    cu = _cu()
    r = drive(cu, "uniaxial-stress", -1e-3, -0.05, steps=500)
    assert float(jnp.max(jnp.abs(r.syy))) < 1e-12
    s0, H = float(cu.strength.sigma0), float(cu.strength.Ep)
    np.testing.assert_allclose(float(-r.sxx[-1]), s0 + H * float(r.eps_p[-1]), rtol=1e-10)
    K, G = CU["rho0"] * (CU["C"] * 1e-4) ** 2, float(cu.strength.G)
    E_young = 9 * K * G / (3 * K + G)
    elastic = np.asarray(r.eps_p) == 0
    k = np.nonzero(elastic)[0][-1]
    np.testing.assert_allclose(float(r.sxx[k] / r.strain[k]), E_young, rtol=2e-3)


@pytest.mark.parametrize("Ep, rtol", [(0.0, 1e-10), (500.0, 2e-3)])
def test_adiabatic_heating_is_taylor_quinney_plastic_work(Ep, rtol):
    """Pure shear of copper with c_p 385 J/(kg K) and χ 0.9 (J = 1, so no
    isentropic term): ``T - T0 = χ W_p / (ρ0 c_p)`` with the closed-form
    plastic work ``W_p = σ0 ε_p + E_p ε_p²/2`` (theory §4).  Exact to 1e-10
    for a constant flow stress; with hardening the step's work uses the
    end-of-step flow stress (first order), 2e-3 at 400 steps."""
    cu = _cu(Ep=Ep, cp=385.0, taylor_quinney=0.9, T0=300.0)
    r = drive(cu, "pure-shear", 1e-3, 0.3, steps=400)
    ep = float(r.eps_p[-1])
    s0, H = float(cu.strength.sigma0), float(cu.strength.Ep)
    expect = 0.9 * (s0 * ep + 0.5 * H * ep**2) / (CU["rho0"] * 385.0e-8)
    np.testing.assert_allclose(float(r.T[-1]) - 300.0, expect, rtol=rtol)
    iso = drive(cu, "pure-shear", 1e-3, 0.3, steps=400, isothermal=True, T0=500.0)
    np.testing.assert_allclose(np.asarray(iso.T), 500.0, rtol=0, atol=0)


def test_gradient_of_the_flow_curve_matches_finite_differences():
    """d σ_xx(ε = -5 %)/d σ0 in uniaxial stress through the whole scan
    (the Newton solve included) against a central difference (step 1e-6
    relative); analytically 1 for linear hardening at fixed ε_p rate, the
    check is AD vs FD to 1e-6 relative."""
    cu = _cu()

    def final(s0):
        m = eqx.tree_at(lambda m: m.strength.sigma0, cu, s0)
        return drive(m, "uniaxial-stress", -1e-3, -0.05, steps=100).sxx[-1]

    s0 = cu.strength.sigma0
    g = jax.grad(final)(s0)
    h = 1e-6 * float(s0)
    fd = (final(s0 + h) - final(s0 - h)) / (2 * h)
    np.testing.assert_allclose(float(g), float(fd), rtol=1e-6)
    assert abs(float(g) + 1.0) < 0.1  # σ_xx = -(σ0 + E_p ε_p): about -1


def test_cli_point_writes_the_flow_curve(tmp_path, capsys):
    """``jaxsph point`` writes ``point.csv`` (units in the header) and
    ``point.png``; its final von Mises stress is the driver's (same call,
    1e-12 relative); an unknown material and an existing output without
    ``--force`` exit 2 with one line on stderr and leave the files alone."""
    from jaxsph import cli
    from jaxsph.materials.driver import drive_si

    out = tmp_path / "pt"
    assert cli.main(["point", "ofhc_copper", "--path", "pure-shear", "--rate", "1e3 1/s", "--strain", "0.2",
                     "--steps", "100", "--out", str(out)]) == 0
    header = (out / "point.csv").read_text().splitlines()[0]
    assert header.startswith("t_us,strain,sxx_MPa") and "T_K" in header
    data = np.loadtxt(out / "point.csv", delimiter=",", skiprows=1)
    ref = drive_si("ofhc_copper", "pure-shear", "1e3 1/s", 0.2, steps=100)
    np.testing.assert_allclose(data[-1, 5], ref["seq_MPa"][-1], rtol=1e-12)
    assert (out / "point.png").stat().st_size > 0
    capsys.readouterr()
    before = (out / "point.csv").read_bytes()
    for argv in (["point", "nope", "--out", str(out)], ["point", "ofhc_copper", "--out", str(out)]):
        assert cli.main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error:")
    assert (out / "point.csv").read_bytes() == before
